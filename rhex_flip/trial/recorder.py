"""Record a trial's topics to a rosbag2 bag from inside any rclpy node (no C++ rosbag2).

BagRecorder subscribes with raw=True and writes the CDR bytes unchanged with
rosbags (MCAP storage, metadata version 9, Jazzy's), so recording costs one
buffer copy per message, not a deserialisation. Log times are the receive
time on the node's clock: sim time when the node runs with use_sim_time.

Interruptions. close() (also on `with`, and at interpreter exit as a safety
net) writes the MCAP summary and metadata.yaml. On SIGINT and SIGTERM the CLI
first drain()s: it takes what already waits in the subscriptions' queues
(up to QUEUE_DEPTH per topic, which a recorder lagging on a loaded machine
holds), then closes. Nothing can run on
SIGKILL: the bag is left without summary and metadata.yaml,
which readers refuse. So the MCAP chunk being filled goes to the file every
`flush_period` seconds (rosbags alone would buffer 1 MiB, ~2.5 s of the
suite's traffic), and bag_io.recover_bag() rebuilds a readable bag from the
whole records: a SIGKILL loses at most the last flush_period of what the
recorder had taken (a steady-clock timer flushes a stream that went quiet).

CLI (flip_record): `python -m rhex_flip.trial.recorder BAG_DIR [--ros-args ...]`
records SUITE_TOPICS in the node's namespace until Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import atexit
import importlib
import signal
import sys
import threading
import time
from functools import partial
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_action_status_default)
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer

from rhex_flip import suite
from rhex_flip.nodes.base import make_executor, spin
from rhex_flip.nodes.clock_utils import clock_ns
from rhex_flip.trial.bag_io import message_definition

SUITE_TOPICS = suite.TOPICS   # relative names resolve in the node's namespace

QUEUE_DEPTH = 1000  # [messages] per topic: 2 s at 500 Hz of callbacks behind (the writers keep 0.2 s: STREAM_HISTORY)


def topic_qos(topic: str) -> QoSProfile:
    """The subscription QoS that matches the topic's publishers, as ROS 2 sets them up.

    Action status: reliable, transient_local, depth 1 (rcl_action's profile), so
    the latest goal status is received even if published before we joined.
    /clock: best effort, like rclpy's TimeSource (matches reliable publishers too).
    Everything else: reliable, volatile.
    """
    if topic.endswith("/_action/status"):
        return qos_profile_action_status_default
    if topic == "/clock":
        return QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _bag_qos(qos: QoSProfile) -> Qos:
    """rclpy QoS -> the rosbags record of it (offered_qos_profiles in metadata.yaml)."""
    def duration(d):
        sec, nsec = divmod(d.nanoseconds, 10**9)
        return QosTime(sec, nsec)
    return Qos(QosHistory[qos.history.name], qos.depth, QosReliability[qos.reliability.name],
               QosDurability[qos.durability.name], duration(qos.deadline), duration(qos.lifespan),
               QosLiveliness[qos.liveliness.name], duration(qos.liveliness_lease_duration),
               qos.avoid_ros_namespace_conventions)


def message_class(msgtype: str):
    """The rclpy message class of 'pkg/msg/Name' or 'pkg/action/Action_FeedbackMessage'."""
    package, kind, name = msgtype.split("/")
    module = importlib.import_module(f"{package}.{kind}")
    if kind == "action":
        action, _, part = name.partition("_")
        return getattr(getattr(module, action).Impl, part)
    return getattr(module, name)


class BagRecorder:
    """Records topics (name -> type string) of `node` into a new bag folder `bag_dir`.

    Use inside any rclpy node and executor; the node's executor delivers the
    messages. Topic names resolve in the node's namespace (None: SUITE_TOPICS);
    QoS per topic_qos(). flush_period [s]: how often the pending MCAP chunk goes
    to the file, the most a SIGKILL can lose. `counts`: messages written per
    resolved topic name. Close with close() or use as a context manager.
    """

    def __init__(self, node: Node, bag_dir: str | Path, topics: dict[str, str] | None = None,
                 flush_period: float = 0.25):
        self.path = Path(bag_dir)
        self._node = node
        self._clock = node.get_clock()
        self._flush_period = flush_period
        self._last_flush = time.monotonic()
        self._last_stamp = 0
        self._lock = threading.Lock()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._subscriptions = []
        self.counts: dict[str, int] = {}
        try:
            for name, msgtype in (SUITE_TOPICS if topics is None else topics).items():
                self._add(name, msgtype)
        except BaseException:
            self._writer.abort()
            raise
        self._timer = node.create_timer(flush_period, self._flush_if_due, clock=Clock(clock_type=ClockType.STEADY_TIME))
        atexit.register(self.close)

    def _add(self, name: str, msgtype: str):
        topic = self._node.resolve_topic_name(name)
        qos = topic_qos(topic)
        msgdef, digest = message_definition(msgtype)
        conn = self._writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=digest,
                                           offered_qos_profiles=[_bag_qos(qos)])
        self.counts[topic] = 0
        self._subscriptions.append(self._node.create_subscription(
            message_class(msgtype), topic, partial(self._on_message, conn), qos, raw=True))

    def _on_message(self, conn, data: bytes):
        stamp = clock_ns(self._clock)   # rclpy's Clock.now was a tenth of a real-time trial process's time
        # Sim time before the first /clock reads 0: keep the last stamp (log times never go back to 0).
        stamp = stamp if stamp > 0 else self._last_stamp
        with self._lock:
            if self._writer is None:
                return
            self._writer.write(conn, stamp, data)
            self.counts[conn.topic] += 1
            self._last_stamp = stamp
            if time.monotonic() - self._last_flush >= self._flush_period:
                self._flush()

    def _flush_if_due(self):
        with self._lock:
            if self._writer is not None and time.monotonic() - self._last_flush >= self._flush_period:
                self._flush()

    def _flush(self):
        """Write the pending MCAP chunk to the file (rosbags otherwise buffers 1 MiB).

        Uses rosbags 0.11's McapWriter (Writer.storage.chunk, close_chunk, bio), pinned in requirements.
        """
        storage = self._writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        self._last_flush = time.monotonic()

    def drain(self, executor, idle: float = 0.1, limit: float = 5.0) -> int:
        """Spin `executor` until what was queued for this recorder is written; returns how many came.

        For close() on an interrupt: the messages already waiting in the
        subscriptions' queues belong to the trial. A topic is drained once it
        has been quiet for `idle` s or has taken QUEUE_DEPTH messages (all its
        queue could hold; a source that keeps publishing does not hold the stop
        up longer). `limit` [s] bounds the whole.
        """
        start = time.monotonic()
        first = dict(self.counts)
        seen = dict(first)
        changed = {t: start for t in first}
        while time.monotonic() - start < limit:
            executor.spin_once(timeout_sec=idle / 10)
            now = time.monotonic()
            for t, n in self.counts.items():
                if n != seen[t]:
                    seen[t], changed[t] = n, now
            if all(seen[t] - first[t] >= QUEUE_DEPTH or now - changed[t] >= idle for t in seen):
                break
        return sum(seen.values()) - sum(first.values())

    def close(self):
        """Stop recording and finish the bag (MCAP summary, metadata.yaml). Idempotent."""
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is None:
            return
        atexit.unregister(self.close)
        if self._node.context.ok():
            self._node.destroy_timer(self._timer)
            for sub in self._subscriptions:
                self._node.destroy_subscription(sub)
        self._subscriptions.clear()
        writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def main(argv=None) -> int:
    """flip_record BAG_DIR [--ros-args ...]: record the suite's topics until Ctrl-C or SIGTERM."""
    argv = sys.argv if argv is None else argv
    args = rclpy.utilities.remove_ros_args(argv)[1:]
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: flip_record BAG_DIR [--ros-args -r __ns:=/NS -p use_sim_time:=true]", file=sys.stderr)
        return 2
    # Our own SIGINT/SIGTERM handling: rclpy's would shut the context down at once, and the
    # messages still queued for the subscriptions would be lost instead of drained.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    node = rclpy.create_node("flip_recorder")
    recorder = executor = None
    try:
        recorder = BagRecorder(node, args[0])
        node.get_logger().info(f"recording {len(recorder.counts)} topics to {recorder.path}")
        executor = make_executor()
        executor.add_node(node)
        spin(executor, should_stop=lambda: bool(stop))
        if stop:
            drained = recorder.drain(executor)
            print(f"[flip_record] {signal.Signals(stop[0]).name}: {drained} queued messages drained", file=sys.stderr)
    except ExternalShutdownException:
        pass
    finally:
        if recorder is not None:
            recorder.close()
            print(f"[flip_record] {sum(recorder.counts.values())} messages in {recorder.path}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
