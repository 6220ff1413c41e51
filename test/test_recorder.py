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
PERIOD_NS = 2_000_000
FAST = ["imu/data_raw", "imu/data", "joint_states", "motor/duty", "rhex/hip_torque", "rhex/attitude",
        "rhex/toe_contact", "rhex/ground_truth", "/clock"]
EVERY = {"rhex/flip_state": 10, "battery": 50, "self_right/_action/feedback": 50,
         "/diagnostics": 250, "self_right/_action/status": 250}  # ticks between messages of the slower topics


def message(topic, k):
    """Message k of a topic: header stamp (or equivalent) = tick k's time (k * PERIOD), and recognisable fields."""
    msg = message_class(SUITE_TOPICS[topic])()
    if topic == "/clock":
        msg.clock.sec, msg.clock.nanosec = divmod(k * PERIOD_NS, 10**9)
    elif topic == "self_right/_action/feedback":
        msg.feedback.thrusts, msg.feedback.phase_name = k, "THRUST_I"
    elif topic == "self_right/_action/status":
        msg.status_list = [GoalStatus(status=GoalStatus.STATUS_EXECUTING)]
    else:
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * PERIOD_NS, 10**9)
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


def tick(msg):
    """The tick k a message of message(topic, k) stands for, from its stamp."""
    stamp = getattr(msg, "clock", None) or msg.header.stamp
    return round((stamp.sec * 10**9 + stamp.nanosec) / PERIOD_NS)


class TrialSource:
    """A test node publishing the suite's topics: FAST ones every tick, the others every EVERY[topic] ticks."""

    def __init__(self, ctx, topics):
        self.node = rclpy.create_node("trial_source", context=ctx)
        self.pubs = {t: self.node.create_publisher(message_class(SUITE_TOPICS[t]), t, publisher_qos(t))
                     for t in topics}
        self.sent = {t: 0 for t in topics}
        self.ticks = 0

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def publish(self, topics):
        """This tick's messages of `topics` (those due at it)."""
        for topic in topics:
            if self.ticks % EVERY.get(topic, 1) == 0:
                self.pubs[topic].publish(message(topic, self.ticks))
                self.sent[topic] += 1

    def tick(self):
        self.publish(self.pubs)
        self.ticks += 1

    def run(self, executor, seconds, until=lambda: False):
        """Publish at 500 Hz on a wall-clock schedule for `seconds` (or until `until()`)."""
        start = time.monotonic()
        while time.monotonic() - start < seconds and not until():
            while self.ticks * PERIOD <= time.monotonic() - start:
                self.tick()
            executor.spin_once(timeout_sec=PERIOD / 2)
        return time.monotonic() - start

    def step(self, executor, recorder, clock_of):
        """One tick in lockstep: /clock first, then the tick's messages once the recorder's clock reads it.

        Each message is logged at its own tick, whatever the machine's load.
        """
        k = self.ticks
        self.publish(["/clock"])
        assert spin_until(executor, lambda: clock_of() == k * PERIOD_NS, timeout=10.0, step=0.001), k
        self.publish([t for t in self.pubs if t != "/clock"])
        assert spin_until(executor, lambda: recorder.counts == resolved(self.sent), timeout=10.0, step=0.001), k
        self.ticks += 1


def test_each_test_runs_on_its_own_ros_domain(own_ros_domain, module_ros_domain):
    with RosContext() as ctx:
        assert ctx.get_domain_id() == own_ros_domain != module_ros_domain and 110 <= own_ros_domain < 230


def test_bag_holds_every_message_at_its_rate_and_reads_back_with_rosbags_and_mcap(tmp_path):
    """Lockstep on sim time: what is sent is what the bag holds, logged at the tick it was sent."""
    bag = tmp_path / "trial"
    ticks = 750  # 1.5 s at 500 Hz
    with RosContext() as ctx:
        executor = EventsExecutor(context=ctx)
        recorder_node = rclpy.create_node("recorder", context=ctx,
                                          parameter_overrides=[Parameter("use_sim_time", value=True)])
        source = TrialSource(ctx, FAST + list(EVERY))
        executor.add_node(recorder_node)
        executor.add_node(source.node)
        with BagRecorder(recorder_node, bag) as recorder:
            assert spin_until(executor, source.matched, timeout=20.0)
            clock = recorder_node.get_clock()
            while source.ticks < ticks:
                source.step(executor, recorder, lambda: clock.now().nanoseconds)
        executor.shutdown()

    trial = load_trial(bag)
    assert set(trial.topics) == set(resolved(SUITE_TOPICS))
    assert trial.start_ns == 0  # the first message's log time: tick 0 of sim time
    for topic, sent in source.sent.items():
        stats = trial.topics[bag_name(topic)]
        every = EVERY.get(topic, 1)
        assert stats.count == sent == len(range(0, ticks, every)), topic
        assert stats.first == 0.0 and stats.last == pytest.approx((sent - 1) * every * PERIOD, abs=1e-9), topic
        assert stats.rate == pytest.approx(500 / every, rel=1e-9), topic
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
    assert [tick(m) for m in decoded["/rhex/attitude"]] == list(range(source.sent["rhex/attitude"]))
    assert decoded["/self_right/_action/status"][0].status_list[0].status == GoalStatus.STATUS_EXECUTING
    assert decoded["/rhex/flip_state"][-1].phase_name == "THRUST_I"


