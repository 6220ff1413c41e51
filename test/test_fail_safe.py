"""Fail-safe behaviour: stale commands zero the motors, a killed optimizer stops them, a restarted one rejoins."""
from pathlib import Path

import numpy as np
import pytest
import rclpy
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, JointState

from rhex_flip.model.motor import duty_from_torque
from rhex_flip.model.params import load_robot
from rhex_flip.nodes.duty_mapper import DutyMapperNode
from rhex_flip.trial.bag_io import load_trial
from rhex_flip.trial.kill_plan import KillPlan
from rhex_flip.trial.runner import TrialError, TrialOptions, run_trial
from rhex_flip_msgs.msg import HipTorque, MotorDuty
from node_harness import Harness, stamp
from test_bad_input import battery, joints, torque

ROBOT = load_robot()
PERIOD = 0.002
TIMEOUT = 0.02  # duty_mapper command_timeout (default)


def test_stale_torque_command_zeroes_duty_within_20ms_of_node_clock_then_a_new_optimizer_is_followed():
    with Harness(DutyMapperNode, use_sim_time=True) as h:
        out = h.listen(MotorDuty, "motor/duty")
        p_clock = h.publisher(Clock, "/clock")
        p_tau, p_js, p_bat = (h.publisher(*a) for a in ((HipTorque, "rhex/hip_torque"), (JointState, "joint_states"),
                                                       (BatteryState, "battery")))
        assert h.spin_until(lambda: all(p.get_subscription_count() for p in (p_clock, p_tau, p_js, p_bat)), 5.0)
        speed = (2.0, -2.0, 1.0, -1.0, 0.5, -0.5)

        def sample(t, tau=None, publisher=p_tau):
            """One 2 ms sample on the node's (sim) clock: clock, joint state, maybe the command answering it."""
            p_clock.publish(Clock(clock=stamp(t)))
            h.spin_until(lambda: abs(h.node.get_clock().now().nanoseconds * 1e-9 - t) < 1e-9, 2.0)
            p_js.publish(joints(t, velocity=speed))
            if tau is not None:
                publisher.publish(torque(t, tau))
            n = len(out)
            h.spin_until(lambda: any(m.header.stamp == stamp(t) for m in out[n:]), 0.3)
            h.spin(0.01)
            answers = [m for m in out[n:] if m.header.stamp == stamp(t)]
            return answers[-1].duty if answers else None

        t0 = 10.0
        p_bat.publish(battery(t0 - 0.01))
        tau = np.array([1.0, -1.0, 0.5, -0.5, 0.2, -0.2])
        for k in range(5):
            d = sample(t0 + k * PERIOD, tau)
        np.testing.assert_allclose(d, duty_from_torque(ROBOT, tau, np.array(speed), 23.5), rtol=1e-12)
        t_last = t0 + 4 * PERIOD  # the optimizer dies: no command answers the samples from here on
        first_zero = None
        for k in range(1, 20):
            t = t_last + k * PERIOD
            d = sample(t)
            if d is not None and not np.any(d):
                first_zero = t
                break
            assert d is None  # no answer while the command is fresh (the simulator's latch holds the duty)
        # The first sample without a command is due at t_last + PERIOD; from there the duty is zero within 20 ms.
        assert first_zero is not None and first_zero - (t_last + PERIOD) <= TIMEOUT + 1e-9
        for k in range(1, 4):  # and stays zero, answering every sample
            assert not np.any(sample(first_zero + k * PERIOD))
        # A restarted optimizer (a new node: other participant, same topic) is followed at once, even when
        # its first command comes longer after the last than a stray stamp may jump (StampOrder.max_gap_ns).
        new = rclpy.create_node("thrust_optimizer", context=h.context)
        h.executor.add_node(new)
        p_new = new.create_publisher(HipTorque, "rhex/hip_torque", 10)
        assert h.spin_until(lambda: p_new.get_subscription_count() > 0, 5.0)
        tau2 = np.array([-0.8, 0.8, 0.3, -0.3, 0.0, 0.1])
        t = first_zero + 1.5
        p_bat.publish(battery(t - 0.01))
        d = sample(t, tau2, publisher=p_new)
        np.testing.assert_allclose(d, duty_from_torque(ROBOT, tau2, np.array(speed), 23.5), rtol=1e-12)
        new.destroy_node()


