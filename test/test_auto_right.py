"""Autonomous self-righting (control/auto_right.py): when it starts a flip without a goal, and when never."""
import pytest

from rhex_flip.control.auto_right import AutoRight, AutoRightConfig
from rhex_flip.spec import ParameterError
from ros_helpers import spin_until, start_for_goals, wait_for

DT = 0.002
ON = AutoRightConfig(enabled=True, delay=1.0, attempts=2)


def run(auto, t0, seconds, on_back=True, at_rest=True, busy=False):
    """Feed samples for `seconds`; the times it said start."""
    starts, n = [], round(seconds / DT)
    for k in range(n):
        t = t0 + k * DT
        if auto.update(t, on_back, at_rest, busy):
            starts.append(t)
    return starts


def test_off_by_default_it_never_starts():
    assert AutoRightConfig().enabled is False
    assert run(AutoRight(), 0.0, 10.0) == []


def test_it_starts_once_after_the_delay_on_its_back_at_rest():
    auto = AutoRight(ON)
    starts = run(auto, 0.0, 1.5)
    assert len(starts) == 1 and starts[0] == pytest.approx(1.0, abs=1.5 * DT)


@pytest.mark.parametrize("state", [dict(on_back=False), dict(at_rest=False), dict(busy=True)],
                         ids=["upright or on its side", "moving", "an attempt running"])
def test_it_never_starts_upright_moving_or_during_an_attempt(state):
    assert run(AutoRight(ON), 0.0, 10.0, **state) == []


def test_motion_restarts_the_delay():
    auto = AutoRight(ON)
    assert run(auto, 0.0, 0.9) == []
    assert run(auto, 0.9, 0.05, at_rest=False) == []       # nudged
    starts = run(auto, 0.95, 1.5)
    assert len(starts) == 1 and starts[0] == pytest.approx(1.95, abs=1.5 * DT)


def test_after_an_attempt_the_delay_counts_from_its_end_even_at_rest():
    auto = AutoRight(ON)
    (t_start,) = run(auto, 0.0, 1.5)
    run(auto, t_start, 0.3, busy=True)
    auto.ended(t_start + 0.3, success=False)
    starts = run(auto, t_start + 0.3, 1.5)
    assert len(starts) == 1 and starts[0] == pytest.approx(t_start + 1.3, abs=1.5 * DT)


def test_attempts_that_fail_stop_at_their_count_until_the_robot_is_off_its_back():
    auto = AutoRight(ON)
    t = 0.0
    for _ in range(ON.attempts):
        (t,) = run(auto, t, 1.5)
        auto.ended(t, success=False)
    assert auto.exhausted and run(auto, t, 10.0) == []
    run(auto, t + 10.0, 0.1, on_back=False)                    # righted by hand, then put on its back again
    assert not auto.exhausted and len(run(auto, t + 10.1, 1.5)) == 1


def test_a_success_clears_the_count():
    auto = AutoRight(ON)
    (t,) = run(auto, 0.0, 1.5)
    auto.ended(t, success=False)
    (t,) = run(auto, t, 1.5)
    auto.ended(t, success=True)
    assert auto.tried == 0


@pytest.mark.parametrize("field, bad", [("delay", -1.0), ("attempts", 0)])
def test_bad_settings_are_refused_naming_the_parameter(field, bad):
    with pytest.raises(ParameterError, match=f"auto_right_{field}"):
        AutoRightConfig(**{field: bad})


# -- the thrust_optimizer on the in-process graph (lockstep) ---------------------------------------------------

def _graph(delay):
    import rclpy
    from rhex_flip.trial.graph import InProcessGraph
    from rhex_flip_msgs.msg import FlipState
    g = InProcessGraph(surface="linoleum", overrides={"thrust_optimizer": {"auto_right": True,
                                                                            "auto_right_delay": delay}})
    node = rclpy.create_node("auto_right_test", context=g.context)
    g.add_node(node)
    states = []
    node.create_subscription(FlipState, "rhex/flip_state", states.append, 1000)
    return g, states, start_for_goals(g, node)


def _wait(g, future, timeout=120.0):
    return wait_for(g.executor, future, timeout)


def _spin_until(g, states, done, timeout=300.0):
    assert spin_until(g.executor, lambda: bool(states) and done(states[-1]), timeout), \
        states[-1] if states else "no flip state"


def _t(state):
    return state.header.stamp.sec + state.header.stamp.nanosec * 1e-9


def test_auto_right_flips_the_robot_without_a_goal_and_then_leaves_it_standing():
    from rhex_flip_msgs.msg import FlipState
    g, states, _ = _graph(delay=0.5)
    with g:
        _spin_until(g, states, lambda s: s.autonomous)
        t_start = _t(states[-1])
        # lying at rest from ~0.3 s (gate: 0.2 s of rest), then the delay: not before
        assert t_start >= 0.5 and all(s.phase == FlipState.IDLE for s in states[:-1])
        _spin_until(g, states, lambda s: s.phase == FlipState.FLIPPED)
        assert states[-1].autonomous and states[-1].thrust_count == 1
        t_flip = _t(states[-1])
        _spin_until(g, states, lambda s: _t(s) > t_flip + 3.0)   # landed, standing: never started again
        after = [s for s in states if _t(s) > t_flip]
        assert all(s.phase == FlipState.FLIPPED for s in after), "an autonomous start on an upright robot"
        # the attempt is over once the robot lands (past the tail end face), and no other starts
        ended = next(i for i, s in enumerate(after) if not s.autonomous)
        assert _t(after[ended]) < t_flip + 1.0 and not any(s.autonomous for s in after[ended:])


def test_a_goal_during_the_delay_starts_at_once_and_is_its_own():
    from rhex_flip_msgs.action import SelfRight
    g, states, client = _graph(delay=30.0)
    with g:
        _spin_until(g, states, lambda s: _t(s) >= 1.0)
        handle = _wait(g, client.send_goal_async(SelfRight.Goal()))
        assert handle.accepted
        result = _wait(g, handle.get_result_async()).result
        assert result.success and result.thrusts == 1
        assert not any(s.autonomous for s in states)


def test_a_goal_during_an_autonomous_attempt_takes_it_over():
    from rhex_flip_msgs.action import SelfRight
    from rhex_flip_msgs.msg import FlipState
    g, states, client = _graph(delay=0.5)
    with g:
        _spin_until(g, states, lambda s: s.autonomous and s.phase == FlipState.THRUST_I)
        assert not _wait(g, client.send_goal_async(SelfRight.Goal(controller="open_loop"))).accepted
        handle = _wait(g, client.send_goal_async(SelfRight.Goal()))
        assert handle.accepted
        n = len(states)
        result = _wait(g, handle.get_result_async()).result
        assert result.success and result.thrusts == 1 and result.message == "flipped"
        assert not any(s.autonomous for s in states[n + 5:])     # the goal's now
