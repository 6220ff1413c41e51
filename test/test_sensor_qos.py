"""Sensor topics take best-effort drivers (REP-2003 sensor data QoS) as well as reliable ones."""
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorNode
from rhex_flip_msgs.msg import Attitude
from node_harness import Harness
from test_bad_input import imu, joints, now_s

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.mark.parametrize("driver_qos, node_qos, heard", [
    (qos_profile_sensor_data, "sensor_data", True),   # a best-effort driver: the default works with it
    (RELIABLE, "sensor_data", True),                  # a reliable driver (rhex_sim) too
    (qos_profile_sensor_data, "reliable", False),     # the lockstep setting would hear no best-effort driver
])
def test_the_estimator_hears_a_driver_of_either_reliability(driver_qos, node_qos, heard):
    with Harness(AttitudeEstimatorNode, sensor_qos=node_qos) as h:
        out = h.listen(Attitude, "rhex/attitude")
        p_imu = h.tester.create_publisher(Imu, "imu/data_raw", driver_qos)
        p_js = h.tester.create_publisher(JointState, "joint_states", driver_qos)
        h.spin(0.5)                                              # discovery, matched or not
        t = now_s(h.node)
        for k in range(20):
            p_js.publish(joints(t + 0.002 * k))
            p_imu.publish(imu(t + 0.002 * k))
            h.spin(0.01)
        assert h.spin_until(lambda: len(out) >= 15, 2.0) == heard, len(out)