@pytest.mark.parametrize("text, why", [("thrust_optimizer", "NODE@PHASE"), ("rhex_sim@THRUST_I", "NODE@PHASE"),
                                       ("duty_mapper@JUMP", "phase must be"), ("duty_mapper@START+x", "delay")])
def test_kill_option_is_validated(text, why):
    with pytest.raises(TrialError, match=why):
        KillPlan.parse(text)


def test_a_restarted_node_that_stays_deaf_is_restarted_again_then_left(monkeypatch):
    """FastDDS#5469: a participant started in place of a SIGKILLed one can publish yet receive nothing. The
    trial's supervisor restarts a node that has not answered REJOIN_RETRY after its start, MAX_RESTARTS
    starts in all, and stops once the graph answers."""
    from types import SimpleNamespace
    from rhex_flip.control.flip_machine import Phase
    from rhex_flip.trial import kill_plan
    events, clock = [], [0.0]
    monkeypatch.setattr(kill_plan, "kill_process", lambda proc: events.append(("kill", proc)))
    monkeypatch.setattr(kill_plan, "start_process", lambda name, *a, **k: events.append(("start", name)) or name)
    monkeypatch.setattr(kill_plan.time, "monotonic", lambda: clock[0])
    killer = kill_plan.Killer(KillPlan.parse("thrust_optimizer@THRUST_I+0.5"), {"thrust_optimizer": "p0"},
                              {"thrust_optimizer": ["cmd"]}, Path("/nonexistent"))
    client = SimpleNamespace(phase=Phase.THRUST_I, t=1.0, t_answered=1.0, t_answered_run=0.0)

    def at(wall, t, answered=None, run_since=None):
        clock[0], client.t = wall, t
        client.t_answered = client.t_answered if answered is None else answered
        client.t_answered_run = client.t_answered_run if run_since is None else run_since
        killer.poll(client)
    at(0.0, 1.0)                      # killed
    at(1.0, 1.6)                      # restarted 0.6 s of sim time later
    assert events == [("kill", "p0"), ("start", "thrust_optimizer")] and killer.restarts == 1
    at(1.0 + kill_plan.REJOIN_RETRY - 0.1, 3.0)   # not yet
    assert killer.restarts == 1
    at(1.0 + kill_plan.REJOIN_RETRY + 0.1, 3.1)   # deaf: once more
    assert killer.restarts == 2 and events[-2:] == [("kill", "thrust_optimizer"), ("start", "thrust_optimizer")]
    assert killer.t_restart == 3.1
    at(20.0, 3.5, answered=3.4, run_since=3.3)   # the second start answers: it stays
    assert killer.rejoin_wall == pytest.approx(19.0)
    assert not killer.steady(client)                # but the goal waits for REJOIN_STEADY of answers
    at(21.0, 3.3 + kill_plan.REJOIN_STEADY + 0.01, answered=3.3 + kill_plan.REJOIN_STEADY)
    assert killer.steady(client)
    client.t_answered_run = 3.0                      # a run begun before the (second) start does not count
    assert not killer.steady(client)
    at(100.0, 9.0)
    assert killer.restarts == 2 and killer.record()["restarts"] == 2
    # one that never answers gets MAX_RESTARTS starts, then the trial's rejoin_timeout ends it
    killer = kill_plan.Killer(KillPlan.parse("thrust_optimizer@THRUST_I+0.5"), {"thrust_optimizer": "p0"},
                              {"thrust_optimizer": ["cmd"]}, Path("/nonexistent"))
    client.t_answered = 1.0
    at(0.0, 1.0)
    for k in range(20):
        at(1.0 + k * kill_plan.REJOIN_RETRY, 1.6 + k)
    assert killer.restarts == kill_plan.MAX_RESTARTS and killer.rejoin_wall is None


@pytest.mark.parametrize("layout", [dict(single_process=True), dict(composed=True)], ids=["single", "composed"])
def test_kill_needs_a_process_per_node(tmp_path, layout):
    with pytest.raises(TrialError, match="a process per node"):
        run_trial(TrialOptions(kill="thrust_optimizer@THRUST_I", bag=str(tmp_path / "b"), **layout))


