"""flip_report on synthetic trial bags: figures, summary.json, and robot bags without ground truth."""
import json
import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from sensor_msgs.msg import BatteryState, JointState

from rhex_flip.model.params import load_robot
from rhex_flip.trial.bag_io import load_trial, message_definition, topic_for
from rhex_flip.trial.report import FIGURES, HIPS, main, write_report
from rhex_flip_msgs.msg import Attitude, BodyState, FlipState, HipTorque, MotorDuty

RATE = 500.0  # [Hz]
# (start [s], phase): two thrusts (THRUST_I, then FALLBACK after the first bounce), then the flip.
SCHEDULE = [(0.0, FlipState.IDLE), (0.1, FlipState.START), (0.2, FlipState.POSE_I), (0.3, FlipState.POSE_II),
            (0.4, FlipState.THRUST_I), (0.7, FlipState.THRUST_II), (0.9, FlipState.ASCENT),
            (1.1, FlipState.APEX), (1.15, FlipState.DESCENT), (1.4, FlipState.COLLISION),
            (1.5, FlipState.FALLBACK), (1.8, FlipState.ASCENT), (2.1, FlipState.FLIPPED)]
THRUSTS = (FlipState.THRUST_I, FlipState.FALLBACK)
PITCH_KNOTS = ([0.0, 0.4, 1.1, 1.45, 1.5, 2.1, 2.4], [0.0, 0.0, 1.1, 0.35, 0.35, 1.9, 2.45])
ROBOT = load_robot()
LIFT = 0.02   # [m] how far the synthetic tail corner rises in its lift window


def phase_at(t, schedule):
    return [p for start, p in schedule if start <= t][-1]


def synthetic_trial(schedule=SCHEDULE, duration=2.4, ground_truth=True, lift=(0.8, 0.85)):
    """(topic, message, t [s]) of a flip: pitch from PITCH_KNOTS; with ground truth, the tail lifts in `lift`."""
    out = []
    for k in range(int(duration * RATE) + 1):
        t = k / RATE
        phase = phase_at(t, schedule)
        thrusting = phase in (FlipState.THRUST_I, FlipState.THRUST_II, FlipState.FALLBACK)
        pitch = float(np.interp(t, *PITCH_KNOTS))
        rate = float(np.interp(t + 1e-3, *PITCH_KNOTS) - np.interp(t - 1e-3, *PITCH_KNOTS)) / 2e-3
        tau = -4.0 if thrusting else 0.0
        out.append(("/rhex/attitude", Attitude(pitch=pitch, pitch_rate=rate), t))
        out.append(("/rhex/hip_torque", HipTorque(pair_torque=[tau, tau, tau / 2], motor_torque=[tau / 2] * 6,
                                                  predicted_tail_normal_force=30.0 if thrusting else 0.0), t))
        out.append(("/motor/duty", MotorDuty(duty=[tau / 5] * 6), t))
        out.append(("/joint_states", JointState(name=list(HIPS), position=[0.0] * 6, velocity=[-2.0 * thrusting] * 6,
                                                effort=[tau / 2 * 0.9] * 6), t))
        if ground_truth:
            down = not (lift[0] <= t < lift[1])
            truth = BodyState(pitch=pitch + 0.01, pitch_rate=rate, tail_contact=down,
                              tail_normal_force=35.0 * thrusting * down)
            # the COM over the tail corner on the ground, LIFT higher while the tail is up
            truth.position.z = ROBOT.d * math.sin(truth.pitch) + ROBOT.h * math.cos(truth.pitch) + (0 if down else LIFT)
            out.append(("/rhex/ground_truth", truth, t))
        if k % 10 == 0:
            count = sum(1 for start, p in schedule if start <= t and p in THRUSTS)
            out.append(("/rhex/flip_state", FlipState(phase=phase, thrust_count=count, controller="model_based"), t))
        if k % 50 == 0:
            out.append(("/battery", BatteryState(voltage=23.5), t))
    return out


