"""Every node under bad input: NaN/Inf, wrong lengths, out-of-order stamps, limits, run-time parameters, bad files.

Whatever is sent, nothing non-finite or out of range is published, and each
refusal is counted in /diagnostics.
"""
import math
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from sensor_msgs.msg import BatteryState, Imu, JointState

from rhex_flip.control.flip_machine import THRUST_PHASES, Phase
from rhex_flip.model.params import config_dir, load_robot, surface_path
from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorNode
from rhex_flip.nodes.base import StartupError
from rhex_flip.nodes.duty_mapper import DutyMapperNode
from rhex_flip.nodes.rhex_sim import RhexSimNode
from rhex_flip.nodes.thrust_optimizer import ThrustOptimizerNode
from rhex_flip.nodes.toe_stiction_detector import ToeStictionDetectorNode
from rhex_flip.trial.graph import InProcessGraph
from rhex_flip_msgs.action import SelfRight
from rhex_flip_msgs.msg import Attitude, FlipState, HipTorque, MotorDuty, ToeContact
from node_harness import Harness, finite, stamp
from test_node_process import start_executable

NAN, INF = math.nan, math.inf
UPSIDE_DOWN = (1.0, 0.0, 0.0, 0.0)  # (x, y, z, w): rolled pi about x
HIPS = [f"hip_{i}" for i in range(6)]


def joints(t, position=(math.pi,) * 6, velocity=(0.0,) * 6):
    m = JointState(name=HIPS[:len(position)], position=list(position), velocity=list(velocity),
                   effort=[0.0] * len(position))
    m.header.stamp = stamp(t)
    return m


def imu(t, gyro=(0.0, 0.0, 0.0), accel=(0.0, 0.0, -9.81)):
    m = Imu()
    m.header.stamp = stamp(t)
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = gyro
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = accel
    return m


def attitude(t, pitch=0.0, rate=0.0, acc=0.0, q=UPSIDE_DOWN):
    m = Attitude(pitch=pitch, pitch_rate=rate, pitch_acceleration=acc)
    m.header.stamp = stamp(t)
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = q
    return m


def battery(t, v=23.5):
    m = BatteryState(voltage=v)
    m.header.stamp = stamp(t)
    return m


def torque(t, tau):
    m = HipTorque(motor_torque=np.asarray(tau, float))
    m.header.stamp = stamp(t)
    return m


def now_s(node) -> float:
    return node.get_clock().now().nanoseconds * 1e-9


def count(counters, key) -> int:
    return int(counters.get(key, 0))


