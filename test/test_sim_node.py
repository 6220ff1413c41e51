"""rhex_sim as a node: publishes every topic at 500 Hz in both clock modes and answers duty."""
import time

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import BatteryState, Imu, JointState

from rhex_flip.model.motor import torque_from_duty
from rhex_flip.model.params import load_robot
from rhex_flip.nodes.base import make_executor
from rhex_flip.nodes.rhex_sim import RhexSimNode
from rhex_flip_msgs.msg import BodyState, MotorDuty
from ros_helpers import RosContext, spin_until


class Probe:
    """Counts the sim's topics and answers each sample with a chosen duty (lockstep)."""

    def __init__(self, node, answer=None):
        self.node, self.answer = node, answer
        self.msgs = {"imu": [], "joints": [], "battery": [], "truth": []}
        self.received = []  # [s, system clock] receipt time of each joint-state message
        node.create_subscription(Imu, "imu/data_raw", lambda m: self.msgs["imu"].append(m), 100)
        node.create_subscription(JointState, "joint_states", self.on_joints, 100)
        node.create_subscription(BatteryState, "battery", lambda m: self.msgs["battery"].append(m), 100)
        node.create_subscription(BodyState, "rhex/ground_truth", lambda m: self.msgs["truth"].append(m), 100)
        self.pub = node.create_publisher(MotorDuty, "motor/duty", 10)

    def on_joints(self, m):
        self.msgs["joints"].append(m)
        self.received.append(time.time())
        if self.answer is not None:
            duty = MotorDuty(duty=self.answer(m))
            duty.header.stamp = m.header.stamp
            self.pub.publish(duty)


def run_sim(mode, answer, duration, **params):
    with RosContext() as ctx:
        overrides = [Parameter("clock_mode", value=mode)] + [Parameter(k, value=v) for k, v in params.items()]
        sim = RhexSimNode(context=ctx, parameter_overrides=overrides)
        probe_node = rclpy.create_node("probe", context=ctx)
        probe = Probe(probe_node, answer)
        ex = make_executor(ctx)
        ex.add_node(sim)
        ex.add_node(probe_node)
        t0 = time.monotonic()
        spin_until(ex, lambda: time.monotonic() - t0 > duration, timeout=duration + 1)
        counters = dict(sim.diag.counters)
        sim.destroy_node()
        probe_node.destroy_node()
    probe.msgs["received"] = np.array(probe.received)
    return probe.msgs, counters


def stamps(msgs):
    return np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])


def test_lockstep_steps_once_per_answer_at_500_hz_of_sim_time():
    msgs, _ = run_sim("lockstep", lambda m: [0.0] * 6, 3.0)
    t = stamps(msgs["joints"])
    assert len(t) > 200
    np.testing.assert_allclose(np.diff(t), 0.002, atol=1e-9)  # one sample per answer, 2 ms of sim time each
    for key in ("imu", "truth"):  # every sample publishes all topics with the same stamp
        other = stamps(msgs[key])
        assert abs(len(other) - len(t)) <= 2 and np.isin(other[1:-1], t).all()
    assert 0 < len(msgs["battery"]) <= len(t) // 10 + 1


def test_lockstep_answer_drives_the_motors_one_period_later():
    duty = np.array([0.3, 0.3, 0.3, 0.3, 0.3, 0.3])
    msgs, _ = run_sim("lockstep", lambda m: duty if m.header.stamp.nanosec >= 10_000_000 or m.header.stamp.sec else [0.0] * 6, 2.0)
    effort = {round(s, 4): np.asarray(m.effort) for s, m in zip(stamps(msgs["joints"]), msgs["joints"])}
    assert np.allclose(effort[0.01], 0.0, atol=0.05)   # the answer to the 10 ms sample acts from 12 ms
    assert np.all(effort[0.014] > 1.0)                   # positive duty: positive hip torque (eq. 14)


