"""In-process hand-off between nodes that share a process (flip_controller), as rclcpp's intra-process
communication does.

A topic published by one of the process's nodes reaches the process's own subscribers by a direct call: no
serialisation, no executor wake-up, the whole chain IMU -> attitude -> contact -> torque -> duty within the
one callback of the sample. It still goes out through DDS, but only while someone outside subscribes (the
robot's driver for motor/duty, a recorder, `ros2 topic echo`). An outside topic that several of the process's
nodes read (joint_states) is subscribed once and handed to each. Subscribers must not modify a message they
are handed: the same object goes to all of them.

Nodes built without a bus (alone in their process, or in tests) use plain publishers and subscriptions.
"""
from __future__ import annotations

from collections import defaultdict


class LocalPublisher:
    """publish(msg): the process's subscribers first (direct calls), then DDS if anyone outside listens."""

    def __init__(self, publisher, handlers: list):
        self.publisher, self._handlers = publisher, handlers

    def publish(self, msg) -> None:
        for handler in self._handlers:
            handler(msg)
        if self.publisher.get_subscription_count():
            self.publisher.publish(msg)

    def get_subscription_count(self) -> int:
        """Subscribers outside the process, and those inside."""
        return self.publisher.get_subscription_count() + len(self._handlers)


class LocalBus:
    """The topics of one process's nodes. Create publishers before the subscriptions that read them (the
    nodes in chain order); a subscription made before its topic's publisher goes through DDS, as without a bus."""

    def __init__(self):
        self._handlers = defaultdict(list)       # resolved topic -> callbacks inside the process
        self._local = set()                      # resolved topics published inside the process
        self._outside = {}                       # resolved outside topic -> its one subscription's callbacks

    def publisher(self, node, msg_type, topic: str, qos) -> LocalPublisher:
        name = node.resolve_topic_name(topic)
        self._local.add(name)
        return LocalPublisher(node.create_publisher(msg_type, topic, qos), self._handlers[name])

    def subscribe(self, node, msg_type, topic: str, callback, qos) -> None:
        name = node.resolve_topic_name(topic)
        if name in self._local:
            self._handlers[name].append(callback)
        elif name in self._outside:
            self._outside[name].append(callback)
        else:
            callbacks = self._outside[name] = [callback]
            node.create_subscription(msg_type, topic, lambda msg: [cb(msg) for cb in callbacks], qos)

    def deliver(self, topic: str, msg, node) -> None:
        """Hand msg of an outside topic (resolved in node's namespace) to the process's subscribers, as its one
        DDS subscription would (shell_bench: the nodes' cost without DDS)."""
        for callback in self._outside[node.resolve_topic_name(topic)]:
            callback(msg)


def publisher(node, bus: LocalBus | None, msg_type, topic: str, qos):
    """A publisher through the process's bus, or a plain one without."""
    return node.create_publisher(msg_type, topic, qos) if bus is None else bus.publisher(node, msg_type, topic, qos)


def subscribe(node, bus: LocalBus | None, msg_type, topic: str, callback, qos) -> None:
    """A subscription through the process's bus, or a plain one without."""
    if bus is None:
        node.create_subscription(msg_type, topic, callback, qos)
    else:
        bus.subscribe(node, msg_type, topic, callback, qos)