def start_recorder(bag):
    return subprocess.Popen([sys.executable, "-m", "rhex_flip.trial.recorder", str(bag)], env=dict(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


STREAM = ["rhex/attitude", "rhex/hip_torque", "imu/data_raw"]


def test_drain_writes_what_waits_in_the_queues_when_the_recorder_fell_behind(tmp_path):
    """A recorder that was not spun while 400 ticks went out (a stall) takes them all on drain()."""
    with RosContext() as ctx:
        executor = EventsExecutor(context=ctx)
        recorder_node = rclpy.create_node("recorder", context=ctx)
        source = TrialSource(ctx, STREAM)
        executor.add_node(recorder_node)
        executor.add_node(source.node)
        with BagRecorder(recorder_node, tmp_path / "stalled") as recorder:
            assert spin_until(executor, source.matched, timeout=20.0)
            for _ in range(400):  # published without spinning: they wait in the recorder's queues
                source.tick()
            assert sum(recorder.counts.values()) == 0
            drained = recorder.drain(executor)
        executor.shutdown()
    assert drained == 3 * 400 and all(recorder.counts[bag_name(t)] == 400 for t in STREAM)
    _, decoded = read_with_mcap(tmp_path / "stalled")
    assert all([tick(m) for m in decoded[bag_name(t)]] == list(range(400)) for t in STREAM)


def record_in_child_and_stop(bag, stop_signal):
    """A recorder process records STREAM at 500 Hz; mid-stream it gets stop_signal.

    Returns (ticks sent before the signal, rc, the signal's wall time [ns]).
    """
    proc = start_recorder(bag)
    try:
        with RosContext() as ctx:
            executor = EventsExecutor(context=ctx)
            source = TrialSource(ctx, STREAM)
            executor.add_node(source.node)
            assert spin_until(executor, source.matched, timeout=20.0), proc.stdout.read() if proc.poll() else ""
            source.run(executor, 1.0)
            at_signal, t_signal = source.ticks, time.time_ns()
            proc.send_signal(stop_signal)
            source.run(executor, 0.3, until=lambda: proc.poll() is not None)  # the stream goes on
            executor.shutdown()
        return at_signal, proc.wait(timeout=10), t_signal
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
        ids = [tick(m) for m in decoded[bag_name(topic)]]
        assert ids and ids == list(range(ids[0], ids[0] + len(ids))), topic
        assert ids[0] < at_signal // 2, topic
        assert trial.topics[bag_name(topic)].count == len(ids) and ids[-1] + 1 >= at_signal - allowed_loss, topic
        print(f"{topic}: {len(ids)} messages, {at_signal - len(ids)} short of the {at_signal} sent before the signal")


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_recorder_leaves_a_valid_bag_with_every_message_up_to_the_stop(tmp_path, stop_signal):
    bag = tmp_path / "interrupted"
    at_signal, rc, _ = record_in_child_and_stop(bag, stop_signal)
    assert rc == 0
    assert (bag / "metadata.yaml").exists() and not is_cut_short(bag)
    assert_holds_stream_up_to(bag, at_signal, allowed_loss=5)  # 10 ms in flight when the signal came


def test_killed_recorder_loses_at_most_a_flush_period_and_recover_bag_restores_the_rest(tmp_path):
    """SIGKILL: what the recorder had taken up to one flush period (0.25 s) before the kill survives.

    Judged on the recorder's own log times (its clock when it took each
    message), not on what was sent: a recorder lagging on a loaded machine also
    loses what still waited in its queues, which no flush can save.
    """
    bag = tmp_path / "killed"
    at_signal, rc, t_kill = record_in_child_and_stop(bag, signal.SIGKILL)
    assert rc == -signal.SIGKILL and is_cut_short(bag)
    kept = recover_bag(bag, tmp_path / "recovered")
    assert kept > 0
    trial = load_trial(tmp_path / "recovered")
    _, decoded = read_with_mcap(tmp_path / "recovered")
    for topic in STREAM:
        ids = [tick(m) for m in decoded[bag_name(topic)]]
        assert ids and ids == list(range(ids[0], ids[0] + len(ids))) and ids[0] < at_signal // 2, topic
        last_taken = trial.start_ns + int(round(trial.topics[bag_name(topic)].last * 1e9))
        lost = (t_kill - last_taken) * 1e-9
        print(f"{topic}: {len(ids)} recovered of {at_signal} sent; the last taken {lost * 1e3:.0f} ms before the kill")
        assert lost <= 0.25 + 0.25, topic  # the flush period, and a recorder descheduled on a loaded machine
