"""A clock that jumps (a future stamp, a restarted replay) costs a few samples, not the node."""
import time

from sensor_msgs.msg import Imu, JointState

from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorNode
from rhex_flip.nodes.stamp_sync import StampOrder
from rhex_flip_msgs.msg import Attitude
from node_harness import Harness
from test_bad_input import count, imu, joints, now_s


def test_one_stray_stamp_costs_that_sample_alone():
    order = StampOrder()
    assert order.accept(100) and order.accept(200)
    assert not order.accept(150)                           # from the past: refused
    assert not order.accept(10**12)                        # far in the future: refused, not followed
    assert order.accept(202) and order.accept(204) and order.jumps == 0


def test_a_clock_that_jumps_is_followed_after_confirm_samples():
    order = StampOrder(confirm=3)
    order.accept(10**12)
    accepted = [order.accept(400 + 2 * k) for k in range(4)]         # back to a clock restarted near 0
    assert accepted == [False, False, True, True] and order.jumped is False and order.jumps == 1
    accepted = [order.accept(5 * 10**12 + 2 * k) for k in range(4)]  # and forward again, 5000 s later
    assert accepted == [False, False, True, True] and order.jumps == 2


def test_after_a_silence_any_step_forward_is_in_line_and_the_past_still_is_not():
    order = StampOrder()
    order.accept(100)
    assert order.accept(5 * 10**9, any_gap=True) and not order.jumped   # 5 s later, the input was silent
    assert not order.accept(4 * 10**9, any_gap=True) and order.jumps == 0


def test_repeated_or_shuffled_old_stamps_never_resync():
    order = StampOrder(confirm=3)
    order.accept(1000)
    assert not any(order.accept(s) for s in (500, 400, 600, 300, 700, 200, 1000))
    assert order.jumps == 0 and order.refusing == 7


def test_attitude_estimator_skips_a_future_stamp_and_follows_a_restarted_clock():
    with Harness(AttitudeEstimatorNode) as h:
        out = h.listen(Attitude, "rhex/attitude")
        pubs = (h.publisher(JointState, "joint_states"), h.publisher(Imu, "imu/data_raw"))
        assert h.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 5.0)
        t = now_s(h.node)
        # five samples, one stamped 1000 s ahead (a wall-clock stamp into a sim-time graph), 20 more; then
        # the clock restarts 100 s back (a sim reset, a bag replayed again): 20 samples from there
        stamps = ([t + 0.002 * k for k in range(5)] + [t + 1000.0] + [t + 0.002 * k for k in range(5, 25)]
                  + [t - 100.0 + 0.002 * k for k in range(20)])
        for ts in stamps:
            pubs[0].publish(joints(ts))
            pubs[1].publish(imu(ts))
            h.spin(0.01)
        h.spin(0.1)
        answered = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in out}
        ns = [int(round(ts * 1e9)) for ts in stamps]
        assert ns[5] not in answered and all(n in answered for n in ns[6:26])      # the stray sample alone
        confirm = StampOrder().confirm
        restarted = [n in answered for n in ns[26:]]
        assert restarted == [False] * (confirm - 1) + [True] * (20 - confirm + 1)  # within 2 * confirm ms
        assert 0.002 * confirm <= 0.1
        c = h.counters()
        assert count(c, "time_jumps") == 1 and count(c, "rejected_out_of_order") == 1 + confirm - 1


def test_the_installed_estimator_skips_a_future_stamp_and_its_diagnostics_return_to_ok():
    """Judged from outside: the attitude_estimator process, fed through DDS, watched on /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from ros_helpers import spin_until
    from test_node_process import beside
    with beside("attitude_estimator") as side:
        node, ex = side.node, side.ex
        levels = []
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: levels.extend(
            (s.level, s.message) for s in m.status if s.name.startswith("attitude_estimator")), 10)
        p_js = node.create_publisher(JointState, "joint_states", 10)
        p_imu = node.create_publisher(Imu, "imu/data_raw", 10)
        answered = set()
        node.create_subscription(Attitude, "rhex/attitude",
                                 lambda m: answered.add(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), 100)
        assert spin_until(ex, lambda: p_js.get_subscription_count() and p_imu.get_subscription_count()
                          and node.count_publishers("rhex/attitude"), 30.0)
        t = node.get_clock().now().nanoseconds * 1e-9

        def feed(ts, answer_expected=True):
            """One sample; wait for its answer (best-effort delivery: never more than one sample in flight)."""
            p_js.publish(joints(ts))
            p_imu.publish(imu(ts))
            ns = int(round(ts * 1e9))
            return spin_until(ex, lambda: ns in answered, 5.0 if answer_expected else 0.05)

        before = [feed(t + 0.002 * k) for k in range(10)]
        stray = feed(t + 1000.0, answer_expected=False)            # one stamp 1000 s ahead
        after = [feed(t + 0.002 * k) for k in range(10, 40)]
        # the first sample may go unanswered (it starts the integration; a best-effort reader may match late)
        assert all(before[1:]) and not stray and all(after), (before, stray, after)   # answered again at once
        k_warn = len(levels)
        assert spin_until(ex, lambda: any(lv != DiagnosticStatus.OK for lv, _ in levels[:k_warn + 2]), 5.0)
        # OK again once a period passes clean, with samples (a period without any is no input: WARN)
        k, deadline = 40, time.monotonic() + 5.0
        while not (levels and levels[-1][0] == DiagnosticStatus.OK) and time.monotonic() < deadline:
            feed(t + 0.002 * k)
            k += 1
        assert levels and levels[-1][0] == DiagnosticStatus.OK, levels[-3:]