def test_duty_mapper_bad_commands_never_give_nan_or_out_of_range_duty():
    robot = load_robot()
    with Harness(DutyMapperNode, command_timeout=0.5) as h:  # the timeout itself: test_fail_safe
        out = h.listen(MotorDuty, "motor/duty")
        p_tau, p_js, p_bat = (h.publisher(*a) for a in ((HipTorque, "rhex/hip_torque"), (JointState, "joint_states"),
                                                       (BatteryState, "battery")))
        t = now_s(h.node)

        def send(dt, tau, js=None):
            n = len(out)
            p_js.publish(js or joints(t + dt, velocity=(1.0,) * 6))
            p_tau.publish(torque(t + dt, tau))
            assert h.spin_until(lambda: any(m.header.stamp == stamp(t + dt) for m in out[n:]), 2.0)
            h.spin(0.02)
            # the last answer of that stamp: a joint state may be answered with zero duty first (watchdog)
            return [m for m in out[n:] if m.header.stamp == stamp(t + dt)][-1].duty

        assert h.spin_until(lambda: all(p.get_subscription_count() for p in (p_tau, p_js, p_bat)), 5.0)
        p_bat.publish(battery(t - 0.01))
        h.spin_until(lambda: h.node.battery.latest_before(10**19) is not None, 2.0)
        good = send(0.000, [0.5] * 6)
        assert np.all(good > 0)
        assert np.array_equal(send(0.002, [NAN, 0, 0, 0, 0, 0]), good)  # refused: the previous command stays
        assert np.array_equal(send(0.004, [0, INF, 0, 0, 0, -INF]), good)
        clipped = send(0.006, [100.0, -100.0, 0, 0, 0, 0])  # far beyond the motor limits
        assert clipped[0] == 1.0 and clipped[1] == -1.0
        assert np.array_equal(send(0.001, [0.1] * 6), clipped)  # stamped before the newest: refused
        send(0.008, [0.2] * 6, js=joints(t + 0.008, velocity=(1.0,) * 5))  # five hip speeds
        send(0.010, [0.2] * 6, js=joints(t + 0.010, velocity=(NAN,) * 6))
        p_bat.publish(battery(t + 0.011, NAN))
        p_bat.publish(battery(t + 0.011, -5.0))
        d = send(0.012, [0.3] * 6)
        from rhex_flip.model.motor import duty_from_torque
        np.testing.assert_allclose(d, duty_from_torque(robot, np.full(6, 0.3), np.ones(6), 23.5), rtol=1e-12)
        assert all(finite(m.duty) and np.all(np.abs(m.duty) <= 1.0) for m in out)
        c = h.counters()
        assert count(c, "rejected_torque") == 2 and count(c, "rejected_out_of_order") == 1
        assert count(c, "rejected_joint_state") == 2 and count(c, "rejected_battery") == 2
        assert count(c, "clipped") >= 2


def test_duty_mapper_run_time_parameter_out_of_range_is_rejected_and_old_value_kept():
    with Harness(DutyMapperNode) as h:
        res = h.node.set_parameters([Parameter("command_timeout", value=3.0)])[0]
        assert not res.successful and "command_timeout" in res.reason or "range" in res.reason
        assert h.node.get_parameter("command_timeout").value == 0.02 and h.node.mapper.command_timeout == 0.02
        res = h.node.set_parameters([Parameter("command_timeout", value="fast")])[0]
        assert not res.successful and h.node.get_parameter("command_timeout").value == 0.02
        assert h.node.set_parameters([Parameter("command_timeout", value=0.05)])[0].successful
        assert h.node.mapper.command_timeout == 0.05  # an in-range change acts at once


def test_attitude_estimator_refuses_nan_inf_wrong_length_and_out_of_order():
    with Harness(AttitudeEstimatorNode) as h:
        out = h.listen(Attitude, "rhex/attitude")
        out_imu = h.listen(Imu, "imu/data")
        p_imu, p_js = h.publisher(Imu, "imu/data_raw"), h.publisher(JointState, "joint_states")
        assert h.spin_until(lambda: p_imu.get_subscription_count() and p_js.get_subscription_count(), 5.0)
        t = now_s(h.node)

        def send(k, js_kwargs=None, **imu_kwargs):
            p_js.publish(joints(t + 0.002 * k, **(js_kwargs or {})))
            p_imu.publish(imu(t + 0.002 * k, **imu_kwargs))
            h.spin(0.03)

        for k in range(5):
            send(k)
        n = len(out)
        send(5, gyro=(NAN, 0.0, 0.0))
        send(6, accel=(0.0, INF, -9.81))
        send(3)  # out of order
        send(7, js_kwargs=dict(position=(math.pi,) * 5))  # five hips: integrates, no kinematic pitch
        send(8, js_kwargs=dict(position=(NAN,) * 6))
        assert h.spin_until(lambda: len(out) >= n + 2, 2.0)
        stamps = [m.header.stamp for m in out[n:]]
        assert stamps == [stamp(t + 0.014), stamp(t + 0.016)]
        assert all(finite([m.pitch, m.pitch_rate, m.pitch_acceleration, m.orientation.w]) for m in out)
        assert all(finite([m.angular_velocity.x, m.orientation.x]) for m in out_imu)
        c = h.counters()
        assert count(c, "rejected_imu") == 2 and count(c, "rejected_out_of_order") == 1
        assert count(c, "rejected_joint_state") == 2


