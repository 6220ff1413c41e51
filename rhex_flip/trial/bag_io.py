"""Flip-trial bags: the suite's rosbags typestore, and a bag read back into numpy.

One typestore serves both directions: the recorder writes message definitions
and RIHS01 hashes from it, and the reader decodes with it. Its rhex_flip_msgs
types come from the *installed* .msg/.action files (ament index), the ones
the running nodes were built from; standard types from rosbags' Jazzy store.

Reading takes either rosbag2 storage (MCAP from BagRecorder, MCAP or sqlite3
from `ros2 bag record` on the robot) and any subset of the suite's topics
(the robot has no rhex/ground_truth). recover_bag() rebuilds a bag whose
recorder was killed (SIGKILL: no MCAP summary, no metadata.yaml). Topics are found by their name inside
the robot namespace, so `/rhex15/rhex/attitude` and `/rhex/attitude` both
serve as "rhex/attitude".
"""
from __future__ import annotations

import functools
import re
import struct
from collections import defaultdict
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path

import numpy as np
from ament_index_python.packages import get_package_share_directory
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from rhex_flip import suite

MSG_PACKAGE = "rhex_flip_msgs"
_SEPARATOR = "=" * 80

# What the report and the animation read of each topic, by name inside the robot namespace.
# A field a message does not have (an older or newer message definition) is left out.
FIELDS = {
    "rhex/attitude": ("pitch", "pitch_rate", "pitch_acceleration"),
    "rhex/flip_state": ("phase", "thrust_count", "max_pitch", "controller", "mu_t", "mu_t_estimate"),
    "rhex/hip_torque": ("pair_torque", "motor_torque", "predicted_tail_normal_force",
                        "predicted_pitch_acceleration", "fallback"),
    "rhex/toe_contact": ("in_contact", "rear_toe_stuck", "toe_speed", "toe_speed_sigma", "compression"),
    "rhex/ground_truth": ("pitch", "pitch_rate", "position", "tail_normal_force", "tail_contact", "toe_contact",
                          "toe_stuck", "energy", "toe_slip_velocity", "leg_compression"),
    "motor/duty": ("duty",),
    "joint_states": ("name", "position", "velocity", "effort"),
    "battery": ("voltage",),
}
# JointState names of the six hips (a name containing one of these), CONVENTIONS order; the leg pairs.
HIPS = suite.HIP_NAMES
PAIRS = ("rear", "middle", "front")


def _action_feedback_definitions(share: Path) -> dict[str, str]:
    """ros2msg text of each installed action's X_FeedbackMessage (the feedback topic's type).

    rosidl generates that type without a .msg file: {UUID goal_id, X_Feedback feedback}.
    """
    out = {}
    for path in sorted((share / "action").glob("*.action")):
        feedback = re.split(r"^---\s*$", path.read_text(), flags=re.MULTILINE)[2].strip()
        feedback_type = f"{MSG_PACKAGE}/action/{path.stem}_Feedback"
        out[f"{MSG_PACKAGE}/action/{path.stem}_FeedbackMessage"] = (
            f"unique_identifier_msgs/UUID goal_id\n{feedback_type} feedback\n"
            f"{_SEPARATOR}\nMSG: unique_identifier_msgs/UUID\nuint8[16] uuid\n"
            f"{_SEPARATOR}\nMSG: {feedback_type}\n{feedback}\n")
    return out


@functools.lru_cache(maxsize=1)
def _share() -> Path:
    return Path(get_package_share_directory(MSG_PACKAGE))