def write_bag(path, messages, storage=StoragePlugin.MCAP, t0_ns=1_700_000_000 * 10**9):
    """Write (topic, rclpy message, t [s]) as a rosbag2 bag, CDR via rclpy, as a recorder would."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        conns = {}
        for topic, msg, t in messages:
            if topic not in conns:
                msgtype = type(msg).__module__.split(".")[0] + "/msg/" + type(msg).__name__
                msgdef, digest = message_definition(msgtype)
                conns[topic] = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=digest)
            writer.write(conns[topic], t0_ns + int(round(t * 1e9)), serialize_message(msg))
    return path


def test_report_of_a_simulated_flip_writes_figures_and_the_summary(tmp_path):
    bag = write_bag(tmp_path / "sim_trial", synthetic_trial())
    assert main([str(bag)]) == 0
    for name in FIGURES:
        png = bag / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    summary = json.loads((bag / "summary.json").read_text())
    assert summary["success"] is True and summary["final_phase"] == "FLIPPED"
    assert summary["thrusts"] == 2
    # up to FLIPPED (2.1 s, pitch 1.9 rad), not the landing after it (2.45 rad at the end)
    assert summary["max_pitch"] == pytest.approx(1.9, abs=1e-3)
    assert summary["max_pitch_ground_truth"] == pytest.approx(1.91, abs=1e-3)
    assert summary["flip_time"] == pytest.approx(2.1 - 0.1, abs=0.021)  # START -> FLIPPED, FlipState at 50 Hz
    assert summary["tail_lift_max"] == pytest.approx(LIFT, abs=1e-6)  # lifts at 0.8-0.85 s, inside THRUST_II
    assert summary["controller"] == "model_based"
    assert [p["phase"] for p in summary["phases"]][:5] == ["IDLE", "START", "POSE_I", "POSE_II", "THRUST_I"]
    topics = summary["topics"]
    assert topics["/rhex/attitude"]["count"] == 1201 and topics["/rhex/attitude"]["rate_hz"] == pytest.approx(500.0)
    assert topics["/rhex/flip_state"]["rate_hz"] == pytest.approx(50.0)


def test_ground_truth_figures_need_most_of_the_attempts_periods(tmp_path, capsys):
    """A bag whose recorder kept the truth of 1 period in 10 during the attempt (a starved real-time recorder)
    reports no tail lift and no true max pitch from it, and says why; losing 5 % keeps the figures."""
    def thinned(keep):
        """The synthetic trial with the attempt's n-th ground-truth message kept only where keep(n)."""
        kept, n = [], 0
        for topic, msg, t in synthetic_trial():
            if topic == "/rhex/ground_truth" and 0.1 <= t <= 2.1:
                n += 1
                if not keep(n):
                    continue
            kept.append((topic, msg, t))
        return kept
    bag = write_bag(tmp_path / "starved", thinned(lambda n: n % 10 == 0))
    assert main([str(bag)]) == 0
    summary = json.loads((bag / "summary.json").read_text())
    assert summary["truth_coverage"] == pytest.approx(0.1, abs=0.002)
    assert summary["tail_lift_max"] is None and summary["max_pitch_ground_truth"] is None
    assert summary["success"] is True and summary["max_pitch"] == pytest.approx(1.9, abs=1e-3)   # the estimate's
    assert "10 % of the attempt's 2 ms periods" in summary["notes"][0] and "10 %" in capsys.readouterr().err
    summary = write_report(write_bag(tmp_path / "five_percent_lost", thinned(lambda n: n % 20 != 0)), tmp_path / "out")
    assert summary["truth_coverage"] == pytest.approx(0.95, abs=0.002) and summary["notes"] == []
    assert summary["tail_lift_max"] == pytest.approx(LIFT, abs=1e-6)


def test_tail_lift_outside_thrust_phases_is_not_a_lift(tmp_path):
    bag = write_bag(tmp_path / "sim_trial", synthetic_trial(lift=(1.2, 1.3)))  # during DESCENT
    assert write_report(bag)["tail_lift_max"] == pytest.approx(0.0, abs=1e-6)


def test_robot_bag_without_ground_truth_in_sqlite3_still_reports(tmp_path):
    aborted = SCHEDULE[:7] + [(1.0, FlipState.ABORTED)]  # one thrust, then a fault
    bag = write_bag(tmp_path / "robot_trial", synthetic_trial(aborted, duration=1.5, ground_truth=False),
                    storage=StoragePlugin.SQLITE3)
    summary = write_report(bag, out_dir=tmp_path / "report")
    assert "rhex/ground_truth" not in load_trial(bag).series
    assert summary["success"] is False and summary["final_phase"] == "ABORTED"
    assert summary["thrusts"] == 1 and summary["flip_time"] is None
    assert summary["tail_lift_max"] is None and summary["max_pitch_ground_truth"] is None
    assert summary["max_pitch"] == pytest.approx(1.1)  # the first apex; the flip never came
    assert all((tmp_path / "report" / name).stat().st_size > 20_000 for name in FIGURES)


def test_report_refuses_a_path_that_is_not_a_bag(tmp_path, capsys):
    assert main([str(tmp_path / "missing")]) == 2
    assert "not a bag folder" in capsys.readouterr().err


def test_topics_are_found_inside_any_robot_namespace_and_ambiguity_is_refused():
    names = ["/rhex15/rhex/attitude", "/rhex15/imu/data_raw", "/diagnostics"]
    assert topic_for("rhex/attitude", names) == "/rhex15/rhex/attitude"
    assert topic_for("imu/data", names) is None  # not imu/data_raw
    assert topic_for("rhex/ground_truth", names) is None
    two = names + ["/rhex16/rhex/attitude"]
    with pytest.raises(ValueError, match="namespace"):
        topic_for("rhex/attitude", two)
    assert topic_for("rhex/attitude", two, namespace="/rhex16") == "/rhex16/rhex/attitude"