def test_toe_stiction_detector_refuses_nan_wrong_length_and_out_of_order():
    with Harness(ToeStictionDetectorNode) as h:
        out = h.listen(ToeContact, "rhex/toe_contact")
        p_att, p_js = h.publisher(Attitude, "rhex/attitude"), h.publisher(JointState, "joint_states")
        assert h.spin_until(lambda: p_att.get_subscription_count() and p_js.get_subscription_count(), 5.0)
        t = now_s(h.node)

        def send(k, js_kwargs=None, **att_kwargs):
            p_js.publish(joints(t + 0.002 * k, **(js_kwargs or {})))
            p_att.publish(attitude(t + 0.002 * k, **att_kwargs))
            h.spin(0.03)

        send(0)
        send(1, pitch=NAN)
        send(2, rate=INF)
        send(3, js_kwargs=dict(position=(math.pi,) * 7))
        send(4)
        send(2)  # out of order
        assert h.spin_until(lambda: len(out) >= 2, 2.0)
        assert [m.header.stamp for m in out] == [stamp(t), stamp(t + 0.008)]
        assert all(finite([m.evidence, m.threshold]) for m in out)
        c = h.counters()
        assert count(c, "rejected_input") == 3 and count(c, "rejected_out_of_order") == 1


def test_thrust_optimizer_answers_bad_or_stale_inputs_with_zero_torque_never_nan():
    with Harness(ThrustOptimizerNode) as h:
        out = h.listen(HipTorque, "rhex/hip_torque")
        pubs = {n: h.publisher(tp, topic) for n, tp, topic in (("c", ToeContact, "rhex/toe_contact"),
                                                               ("a", Attitude, "rhex/attitude"),
                                                               ("j", JointState, "joint_states"),
                                                               ("b", BatteryState, "battery"))}
        assert h.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()), 5.0)
        t = now_s(h.node)
        pubs["b"].publish(battery(t - 0.01))
        h.spin(0.05)

        def send(ts, att=None, js=None):
            pubs["j"].publish(js or joints(ts))
            pubs["a"].publish(att or attitude(ts))
            c = ToeContact(in_contact=[True, True, True])
            c.header.stamp = stamp(ts)
            pubs["c"].publish(c)
            h.spin(0.03)

        t = now_s(h.node)
        send(t)
        send(t + 0.002, att=attitude(t + 0.002, pitch=NAN))
        send(t + 0.004, js=joints(t + 0.004, velocity=(0.0,) * 5))
        send(t + 0.006, att=attitude(t + 0.006, q=(NAN, 0.0, 0.0, 1.0)))
        send(t - 1.0)  # out of order
        t2 = now_s(h.node) + 0.002
        send(t2 - 0.5, att=attitude(t2 - 0.5), js=joints(t2 - 0.5))  # also out of order: older than the newest
        assert h.spin_until(lambda: len(out) >= 4, 2.0)
        assert all(finite(m.motor_torque) and finite(m.pair_torque) for m in out)
        assert [bool(m.fallback) for m in out[1:3]] == [True, True] and not np.any(out[1].motor_torque)
        c = h.counters()
        assert count(c, "rejected_nonfinite") == 1 and count(c, "rejected_joint_state") == 1
        assert count(c, "rejected_out_of_order") == 2
    # stale: inputs stamped 0.1 s before the node's clock
    with Harness(ThrustOptimizerNode) as h:
        out = h.listen(HipTorque, "rhex/hip_torque")
        p_c, p_a, p_j, p_b = (h.publisher(*a) for a in ((ToeContact, "rhex/toe_contact"), (Attitude, "rhex/attitude"),
                                                        (JointState, "joint_states"), (BatteryState, "battery")))
        assert h.spin_until(lambda: all(p.get_subscription_count() for p in (p_c, p_a, p_j, p_b)), 5.0)
        ts = now_s(h.node) - 0.1
        p_b.publish(battery(ts - 0.01))
        h.spin(0.05)
        p_j.publish(joints(ts))
        p_a.publish(attitude(ts))
        c = ToeContact()
        c.header.stamp = stamp(ts)
        p_c.publish(c)
        assert h.spin_until(lambda: len(out) >= 1, 2.0)
        assert out[0].fallback and not np.any(out[0].motor_torque)
        assert count(h.counters(), "rejected_stale") == 1


