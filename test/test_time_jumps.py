"""A clock that jumps (a future stamp, a restarted replay) costs a few samples, not the node."""
from sensor_msgs.msg import Imu, JointState

from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorNode
from rhex_flip.nodes.stamp_sync import StampOrder
from rhex_flip_msgs.msg import Attitude
from node_harness import Harness, stamp
from test_bad_input import count, imu, joints, now_s


def test_order_refuses_old_stamps_but_follows_a_new_timeline():
    order = StampOrder(resync_after=5)
    assert order.accept(100) and order.accept(200)
    assert not order.accept(150) and not order.accept(120)     # stray old samples: refused
    assert order.accept(300) and not order.jumped
    order.accept(10**12)                                         # one sample stamped far in the future
    accepted = [order.accept(400 + 2 * k) for k in range(6)]     # the clock goes on from where it was
    assert accepted == [False, False, False, False, True, True]
    assert order.jumps == 1 and order.last == 410


def test_repeated_or_shuffled_old_stamps_never_resync():
    order = StampOrder(resync_after=3)
    order.accept(1000)
    assert not any(order.accept(s) for s in (500, 400, 600, 300, 700, 200, 1000))
    assert order.jumps == 0


def test_attitude_estimator_recovers_from_a_future_stamp():
    with Harness(AttitudeEstimatorNode) as h:
        out = h.listen(Attitude, "rhex/attitude")
        pubs = (h.publisher(JointState, "joint_states"), h.publisher(Imu, "imu/data_raw"))
        assert h.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 5.0)
        t = now_s(h.node)
        # five samples, one stamped 1000 s ahead (e.g. a wall-clock stamp into a sim-time graph), 40 more
        stamps = [t + 0.002 * k for k in range(5)] + [t + 1000.0] + [t + 0.002 * k for k in range(5, 45)]
        n = 0
        for i, ts in enumerate(stamps):
            pubs[0].publish(joints(ts))
            pubs[1].publish(imu(ts))
            h.spin(0.01)
            n = len(out) if i == 5 else n
        h.spin(0.1)
        later = [m.header.stamp for m in out[n:]]
        assert stamp(t + 0.002 * 44) in later and len(later) >= 40 - StampOrder().resync_after
        c = h.counters()
        assert count(c, "time_jumps") == 1 and count(c, "rejected_out_of_order") == StampOrder().resync_after - 1