def test_realtime_keeps_the_physics_on_the_wall_clock_and_counts_what_it_skips():
    """Realtime: each 2 ms tick steps the physics up to the wall clock and publishes the newest sample, stamped
    with its physics time. After a late tick (a loaded machine) the periods in between are stepped unpublished
    and counted: every stamp gap is a whole number of periods, the stamps span the wall time, and the samples
    published + late ticks account for that span (they had over-counted it, 179 + 1181 for 1262)."""
    msgs, counters = run_sim("realtime", lambda m: [0.0] * 6, 3.0)
    t, received = stamps(msgs["joints"]), msgs["received"]
    assert np.all(np.diff(t) > 0) and t[-1] - t[0] > 2.0
    periods = np.diff(t) / 0.002
    np.testing.assert_allclose(periods, np.round(periods), atol=1e-3)   # physics time: whole periods
    lag = received - t
    # Published as the wall clock reaches its stamp: never before it, and not stamped behind it (the best
    # delivery is prompt; how late the rest arrive is this machine's load, latency_bench's figure).
    assert -1.5e-3 < lag.min() < 0.005, (lag.min(), np.median(lag))
    assert t[-1] - t[0] == pytest.approx(received[-1] - received[0], abs=0.05)   # the physics kept up
    stepped = int(round((t[-1] - t[0]) / 0.002))
    late = counters.get("late_ticks", 0)   # also counts what was skipped before the first received sample
    assert len(t) - 1 <= stepped <= len(t) - 1 + late
    assert len(t) - 1 + late == pytest.approx(stepped, rel=0.05), (len(t), counters)
    for key in ("imu", "truth"):  # every sample publishes all topics with the same stamp (the last few of
        other = stamps(msgs[key])  # either topic may still be in flight when the probe stops)
        end = min(t[-1], other[-1])
        assert np.array_equal(other[other <= end], t[t <= end]) and abs(len(other) - len(t)) <= 5, (key, len(other), len(t))


def test_watchdog_zeroes_a_duty_older_than_20_ms():
    """Realtime: one burst of duty commands, then silence: the torque stops within 20 ms + a period of the last
    command's arrival (the drivers' clock: on a loaded machine a command can arrive well after it was sent)."""
    state = {"n": 0}

    def answer(m):
        state["n"] += 1
        return [0.5] * 6 if 100 < state["n"] <= 150 else None

    with RosContext() as ctx:
        sim = RhexSimNode(context=ctx, parameter_overrides=[Parameter("clock_mode", value="realtime")])
        node = rclpy.create_node("probe", context=ctx)
        pub = node.create_publisher(MotorDuty, "motor/duty", 10)
        efforts = []

        robot = load_robot()

        def on_joints(m):
            # torque beyond what zero duty gives at this speed (zero duty brakes through back-EMF)
            excess = np.asarray(m.effort) - torque_from_duty(robot, 0.0, np.asarray(m.velocity), 23.5)
            efforts.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, np.abs(excess).max()))
            d = answer(m)
            if d is not None:
                pub.publish(MotorDuty(duty=d))
                state["last_sent"] = time.time()  # stamps are on the system clock too
        node.create_subscription(JointState, "joint_states", on_joints, 100)
        ex = make_executor(ctx)
        ex.add_node(sim)
        ex.add_node(node)
        assert spin_until(ex, lambda: state["n"] > 400, timeout=60)   # ~1 s idle; a loaded machine took > 10 s
        trips = sim.latch.watchdog_trips
        # the last command's arrival on the drivers' steady clock, on the system clock the stamps use
        last_rx = sim.latch.last_received + (time.time() - time.monotonic())
        sim.destroy_node()
        node.destroy_node()
    t = np.array([e[0] for e in efforts])
    tau = np.array([e[1] for e in efforts])
    driven = t[tau > 1.0]
    assert driven.size > 10
    assert last_rx >= state["last_sent"] - 1e-3   # the last duty, sent in answer to the 150th sample, arrived
    after = tau[t > last_rx + 0.020 + 0.004]
    # only the zero-duty (braking) torque acts: what is left is the braking model evaluated at the encoder
    # velocity, which lags the decelerating legs (up to ~0.12 N m seen), against ~2 N m while driven
    assert after.size > 50 and after.max() < 0.25, after.max()
    assert trips >= 1


def test_a_command_times_out_on_the_drivers_clock_when_the_world_waits():
    """Real time: when the physics falls behind past max_catch_up the world waits (its time base moves on, so
    now_s() steps back); the watchdog still times the last command on the steady clock of its arrival."""
    with RosContext() as ctx:
        sim = RhexSimNode(context=ctx, parameter_overrides=[Parameter("clock_mode", value="realtime")])
        sim.on_duty(MotorDuty(duty=[0.5] * 6))
        assert sim.latch.for_next_step(sim.driver_s()).any()
        sim._t0_ns += 100_000_000   # 0.1 s of lost periods
        time.sleep(0.03)
        assert not sim.latch.for_next_step(sim.driver_s()).any()   # 30 ms after it came: zero
        sim.destroy_node()


def test_bad_duty_is_rejected_per_motor_and_counted():
    bad = [np.nan, 2.0, -np.inf, 0.0, 0.0, 0.0]
    msgs, counters = run_sim("lockstep", lambda m: bad, 1.5)
    efforts = np.array([m.effort for m in msgs["joints"][5:]])
    assert np.all(np.isfinite(efforts))
    assert np.allclose(efforts[:, :3], 0.0, atol=1e-9)  # rejected motors: zero torque, never integrated
    assert counters.get("rejected_motor_commands", 0) >= 3 * (len(msgs["joints"]) - 5)