def test_rhex_sim_counts_bad_duty_and_gives_those_motors_zero_torque():
    with Harness(RhexSimNode, **{"sim.settle_time": 0.2}) as h:
        js = h.listen(JointState, "joint_states")
        p = h.publisher(MotorDuty, "motor/duty")
        assert h.spin_until(lambda: h.tester.count_subscribers("motor/duty") > 0 and len(js) > 0, 5.0)
        for k, duty in enumerate(([NAN, 0, 0, 0, 0, 0], [1.5, -INF, 0, 0, 0, 0], [0.2] * 6)):
            n = len(js)
            msg = MotorDuty(duty=duty)
            msg.header.stamp = js[-1].header.stamp  # answers the awaited sample: the simulator steps on
            p.publish(msg)
            assert h.spin_until(lambda: len(js) > n, 3.0)
        h.spin_until(lambda: h.node.sim.time >= 0.006, 2.0)
        assert all(finite(m.position) and finite(m.velocity) for m in js)
        c = h.counters()
        assert count(c, "rejected_duty") == 2
        # the NaN, the 1.5 and the -Inf at least once each (a latched duty acts until the next answer)
        assert count(c, "rejected_motor_commands") >= 3
        assert np.all(np.isfinite(h.node.sim.data.qpos))


def test_goal_while_a_flip_runs_is_refused_and_the_flip_goes_on():
    with InProcessGraph(overrides={"rhex_sim": {"autostart": True}}) as g:
        client = rclpy.create_node("goal_client", context=g.context)
        g.add_node(client)
        action = ActionClient(client, SelfRight, "self_right")
        phases = []
        client.create_subscription(FlipState, "rhex/flip_state", lambda m: phases.append(Phase(m.phase)), 100)
        opt = g.nodes["thrust_optimizer"]

        def wait(future, timeout=20.0):
            end = __import__("time").monotonic() + timeout
            while not future.done() and __import__("time").monotonic() < end:
                g.spin_once(0.01)
            assert future.done()
            return future.result()

        assert _spin_until(g, lambda: opt.last is not None and opt.last.t > 1.0 and action.server_is_ready(), 60.0)
        first = wait(action.send_goal_async(SelfRight.Goal()))
        assert first.accepted
        assert _spin_until(g, lambda: phases and phases[-1] in THRUST_PHASES, 30.0)
        second = wait(action.send_goal_async(SelfRight.Goal()))
        assert not second.accepted
        result = wait(first.get_result_async(), 60.0).result
        assert result.success, result.message  # the running flip was not disturbed
        client.destroy_node()


def _spin_until(graph, predicate, timeout):
    import time
    end = time.monotonic() + timeout
    while time.monotonic() < end and not predicate():
        graph.spin_once(0.01)
    return predicate()


# -- files ----------------------------------------------------------------------------------------------
def _params_file(tmp_path, name, section, values):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {section: values}}}))
    return str(path)


def test_surface_file_missing_mu_t_stops_the_node_naming_the_key(tmp_path):
    doc = yaml.safe_load(surface_path("carpet").read_text())["/**"]["ros__parameters"]["surface"]
    del doc["mu_t"]
    f = _params_file(tmp_path, "carpet_no_mu.yaml", "surface", doc)
    with pytest.raises(StartupError, match=r"surface\.mu_t"):
        Harness(ThrustOptimizerNode, files=[f])


