"""A sample offered again is answered again, unchanged, by every node of the chain.

A lockstep rhex_sim re-offers its first sample until someone answers it (the
graph may still be coming up). A node that dropped the repeat as out of order,
after it had answered the first offer that was lost further down the chain,
would leave the simulator waiting for ever; one that processed it again would
integrate the sample twice.
"""
import math

import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, Imu, JointState

from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorNode
from rhex_flip.nodes.thrust_optimizer import ThrustOptimizerNode
from rhex_flip.nodes.toe_stiction_detector import ToeStictionDetectorNode
from rhex_flip_msgs.msg import Attitude, HipTorque, ToeContact
from node_harness import Harness, stamp
from test_bad_input import attitude, battery, imu, joints, now_s

PERIOD = 0.002


def contact(t):
    m = ToeContact(in_contact=[True, True, True])
    m.header.stamp = stamp(t)
    return m


def legs(k):
    """Hip angles that move from sample to sample, so that each answer depends on its sample."""
    return tuple(math.pi - 0.05 * k * (i + 1) for i in range(6))


# node class, output (type, topic), inputs (type, topic, message of (time, sample index)); the last input is the
# one the node answers on (StampSync's primary), sent after the others
CHAIN = {
    "attitude_estimator": (AttitudeEstimatorNode, (Attitude, "rhex/attitude"), [
        (JointState, "joint_states", lambda t, k: joints(t, position=legs(k))),
        (Imu, "imu/data_raw", lambda t, k: imu(t, gyro=(0.0, 0.3 * k, 0.0)))]),
    "toe_stiction_detector": (ToeStictionDetectorNode, (ToeContact, "rhex/toe_contact"), [
        (JointState, "joint_states", lambda t, k: joints(t, position=legs(k))),
        (Attitude, "rhex/attitude", lambda t, k: attitude(t, pitch=0.02 * k, rate=1.0 * k, acc=40.0 * k))]),
    "thrust_optimizer": (ThrustOptimizerNode, (HipTorque, "rhex/hip_torque"), [
        (JointState, "joint_states", lambda t, k: joints(t, position=legs(k), velocity=(0.5 * k,) * 6)),
        (Attitude, "rhex/attitude", lambda t, k: attitude(t, pitch=0.01 * k)),
        (ToeContact, "rhex/toe_contact", lambda t, k: contact(t))]),
}


def run(name, order):
    """Feed the samples of `order` (indices, repeats allowed) one at a time; returns (answers, counters)."""
    node_class, (out_type, out_topic), inputs = CHAIN[name]
    with Harness(node_class, use_sim_time=True) as h:
        out = h.listen(out_type, out_topic)
        pubs = [(h.publisher(tp, topic), make) for tp, topic, make in inputs]
        p_bat, p_clock = h.publisher(BatteryState, "battery"), h.publisher(Clock, "/clock")
        wanted = [p for p, _ in pubs] + [p_clock] + ([p_bat] if node_class is ThrustOptimizerNode else [])
        assert h.spin_until(lambda: all(p.get_subscription_count() for p in wanted), 5.0)
        t0 = 10.0  # sim time: the same stamps in every run, never stale
        p_bat.publish(battery(t0 - 0.01))
        for k in order:
            t = t0 + k * PERIOD
            p_clock.publish(Clock(clock=stamp(t)))
            assert h.spin_until(lambda: abs(now_s(h.node) - t) < 1e-9, 2.0)
            n = len(out)
            for p, make in pubs:
                p.publish(make(t, k))
            assert h.spin_until(lambda: len(out) > n, 2.0), f"{name}: sample {k} not answered"
        return out, dict(h.node.diag.counters)  # (its /diagnostics go at 1 Hz of the frozen sim clock)


@pytest.mark.parametrize("name", list(CHAIN))
def test_a_repeated_sample_gets_the_same_answer_and_is_not_processed_twice(name):
    plain, _ = run(name, [0, 1, 2, 3])
    repeated, counters = run(name, [0, 1, 2, 2, 3])
    fields = [f for f in plain[0].get_fields_and_field_types() if f != "header"]
    if name == "thrust_optimizer":
        fields.remove("solve_time")  # a measured time, not an answer

    def answer(m):
        """The message's fields, comparable: arrays as lists, nested messages as their repr."""
        values = [getattr(m, f) for f in fields]
        return [v.tolist() if hasattr(v, "tolist") else repr(v) if hasattr(v, "get_fields_and_field_types") else v
                for v in values]

    # the second answer to sample 2 repeats the first; the answer to 3 is the one without a repeat
    assert repeated[3].header.stamp == repeated[2].header.stamp and answer(repeated[3]) == answer(repeated[2])
    assert [answer(m) for m in repeated[:3] + repeated[4:]] == [answer(m) for m in plain]
    assert counters.get("repeated_samples") == 1 and not counters.get("rejected_out_of_order")