@functools.lru_cache(maxsize=1)
def suite_typestore() -> Typestore:
    """ROS 2 Jazzy types plus the installed rhex_flip_msgs messages and actions (shared: do not modify)."""
    share = _share()
    types = {}
    for path in sorted((share / "msg").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{MSG_PACKAGE}/msg/{path.stem}"))
    for path in sorted((share / "action").glob("*.idl")):
        types.update(get_types_from_idl(path.read_text()))
    for name, text in _action_feedback_definitions(share).items():
        types.update(get_types_from_msg(text, name))
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(types)
    return store


def message_definition(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition, RIHS01 type hash) of msgtype, as a bag connection records them."""
    store = suite_typestore()
    text = _action_feedback_definitions(_share()).get(msgtype)
    if text is None:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


@dataclass
class TopicStats:
    """Messages of one topic in a bag; times [s] since the bag's start (nan when empty)."""
    msgtype: str
    count: int
    first: float
    last: float

    @property
    def rate(self) -> float:
        """Mean message rate [Hz] between the first and last message (0 with fewer than 2)."""
        span = self.last - self.first
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class Trial:
    """A bag read back: stats of every topic, and FIELDS of the topics found as arrays.

    duration [s]: from the first to the last message of the bag.

    series[key]["t"] is the receive (log) time [s] since start_ns and, for
    messages with a std_msgs/Header, series[key]["stamp"] the header stamp [ns]
    (the sensor sample a message answers: what joins topics exactly); the other
    entries are FIELDS[key], one row per message (array fields give 2-D arrays,
    nested messages such as a Point their fields). A key is missing when its
    topic is absent or empty, a field when the topic's messages lack it.
    """
    path: Path
    start_ns: int
    duration: float
    topics: dict[str, TopicStats]
    series: dict[str, dict[str, np.ndarray]]

    def get(self, key: str) -> dict[str, np.ndarray] | None:
        return self.series.get(key)


def topic_for(key: str, names, namespace: str | None = None) -> str | None:
    """The bag topic that serves FIELDS key (e.g. 'rhex/attitude'); None if absent.

    Without a namespace any '<ns>/key' matches; more than one match is an error.
    """
    if namespace is not None:
        wanted = f"{namespace.rstrip('/')}/{key}"
        wanted = wanted if wanted.startswith("/") else "/" + wanted
        return wanted if wanted in names else None
    found = [n for n in names if n == "/" + key or n.endswith("/" + key)]
    if len(found) > 1:
        raise ValueError(f"several topics serve '{key}': {sorted(found)}; give the robot namespace")
    return found[0] if found else None


def hip_order(names) -> list[int]:
    """Indices of HIPS in a JointState's names (a name containing the hip's); identity if not all found."""
    names = [str(n) for n in names]
    found = [next((i for i, n in enumerate(names) if hip in n), None) for hip in HIPS]
    return list(range(6)) if None in found else found


def _plain(value):
    """A field's value as numpy takes it: a nested message (Point, Vector3) as the tuple of its fields."""
    if is_dataclass(value) and not isinstance(value, type):
        return tuple(getattr(value, f.name) for f in fields(value) if not f.name.startswith("__"))
    return value


def _stack(values: list) -> np.ndarray:
    try:
        return np.asarray(values)
    except ValueError:  # ragged (e.g. JointState arrays of changing length)
        out = np.empty(len(values), dtype=object)
        out[:] = values
        return out


def load_trial(bag: str | Path, namespace: str | None = None, keys=None) -> Trial:
    """Read a rosbag2 bag (MCAP or sqlite3) into a Trial; keys: the FIELDS keys to read (default all)."""
    bag = Path(bag)
    suite = suite_typestore()
    with AnyReader([bag], default_typestore=suite) as reader:
        names = list(reader.topics)
        served = {topic_for(key, names, namespace): key for key in (FIELDS if keys is None else keys)}
        served.pop(None, None)
        times: dict[str, list[int]] = defaultdict(list)
        values: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
        for conn, stamp, raw in reader.messages():
            times[conn.topic].append(stamp)
            key = served.get(conn.topic)
            if key is None:
                continue
            store = reader.typestore if conn.msgtype in reader.typestore.types else suite
            msg = store.deserialize_cdr(raw, conn.msgtype)
            for field in FIELDS[key]:
                if hasattr(msg, field):
                    values[key][field].append(_plain(getattr(msg, field)))
            header = getattr(msg, "header", None)
            if header is not None:
                values[key]["stamp"].append(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec)
        types = {name: info.msgtype for name, info in reader.topics.items()}
    # reader.messages() yields in log-time order: each list is sorted.
    stamps = {name: np.asarray(times[name], dtype=np.int64) for name in names}
    start = min((int(s[0]) for s in stamps.values() if len(s)), default=0)
    secs = {name: (s - start) * 1e-9 for name, s in stamps.items()}
    duration = max((float(t[-1]) for t in secs.values() if len(t)), default=0.0)
    topics = {name: TopicStats(types[name], len(t), float(t[0]) if len(t) else np.nan,
                               float(t[-1]) if len(t) else np.nan) for name, t in secs.items()}
    # a field that only some of a topic's messages had (two definitions in one bag) is left out
    series = {key: {"t": secs[topic], **{f: _stack(v) for f, v in values[key].items() if len(v) == len(secs[topic])}}
              for topic, key in served.items() if len(secs[topic])}
    return Trial(bag, start, duration, topics, series)


def is_cut_short(bag: str | Path) -> bool:
    """A BagRecorder folder whose recorder died before close(): an .mcap without metadata.yaml."""
    bag = Path(bag)
    return not (bag / "metadata.yaml").exists() and any(bag.glob("*.mcap"))


def _definition_hash(msgtype: str, msgdef: str) -> str:
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(msgdef, msgtype))
    return store.hash_rihs01(msgtype)


def recover_bag(src: str | Path, dst: str | Path) -> int:
    """Copy every whole record of a cut-short MCAP bag (see is_cut_short) into a new bag dst.

    BagRecorder flushes a chunk every flush_period, so this keeps all but the
    last flush_period of the trial. Returns the number of messages kept.
    Only ros2msg schemas (what BagRecorder writes) are supported.
    """
    (mcap_file,) = Path(src).glob("*.mcap")
    schemas, connections, kept = {}, {}, 0
    with mcap_file.open("rb") as stream, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = (record.name, record.data.decode())
                elif isinstance(record, Channel) and record.id not in connections:  # summary repeats them
                    msgtype, msgdef = schemas[record.schema_id]
                    connections[record.id] = writer.add_connection(
                        record.topic, msgtype, msgdef=msgdef, rihs01=_definition_hash(msgtype, msgdef),
                        offered_qos_profiles=parse_qos(record.metadata.get("offered_qos_profiles", "")))
                elif isinstance(record, Message):
                    writer.write(connections[record.channel_id], record.log_time, record.data)
                    kept += 1
        except (McapError, struct.error, ValueError):  # the cut: a record that was not written whole
            pass
    return kept