def test_robot_file_with_a_string_for_m_stops_the_node_naming_the_key(tmp_path):
    doc = yaml.safe_load((config_dir() / "robot.yaml").read_text())["/**"]["ros__parameters"]["robot"]
    doc["m"] = "heavy"
    f = _params_file(tmp_path, "robot_bad_m.yaml", "robot", doc)
    with pytest.raises(StartupError, match=r"robot\.m"):
        Harness(DutyMapperNode, files=[f])


def test_sim_file_missing_a_key_stops_the_simulator_naming_it(tmp_path):
    doc = yaml.safe_load((config_dir() / "sim.yaml").read_text())["/**"]["ros__parameters"]["sim"]
    del doc["timestep"]
    f = _params_file(tmp_path, "sim_no_dt.yaml", "sim", doc)
    with pytest.raises(StartupError, match=r"timestep"):
        Harness(RhexSimNode, sim_params_file=f)


def test_malformed_yaml_stops_the_executable_with_exit_2_and_a_clear_error(tmp_path):
    f = tmp_path / "broken.yaml"
    f.write_text("/**:\n  ros__parameters:\n    command_timeout: [0.02\n")
    proc = start_executable("duty_mapper", "--params-file", str(f))
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "cannot start" in out, out


@pytest.mark.parametrize("node_class, name, bad", [
    (AttitudeEstimatorNode, "rest_gyro", 5.0), (ToeStictionDetectorNode, "contact_tolerance", -0.01),
    (ThrustOptimizerNode, "tail_force_margin", 500.0), (RhexSimNode, "fault.imu_drop_rate", 1.5),
    (RhexSimNode, "fault.sensor_latency", 0.5), (DutyMapperNode, "command_timeout", 0.0)])
def test_every_node_rejects_an_out_of_range_run_time_parameter_and_keeps_the_old_value(node_class, name, bad):
    with Harness(node_class) as h:
        before = h.node.get_parameter(name).value
        res = h.node.set_parameters([Parameter(name, value=bad)])[0]
        assert not res.successful
        assert h.node.get_parameter(name).value == before


def test_a_late_sample_gives_zero_torque_and_the_attempt_goes_on_until_the_stale_limit():
    from rhex_flip.nodes.clock_utils import stamp_ns
    from rhex_flip.nodes.thrust_optimizer import _PendingGoal
    with Harness(ThrustOptimizerNode) as h:
        node = h.node
        t0 = now_s(node)
        node.battery.put(stamp_ns(stamp(t0 - 0.01)), 23.5)

        def sample(k, age=0.0):
            ts = t0 + 0.002 * k
            contact = ToeContact(in_contact=[True] * 3, compression=[0.0] * 3)
            contact.header.stamp = stamp(ts)
            node.on_sample({"contact": contact, "att": attitude(ts - age), "joints": joints(ts - age)}, True)

        states = []   # rhex/flip_state, as a recorder would see it
        node.pub_state = SimpleNamespace(get_subscription_count=lambda: 1, publish=states.append)
        sample(0)
        node.machine.start(t0)
        node.goal = _PendingGoal()
        for k in range(1, 5):
            sample(k)
        sample(5, age=1.0)                              # one sample whose inputs are a second old
        assert not node.machine.done
        for k in range(6, 10):
            sample(k)
        for k in range(10, 40):                         # stale for 60 ms: over FlipConfig.stale_timeout, but
            sample(k, age=1.0)                          # before the thrust (posing) the limit is pose_timeout
        assert node.machine.phase == Phase.POSE_I
        limit = node.flip_cfg.pose_timeout
        for k in range(40, 10 + round(limit / 0.002) + 2):
            sample(k, age=1.0)
        assert node.machine.phase == Phase.ABORTED and f"stale or invalid for over {limit} s" in node.machine.result().message
        # the abort came on a sample without a cycle: rhex/flip_state still says so, and why
        assert states[-1].phase == Phase.ABORTED and states[-1].outcome == node.machine.result().message
        assert all(bool(st.outcome) == (st.phase == Phase.ABORTED) for st in states)