def _by_stamp(reader, topic):
    out = {}
    for c, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == topic]):
        m = reader.deserialize(raw, c.msgtype)
        out[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m
    return out


@pytest.fixture(scope="module")
def killed_trial(tmp_path_factory):
    bag = tmp_path_factory.mktemp("kill") / "bag"
    s = run_trial(TrialOptions(kill="thrust_optimizer@THRUST_I+0.5", bag=str(bag)))
    return s, bag


def test_optimizer_killed_mid_thrust_zeroes_the_motors_within_20ms_and_the_bag_stays_readable(killed_trial):
    s, bag = killed_trial
    assert s.kill["t_kill"] is not None and s.kill["phase"] == "THRUST_I"
    with AnyReader([bag]) as r:
        torque_msgs, duty = _by_stamp(r, "/rhex/hip_torque"), _by_stamp(r, "/motor/duty")
    t_kill = int(round(s.kill["t_kill"] * 1e9))
    t_restart = int(round(s.kill["t_restart"] * 1e9))
    # the old optimizer's last command, and the mapper's answers after it, up to the restart
    last_cmd = max(k for k in torque_msgs if k < t_restart)
    assert last_cmd >= t_kill - 10**7  # it died while thrusting
    last_duty = max(k for k in duty if k <= last_cmd)   # its answer (a recorder on a loaded machine missed one)
    assert last_cmd - last_duty <= 10**7 and np.any(duty[last_duty].duty)  # the thrust was on
    after = sorted(k for k in duty if last_cmd < k < t_restart)
    zeros = [k for k in after if not np.any(duty[k].duty)]
    assert zeros, "the duty mapper never zeroed the motors"
    assert not any(np.any(duty[k].duty) for k in after if k >= zeros[0])  # and kept them at zero
    assert (zeros[0] - (last_cmd + 2_000_000)) * 1e-9 <= TIMEOUT + 1e-9
    # readable by both readers, the same messages in each
    trial = load_trial(bag)
    counts = {}
    with open(next(Path(bag).glob("*.mcap")), "rb") as f:
        for _, channel, _, _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/motor/duty", "/rhex/hip_torque", "/imu/data_raw"]):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts == {t: trial.topics[t].count for t in counts} and len(counts) == 3


def test_restarted_optimizer_rejoins_and_the_duty_mapper_follows_its_commands(killed_trial):
    s, bag = killed_trial
    with AnyReader([bag]) as r:
        torque_msgs, duty = _by_stamp(r, "/rhex/hip_torque"), _by_stamp(r, "/motor/duty")
        js, bat = _by_stamp(r, "/joint_states"), _by_stamp(r, "/battery")
    t_restart = int(round(s.kill["t_restart"] * 1e9))
    new = sorted(k for k in torque_msgs if k > t_restart)
    assert len(new) > 200, "the restarted optimizer does not answer the samples"
    # The bag ends mid-loop: the last samples' duty answers may come after it closed.
    answered = [k for k in new if k in duty]
    assert answered == new[:len(answered)] and len(new) - len(answered) <= 5
    v_times = np.array(sorted(bat))

    def mapped(k):
        tau = np.asarray(torque_msgs[k].motor_torque)
        v = bat[v_times[max(0, np.searchsorted(v_times, k, side="left") - 1)]].voltage
        return np.clip(duty_from_torque(ROBOT, tau, np.asarray(js[k].velocity), v), -1.0, 1.0)
    # Joining a running graph, the new node's endpoints match one by one: until the duty mapper hears it,
    # the mapper answers each sample with zero duty, and the simulator steps on (seen once in 20 runs: for
    # 0.29 s of sim time after the goal's first command). It hears it within 0.5 s; from the first command
    # it follows, it follows every one, and every sample is answered in lockstep (2 ms apart).
    first_active = next(k for k in new if np.any(torque_msgs[k].motor_torque))
    first_followed = next(k for k in answered if np.any(duty[k].duty))
    assert first_followed - first_active <= 500_000_000
    following = [k for k in answered if k >= first_followed]
    assert np.all(np.diff(following) == 2_000_000)
    for k in following:
        np.testing.assert_allclose(duty[k].duty, mapped(k), rtol=1e-9, atol=1e-12)
    assert sum(bool(np.any(torque_msgs[k].motor_torque)) for k in following) > 100  # the goal went again
    assert s.success and s.thrusts >= 1, s.message
