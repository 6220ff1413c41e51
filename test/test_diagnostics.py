"""A node's diagnostics: WARN for a period with an error, OK again after a clean one; counters kept."""
from diagnostic_msgs.msg import DiagnosticStatus

from rhex_flip.nodes.base import NO_INPUT, Diagnostics


class _Node:
    """What Diagnostics uses of a node, recording what it publishes."""

    def __init__(self):
        self.published = []

    def get_name(self):
        return "tester"

    def create_publisher(self, msg_type, topic, depth):
        node = self

        class _Pub:
            def publish(self, msg):
                node.published.append(msg)
        return _Pub()

    def create_timer(self, period, callback, clock=None):
        self.publish_now = callback

    def get_logger(self):
        class _Log:
            def warn(self, message):
                pass
        return _Log()

    def get_clock(self):
        class _Clock:
            def now(self):
                from rclpy.time import Time
                return Time()
        return _Clock()


def _status(node):
    node.publish_now()
    st = node.published[-1].status[0]
    return st.level, st.message, {kv.key: kv.value for kv in st.values}


def test_a_start_up_error_does_not_latch_the_level():
    node = _Node()
    diag = Diagnostics(node, "test")
    diag.tick()
    assert _status(node)[:2] == (DiagnosticStatus.OK, "ok")
    diag.error("non-finite attitude: zero torque", "rejected_nonfinite")
    level, message, values = _status(node)
    assert level == DiagnosticStatus.ERROR and message == "non-finite attitude: zero torque"   # nothing else done
    diag.tick()
    diag.error("non-finite attitude: zero torque", "rejected_nonfinite")
    level, message, values = _status(node)
    assert level == DiagnosticStatus.WARN                   # errors besides its work
    assert values["rejected_nonfinite"] == "2"
    diag.tick()
    level, message, values = _status(node)          # a clean period: OK again, the history kept
    assert (level, message) == (DiagnosticStatus.OK, "ok")
    assert values["rejected_nonfinite"] == "2" and values["last_error"] == "non-finite attitude: zero torque"
    assert float(values["last_error_age_s"]) >= 0.0


def test_a_node_that_handles_no_sample_is_not_ok():
    """A restarted participant can publish yet receive nothing (FastDDS#5469, trial.kill_plan): its
    diagnostics say so instead of "ok"; once samples come it is OK again."""
    node = _Node()
    diag = Diagnostics(node, "test")
    assert _status(node)[:2] == (DiagnosticStatus.WARN, NO_INPUT)
    assert _status(node)[2]["rate_hz"] == "0.0"
    diag.tick()
    assert _status(node)[:2] == (DiagnosticStatus.OK, "ok")


def test_a_peak_is_the_periods_largest_and_only_reported_for_a_period_that_had_one():
    node = _Node()
    diag = Diagnostics(node, "test")
    for age in (2.0, 6.0, 4.0):
        diag.tick()
        diag.peak("input_age_max_ms", age)
    assert _status(node)[2]["input_age_max_ms"] == "6"
    diag.tick()
    diag.peak("input_age_max_ms", 1.5)
    assert _status(node)[2]["input_age_max_ms"] == "1.5"   # a new period starts from nothing
    diag.tick()
    assert "input_age_max_ms" not in _status(node)[2]
