"""The self_right action on the in-process graph: refusals, a second goal, cancel."""
import numpy as np
import rclpy
from action_msgs.msg import GoalStatus

from rhex_flip.nodes.clock_utils import stamp_ns
from rhex_flip.trial.graph import InProcessGraph
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import Attitude, FlipState, HipTorque
from ros_helpers import spin_until, start_for_goals, wait_for


def wait(graph, future, timeout=60.0):
    return wait_for(graph.executor, future, timeout)


def listen(node, *topics):
    """One list per (message type, topic) that collects what node receives on it."""
    inboxes = [[] for _ in topics]
    for (msg_type, topic), inbox in zip(topics, inboxes):
        node.create_subscription(msg_type, topic, inbox.append, 100)
    return inboxes


def test_goal_refusal_second_goal_and_cancel_mid_thrust():
    with InProcessGraph(surface="linoleum") as g:
        node = rclpy.create_node("action_test", context=g.context)
        g.add_node(node)
        torques, states = listen(node, (HipTorque, "rhex/hip_torque"), (FlipState, "rhex/flip_state"))
        client = start_for_goals(g, node)
        while not states:
            g.spin_once(0.01)
        # Just started: not yet at rest for 0.2 s -> refused.
        assert not wait(g, client.send_goal_async(SelfRight.Goal())).accepted
        while states[-1].header.stamp.sec < 1:
            g.spin_once(0.01)
        assert not wait(g, client.send_goal_async(SelfRight.Goal(controller="rocket"))).accepted
        handle = wait(g, client.send_goal_async(SelfRight.Goal()))
        assert handle.accepted
        assert not wait(g, client.send_goal_async(SelfRight.Goal())).accepted  # a flip is running
        while states[-1].phase != FlipState.THRUST_I:
            g.spin_once(0.01)
        n_before = len(torques)
        cancel = wait(g, handle.cancel_goal_async())
        assert len(cancel.goals_canceling) == 1
        result = wait(g, handle.get_result_async())
        assert result.status == GoalStatus.STATUS_CANCELED
        assert result.result.message == "canceled" and not result.result.success
        for _ in range(100):
            g.spin_once(0.01)
        after = [t for t in torques[n_before:] if t.header.stamp.sec * 1e9 + t.header.stamp.nanosec
                 > result.result.duration * 1e9 + 1.0e9 + 0.01e9]
        assert after, "the optimizer keeps commanding after the cancel"
        tau = np.array([t.motor_torque for t in after])
        assert np.all(np.isfinite(tau))
        assert all(t.status != "optimal" for t in after)  # no thrust after the cancel
        assert states[-1].phase in (FlipState.IDLE, FlipState.ABORTED)
        node.destroy_node()


def test_after_a_flip_and_a_reset_a_second_goal_flips_again():
    """The robot put back on its back (rhex_sim/reset, as by hand): the estimator re-levels at rest, the
    second goal is accepted and flips (it had stayed upright in the estimate and sat refused or stuck)."""
    from rhex_flip_msgs.srv import ResetSim
    with InProcessGraph(surface="linoleum") as g:
        node = rclpy.create_node("action_test", context=g.context)
        g.add_node(node)
        reset = node.create_client(ResetSim, "rhex_sim/reset")
        client = start_for_goals(g, node)
        assert spin_until(g.executor, reset.service_is_ready, 60.0)
        sim, est = g.nodes["rhex_sim"], g.nodes["attitude_estimator"].est
        results = []
        for attempt in range(2):
            # at rest 0.2 s after the accelerometer settles (its 0.1 s steadiness filter forgets the reset's
            # 2 g step in ~0.75 s), then the start gate's 0.2 s: 2 s after the reset
            t_rest = sim.sim.time + (1.0 if attempt == 0 else 2.0)
            while sim.sim.time < t_rest:
                g.spin_once(0.01)
            handle = wait(g, client.send_goal_async(SelfRight.Goal()))
            assert handle.accepted, f"goal {attempt + 1} refused"
            results.append(wait(g, handle.get_result_async(), 120.0).result)
            assert wait(g, reset.call_async(ResetSim.Request())).success
        assert [r.success for r in results] == [True, True], [r.message for r in results]
        assert est.relevels >= 1
        node.destroy_node()


def test_a_goal_with_the_legs_left_anywhere_thrusts_from_rest_in_one_thrust():
    """Legs left where a fall put them (rhex_sim/reset with hip angles, the closed-loop test's draw 0, which
    flipped in three thrusts when Thrust I started before the drop had settled): Pose I swings them back, Pose II
    waits for the estimator's rest, and the flip takes one thrust."""
    from rhex_flip_msgs.srv import ResetSim
    hips = np.random.default_rng(100).uniform(-np.pi, np.pi, 6)
    with InProcessGraph(surface="linoleum") as g:
        node = rclpy.create_node("action_test", context=g.context)
        g.add_node(node)
        states, attitude = listen(node, (FlipState, "rhex/flip_state"), (Attitude, "rhex/attitude"))
        reset = node.create_client(ResetSim, "rhex_sim/reset")
        client = start_for_goals(g, node)
        assert spin_until(g.executor, reset.service_is_ready, 60.0)
        assert wait(g, reset.call_async(ResetSim.Request(hip_angles=hips.tolist()))).success
        sim = g.nodes["rhex_sim"]
        while sim.sim.time < 2.0:                    # at rest, and the start gate's 0.2 s of it
            g.spin_once(0.01)
        handle = wait(g, client.send_goal_async(SelfRight.Goal()))
        assert handle.accepted
        result = wait(g, handle.get_result_async(), 120.0).result
        assert result.success and result.thrusts == 1, result.message
        pose_i = next(stamp_ns(s.header.stamp) for s in states if s.phase == FlipState.POSE_I)
        pose_ii = next(stamp_ns(s.header.stamp) for s in states if s.phase == FlipState.POSE_II)
        rest_at = {stamp_ns(a.header.stamp): a.at_rest for a in attitude}
        assert pose_ii > pose_i and rest_at[pose_ii], (pose_i, pose_ii)
        node.destroy_node()
