"""LocalBus: nodes sharing a process hand samples on by direct calls, and DDS carries a topic only for
subscribers outside the process."""
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from rhex_flip.nodes.local_bus import LocalBus
from ros_helpers import RosContext, spin_until


class FakeNode:
    def __init__(self):
        self.publishers, self.subscriptions = [], []

    def resolve_topic_name(self, topic):
        return "/" + topic

    def create_publisher(self, msg_type, topic, qos):
        pub = FakePublisher()
        self.publishers.append((topic, pub))
        return pub

    def create_subscription(self, msg_type, topic, callback, qos):
        self.subscriptions.append((topic, callback))


class FakePublisher:
    def __init__(self):
        self.outside, self.sent = 0, []

    def get_subscription_count(self):
        return self.outside

    def publish(self, msg):
        self.sent.append(msg)


def test_a_local_topic_is_handed_on_directly_and_sent_only_to_outside_subscribers():
    bus, node = LocalBus(), FakeNode()
    pub = bus.publisher(node, String, "rhex/attitude", 10)
    got = []
    bus.subscribe(node, String, "rhex/attitude", got.append, 10)
    assert not node.subscriptions                  # no DDS subscription for a topic made in the process
    pub.publish("a")
    assert got == ["a"] and node.publishers[0][1].sent == []   # handed on; nobody outside: not sent
    node.publishers[0][1].outside = 1
    pub.publish("b")
    assert got == ["a", "b"] and node.publishers[0][1].sent == ["b"]
    assert pub.get_subscription_count() == 2


def test_an_outside_topic_read_by_several_nodes_is_subscribed_once():
    bus, node = LocalBus(), FakeNode()
    got = {1: [], 2: []}
    bus.subscribe(node, String, "joint_states", got[1].append, 10)
    bus.subscribe(node, String, "joint_states", got[2].append, 10)
    assert len(node.subscriptions) == 1
    node.subscriptions[0][1]("js")
    assert got == {1: ["js"], 2: ["js"]}


def test_a_subscription_made_before_its_publisher_goes_through_dds():
    bus, node = LocalBus(), FakeNode()
    bus.subscribe(node, String, "rhex/toe_contact", lambda m: None, 10)
    bus.publisher(node, String, "rhex/toe_contact", 10)
    assert [t for t, _ in node.subscriptions] == ["rhex/toe_contact"]


def test_with_rclpy_the_inside_subscriber_is_called_at_once_and_an_outside_one_over_dds():
    with RosContext() as ctx:
        bus = LocalBus()
        a, b, c = (rclpy.create_node(n, context=ctx) for n in ("a", "b", "c"))
        pub = bus.publisher(a, String, "chain", 10)
        inside, outside = [], []
        bus.subscribe(b, String, "chain", inside.append, 10)
        pub.publish(String(data="first"))
        assert [m.data for m in inside] == ["first"]     # within publish(): no spin needed
        c.create_subscription(String, "chain", outside.append, 10)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (a, b, c):
            ex.add_node(n)
        assert spin_until(ex, lambda: pub.publisher.get_subscription_count() == 1, 10.0)
        pub.publish(String(data="second"))
        assert spin_until(ex, lambda: outside, 10.0)
        assert [m.data for m in outside] == ["second"] and [m.data for m in inside] == ["first", "second"]
        for n in (a, b, c):
            n.destroy_node()
