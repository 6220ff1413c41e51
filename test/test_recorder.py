"""BagRecorder: what a trial publishes is what the bag holds, read by rosbags and by mcap, even when interrupted."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from action_msgs.msg import GoalStatus, GoalStatusArray
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, Imu, JointState

from rhex_flip.trial.bag_io import is_cut_short, load_trial, recover_bag
from rhex_flip.trial.recorder import SUITE_TOPICS, BagRecorder, message_class, topic_qos
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import Attitude, BodyState, FlipState, HipTorque, MotorDuty, ToeContact
from ros_helpers import RosContext, spin_until

PERIOD = 0.002  # [s]: the suite's 500 Hz
FAST = ["imu/data_raw", "imu/data", "joint_states", "motor/duty", "rhex/hip_torque", "rhex/attitude",
        "rhex/toe_contact", "rhex/ground_truth", "/clock"]
EVERY = {"rhex/flip_state": 10, "battery": 50, "self_right/_action/feedback": 50,
         "/diagnostics": 250, "self_right/_action/status": 250}  # ticks between messages of the slower topics


def message(topic, k):
    """Message k of a topic: header stamp (or equivalent) = k ms, and recognisable custom fields."""
    msg = message_class(SUITE_TOPICS[topic])()
    if topic == "/clock":
        msg.clock.sec, msg.clock.nanosec = divmod(k * 1_000_000, 10**9)
    elif topic == "self_right/_action/feedback":
        msg.feedback.thrusts, msg.feedback.phase_name = k, "THRUST_I"
    elif topic == "self_right/_action/status":
        msg.status_list = [GoalStatus(status=GoalStatus.STATUS_EXECUTING)]
    else:
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
    if topic == "rhex/hip_torque":
        msg.pair_torque, msg.predicted_tail_normal_force, msg.status = [k, -k, 0.5 * k], 0.25 * k, "optimal"
    elif topic == "rhex/flip_state":
        msg.phase, msg.thrust_count, msg.phase_name = FlipState.THRUST_I, k, "THRUST_I"
    elif topic == "rhex/ground_truth":
        msg.toe_contact, msg.tail_normal_force = [True, k % 2 == 0, False], float(k)
    return msg


def bag_name(topic):
    """The topic's name in the bag (the recorder's node is in the root namespace)."""
    return "/" + topic.lstrip("/")


def resolved(by_topic: dict) -> dict:
    return {bag_name(t): v for t, v in by_topic.items()}


def publisher_qos(topic):
    """As the suite's publishers: the recorder's QoS, but a reliable /clock (the simulator's)."""
    return topic_qos("/rhex/attitude") if topic == "/clock" else topic_qos(bag_name(topic))


def read_with_mcap(bag):
    """(count, decoded messages) per topic with mcap + mcap_ros2, not rosbags.

    Messages of 'pkg/action/...' types are counted, not decoded: mcap_ros2 0.6
    rejects such field types in a ros2msg schema.
    """
    counts, decoded, decoder = {}, {}, DecoderFactory()
    with open(next(bag.glob("*.mcap")), "rb") as stream:
        for schema, channel, msg in make_reader(stream).iter_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if "/action/" not in schema.name:
                decoded.setdefault(channel.topic, []).append(decoder.decoder_for("cdr", schema)(msg.data))
    return counts, decoded


def stamp_ms(msg):
    stamp = getattr(msg, "clock", None) or msg.header.stamp
    return round(stamp.sec * 1000 + stamp.nanosec / 1e6)


class TrialSource:
    """A test node publishing the suite's topics: FAST ones every tick, the others every EVERY[topic] ticks."""

    def __init__(self, ctx, topics):
        self.node = rclpy.create_node("trial_source", context=ctx)
        self.pubs = {t: self.node.create_publisher(message_class(SUITE_TOPICS[t]), t, publisher_qos(t))
                     for t in topics}
        self.sent = {t: 0 for t in topics}
        self.sent_at = {t: [] for t in topics}  # [s, the node clock, as the recorder's log time] of each publish
        self.ticks = 0

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def tick(self):
        for topic, pub in self.pubs.items():
            if self.ticks % EVERY.get(topic, 1) == 0:
                pub.publish(message(topic, self.ticks))
                self.sent[topic] += 1
                self.sent_at[topic].append(self.node.get_clock().now().nanoseconds * 1e-9)
        self.ticks += 1

    def run(self, executor, seconds, until=lambda: False):
        """Publish at 500 Hz on a wall-clock schedule for `seconds` (or until `until()`)."""
        start = time.monotonic()
        while time.monotonic() - start < seconds and not until():
            while self.ticks * PERIOD <= time.monotonic() - start:
                self.tick()
            executor.spin_once(timeout_sec=PERIOD / 2)
        return time.monotonic() - start


def test_bag_holds_every_topic_at_its_rate_and_reads_back_with_rosbags_and_mcap(tmp_path):
    bag = tmp_path / "trial"
    with RosContext() as ctx:
        executor = EventsExecutor(context=ctx)
        recorder_node = rclpy.create_node("recorder", context=ctx)
        source = TrialSource(ctx, FAST + list(EVERY))
        executor.add_node(recorder_node)
        executor.add_node(source.node)
        with BagRecorder(recorder_node, bag) as recorder:
            assert spin_until(executor, source.matched, timeout=10.0)
            elapsed = source.run(executor, 1.5)
            spin_until(executor, lambda: recorder.counts == resolved(source.sent), timeout=2.0)  # drain
        executor.shutdown()
    assert source.ticks / elapsed == pytest.approx(500, rel=0.02)

    trial = load_trial(bag)
    assert set(trial.topics) == set(resolved(SUITE_TOPICS))
    for topic, sent in source.sent.items():
        stats = trial.topics[bag_name(topic)]
        assert stats.count == sent, topic
        # The bag's rate is the rate sent (a wall-clock schedule: a stall on a loaded machine delays both)
        at = source.sent_at[topic]
        assert stats.rate == pytest.approx((len(at) - 1) / (at[-1] - at[0]), rel=0.02), topic
        assert stats.rate == pytest.approx(500 / EVERY.get(topic, 1), rel=0.25), topic
    # Custom types decode with their values (rosbags, with the suite's typestore).
    torque, truth = trial.series["rhex/hip_torque"], trial.series["rhex/ground_truth"]
    k = np.arange(len(torque["t"]))
    np.testing.assert_array_equal(torque["pair_torque"], np.c_[k, -k, 0.5 * k])
    np.testing.assert_array_equal(torque["predicted_tail_normal_force"], 0.25 * k)
    np.testing.assert_array_equal(truth["toe_contact"], np.c_[k * 0 == 0, k % 2 == 0, k * 0 == 1])
    np.testing.assert_array_equal(trial.series["rhex/flip_state"]["thrust_count"], 10 * np.arange(source.sent["rhex/flip_state"]))

    # Independently: the mcap reader and mcap_ros2's decoder.
    counts, decoded = read_with_mcap(bag)
    assert counts == resolved(source.sent)
    hip = decoded["/rhex/hip_torque"]
    assert [list(m.pair_torque) for m in hip[:3]] == [[0, 0, 0], [1, -1, 0.5], [2, -2, 1.0]]
    assert [stamp_ms(m) for m in decoded["/rhex/attitude"]] == list(range(source.sent["rhex/attitude"]))
    assert decoded["/self_right/_action/status"][0].status_list[0].status == GoalStatus.STATUS_EXECUTING
    assert decoded["/rhex/flip_state"][-1].phase_name == "THRUST_I"


def test_log_times_are_the_node_clock_in_sim_time(tmp_path):
    with RosContext() as ctx:
        executor = EventsExecutor(context=ctx)
        node = rclpy.create_node("recorder", context=ctx,
                                 parameter_overrides=[Parameter("use_sim_time", value=True)])
        source = TrialSource(ctx, ["/clock", "rhex/attitude"])
        executor.add_node(node)
        executor.add_node(source.node)
        with BagRecorder(node, tmp_path / "sim", {"rhex/attitude": SUITE_TOPICS["rhex/attitude"]}):
            assert spin_until(executor, source.matched, timeout=10.0)
            source.run(executor, 0.5)
        executor.shutdown()
    trial = load_trial(tmp_path / "sim")
    attitude = trial.series["rhex/attitude"]
    assert trial.start_ns < 10**9  # sim time (clock k = k ms), not the wall clock's 1.7e18 ns
    log_ms = attitude["t"] * 1e3 + trial.start_ns / 1e6
    # Each message is stamped with the sim clock of its receipt: its own tick, or a tick or two later.
    lag = log_ms - np.arange(len(log_ms))
    assert np.median(lag) <= 1.0 and lag.min() >= -1.0


def start_recorder(bag):
    return subprocess.Popen([sys.executable, "-m", "rhex_flip.trial.recorder", str(bag)], env=dict(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


STREAM = ["rhex/attitude", "rhex/hip_torque", "imu/data_raw"]


def record_in_child_and_stop(bag, stop_signal):
    """A recorder process records STREAM at 500 Hz; mid-stream it gets stop_signal. Returns (ticks at the signal, rc)."""
    proc = start_recorder(bag)
    try:
        with RosContext() as ctx:
            executor = EventsExecutor(context=ctx)
            source = TrialSource(ctx, STREAM)
            executor.add_node(source.node)
            assert spin_until(executor, source.matched, timeout=20.0), proc.stdout.read() if proc.poll() else ""
            source.run(executor, 1.0)
            at_signal = source.ticks
            proc.send_signal(stop_signal)
            source.run(executor, 0.3, until=lambda: proc.poll() is not None)  # the stream goes on
            executor.shutdown()
        return at_signal, proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()


def assert_holds_stream_up_to(bag, at_signal, allowed_loss):
    """Every STREAM topic holds consecutive messages without gaps, up to at least at_signal - allowed_loss.

    The stream may start a little after message 0: on a loaded machine the DDS
    match can complete after the publisher already counts the subscriber.
    What an interruption must not lose is the end.
    """
    trial = load_trial(bag)
    _, decoded = read_with_mcap(bag)
    for topic in STREAM:
        ids = [stamp_ms(m) for m in decoded[bag_name(topic)]]
        assert ids and ids == list(range(ids[0], ids[0] + len(ids))), topic
        assert ids[0] < at_signal // 2, topic
        assert trial.topics[bag_name(topic)].count == len(ids) and ids[-1] + 1 >= at_signal - allowed_loss, topic
        print(f"{topic}: {len(ids)} messages, {at_signal - len(ids)} short of the {at_signal} sent before the signal")


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_recorder_leaves_a_valid_bag_with_every_message_up_to_the_stop(tmp_path, stop_signal):
    bag = tmp_path / "interrupted"
    at_signal, rc = record_in_child_and_stop(bag, stop_signal)
    assert rc == 0
    assert (bag / "metadata.yaml").exists() and not is_cut_short(bag)
    assert_holds_stream_up_to(bag, at_signal, allowed_loss=5)  # 10 ms in flight when the signal came


def test_killed_recorder_loses_at_most_a_flush_period_and_recover_bag_restores_the_rest(tmp_path):
    bag = tmp_path / "killed"
    at_signal, rc = record_in_child_and_stop(bag, signal.SIGKILL)
    assert rc == -signal.SIGKILL and is_cut_short(bag)
    kept = recover_bag(bag, tmp_path / "recovered")
    assert kept > 0
    assert_holds_stream_up_to(tmp_path / "recovered", at_signal, allowed_loss=int(0.25 / PERIOD) + 5)
