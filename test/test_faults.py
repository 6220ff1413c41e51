"""Fault injection: plant faults of rhex_flip.sim.faults, message faults of the rhex_sim node, sweep presets."""
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from rhex_flip.control.flip_types import Phase
from rhex_flip.model.params import ParameterError, load_robot, load_surface
from rhex_flip.sim.faults import FaultySimulator, PlantFaults
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.sim.simulator import Simulator
from rhex_flip.trial.runner import TrialOptions, run_trial
from rhex_flip.trial.sweep_scenarios import FAULTS, Scenario

ROBOT, SURFACE = load_robot(), load_surface("linoleum")
PUSH = np.array([0.3, 0.3, -0.2, -0.2, 0.1, 0.1])  # some duty that moves the legs


def pair(faults: PlantFaults, seed=3, **sim_changes):
    sp = load_sim_params()
    if sim_changes:
        sp = sp.replace(**sim_changes)
    return Simulator(ROBOT, sp, SURFACE, seed=seed), FaultySimulator(Simulator(ROBOT, sp, SURFACE, seed=seed), faults)


@pytest.mark.parametrize("field, value", [("friction_sine_amplitude", 1.5), ("battery_drop", -1.0),
                                          ("friction_scale", 0.0), ("gyro_bias_step", (0.0, 0.1)),
                                          ("friction_profile", "ramp")])
def test_out_of_range_fault_is_refused_naming_it(field, value):
    with pytest.raises(ParameterError, match=f"fault.{field}"):
        PlantFaults(**{field: value})


def test_friction_profiles_along_x():
    step = PlantFaults(friction_profile="step", friction_step_x=0.1, friction_step_scale=0.5, friction_scale=0.9)
    np.testing.assert_allclose(step.friction_factor([-1.0, 0.0999, 0.1, 2.0]), [0.9, 0.9, 0.45, 0.45])
    sine = PlantFaults(friction_profile="sine", friction_sine_amplitude=0.2, friction_sine_wavelength=0.4)
    np.testing.assert_allclose(sine.friction_factor([0.0, 0.1, 0.3]), [1.0, 1.2, 0.8], atol=1e-12)


def test_gyro_bias_step_adds_exactly_the_bias_from_its_time_on():
    bias = (0.0, 0.05, -0.01)
    ref, sim = pair(PlantFaults(gyro_bias_step=bias, gyro_bias_time=0.01))
    for _ in range(10):
        ref.step(PUSH)
        sim.step(PUSH)
        a, b = ref.sample(), sim.sample()
        expected = np.array(bias) if a.t >= 0.01 - 1e-12 else np.zeros(3)
        np.testing.assert_allclose(b.gyro - a.gyro, expected, atol=1e-12)
        np.testing.assert_array_equal(a.hip_angle, b.hip_angle)  # the plant itself is untouched


@pytest.mark.parametrize("resistance", [0.0, 0.15])
def test_battery_drop_lowers_supply_and_measurement_at_its_time(resistance):
    ref, sim = pair(PlantFaults(battery_drop=2.5, battery_drop_time=0.006), battery_resistance=resistance)
    supply, measured = [], []
    for _ in range(6):
        ref.step(PUSH)
        sim.step(PUSH)
        supply.append((ref.sample().truth.supply_voltage, sim.sample().truth.supply_voltage))
        measured.append(sim.sample().battery_voltage - ref.sample().battery_voltage)
    before, after = np.array(supply[:3]), np.array(supply[3:])
    np.testing.assert_allclose(before[:, 0], before[:, 1], atol=1e-12)  # steps starting before 6 ms
    assert np.all(after[:, 0] - after[:, 1] > 2.0)  # with resistance the sag differs a little with current
    assert np.mean(measured[3:]) < -2.0 and abs(np.mean(measured[:3])) < 1e-9
    sim.reset()  # re-armed: sim time restarts at 0, nominal EMF again
    assert sim.sample().truth.supply_voltage == pytest.approx(23.5)


def test_toe_friction_follows_each_toes_x_and_slows_a_pushing_robot():
    step = PlantFaults(friction_profile="step", friction_step_x=0.0, friction_step_scale=0.5)
    ref, sim = pair(step)
    x = sim.data.geom_xpos[sim._toe_geoms, 0].copy()
    sim.step(PUSH)
    np.testing.assert_allclose(sim.toe_friction, SURFACE.mu_t * step.friction_factor(x))
    assert set(np.round(sim.toe_friction, 6)) == {SURFACE.mu_t, SURFACE.mu_t / 2}  # rear toes behind x = 0
    # 20 % less friction everywhere: the same sweeping legs slip more, so the body moves differently.
    ref, slick = pair(PlantFaults(friction_scale=0.8))
    np.testing.assert_allclose(slick.toe_friction, 0.8 * SURFACE.mu_t)
    for _ in range(100):
        ref.step(np.full(6, 0.6))
        slick.step(np.full(6, 0.6))
    assert abs(ref.sample().truth.position[0] - slick.sample().truth.position[0]) > 1e-4


def test_sweep_fault_scenarios_parse_and_name_their_preset():
    sc = Scenario.parse("carpet+latency_5ms")
    assert (sc.surface, sc.controller, sc.fault, sc.name) == ("carpet", "model_based", "latency_5ms",
                                                              "carpet+latency_5ms")
    assert Scenario.parse("linoleum:open_loop+imu_drop_10").name == "linoleum:open_loop+imu_drop_10"
    with pytest.raises(ValueError, match="fault must be one of"):
        Scenario.parse("carpet+meteor")
    for preset in FAULTS.values():  # every preset is a valid rhex_sim fault setting
        plant = {k.removeprefix("fault."): v for k, v in preset.items()
                 if k not in ("fault.imu_drop_rate", "fault.sensor_latency")}
        PlantFaults.from_dict(plant)


def _by_stamp(bag, topic):
    """{stamp ns: (bag time ns, message)}"""
    out = {}
    with AnyReader([Path(bag)]) as r:
        for c, t, raw in r.messages(connections=[c for c in r.connections if c.topic == topic]):
            m = r.deserialize(raw, c.msgtype)
            out[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = (t, m)
    return out


@pytest.fixture(scope="module")
def latency_trial(tmp_path_factory):
    bag = tmp_path_factory.mktemp("latency") / "bag"
    s = run_trial(TrialOptions(single_process=True, bag=str(bag), after_flip=0.3,
                               overrides={"rhex_sim": {"fault.sensor_latency": 0.005}}))
    return s, bag


def test_lockstep_latency_delivers_every_sample_late_and_the_loop_answers_each(latency_trial):
    s, bag = latency_trial
    imu, js, duty = (_by_stamp(bag, t) for t in ("/imu/data_raw", "/joint_states", "/motor/duty"))
    truth = _by_stamp(bag, "/rhex/ground_truth")
    assert len(imu) > 800 and set(imu) == set(js)
    # Held back 5 ms, rounded up to 3 periods: recorded (sim clock) 6 ms after its stamp; truth is not delayed.
    delays = np.array([t - stamp for stamp, (t, _) in imu.items() if stamp > 10**9])
    assert np.median(delays) == pytest.approx(6e6, abs=0.5e6)
    assert np.median([t - st for st, (t, _) in truth.items() if st > 10**9]) < 1e6
    # every sample reaches the controller and is answered, none is skipped
    stamps = np.array(sorted(imu))
    assert np.diff(stamps).max() == 2_000_000
    assert set(imu) <= set(duty)
    assert s.success and s.thrusts == 1, s.message


def test_the_optimizer_reports_the_age_of_the_samples_it_answers(latency_trial):
    """/diagnostics: thrust_optimizer's input_age_max_ms, each second's oldest input, is the latency (6 ms)."""
    _, bag = latency_trial
    ages = []
    with AnyReader([Path(bag)]) as r:
        for c, _, raw in r.messages(connections=[c for c in r.connections if c.topic == "/diagnostics"]):
            for st in r.deserialize(raw, c.msgtype).status:
                if st.name.startswith("thrust_optimizer"):
                    ages += [float(kv.value) for kv in st.values if kv.key == "input_age_max_ms"]
    assert ages, "no input age in thrust_optimizer's diagnostics"
    assert np.median(ages) == pytest.approx(6.0, abs=0.5), ages


def test_imu_drops_are_seeded_and_the_simulator_does_not_wait_for_them(tmp_path):
    runs = []
    for i in range(2):
        bag = tmp_path / f"drop{i}"
        s = run_trial(TrialOptions(single_process=True, bag=str(bag), after_flip=0.3, seed=4,
                                   overrides={"rhex_sim": {"fault.imu_drop_rate": 0.1}}))
        imu, js, duty = (_by_stamp(bag, t) for t in ("/imu/data_raw", "/joint_states", "/motor/duty"))
        dropped = {k for k in set(js) - set(imu) if k > 10**8}  # after the first command (0.1 s)
        assert 0.07 < len(dropped) / len(js) < 0.13
        assert not dropped & set(duty)  # nobody answers a sample the controller never saw ...
        assert set(imu) <= set(duty)    # ... and every sample it saw is answered
        runs.append((sorted(dropped)[:50], s.max_pitch, s.thrusts))
    assert runs[0] == runs[1]  # same seed: the same samples dropped, the same trial


@pytest.mark.parametrize("single_process", [True, False], ids=["one_process", "installed_processes"])
def test_an_imu_drop_at_the_goal_sample_does_not_hang_the_lockstep_trial(tmp_path, single_process):
    """Seed 613 drops the IMU message of the t = 1.0 s sample, where the simulator paused for the goal: the
    pause moves to the next answered sample (it stopped there for 300 s, then the sweep gave up)."""
    import time
    t0 = time.monotonic()
    s = run_trial(TrialOptions(single_process=single_process, bag=str(tmp_path / "drop613"), after_flip=0.3, seed=613,
                               overrides={"rhex_sim": {"fault.imu_drop_rate": 0.1}}))
    imu = _by_stamp(tmp_path / "drop613", "/imu/data_raw")
    assert 10**9 not in imu                 # the pause sample's IMU message was dropped
    assert s.success and time.monotonic() - t0 < TrialOptions().wall_timeout


@pytest.mark.parametrize("seed", [2, 20])
def test_carpet_flips_with_a_tenth_of_the_imu_samples_lost(tmp_path, seed):
    """Seeds that failed before lost samples were bridged (docs/MEASUREMENTS.md, "A lost IMU sample"): the
    velocity integral then read the stuck rear toe sliding at 0.06-0.1 m/s, its sigma a third of its error.
    Now one thrust with the tail down, and the velocity within 3 sigma of the truth at the thrust's end."""
    bag = tmp_path / f"drop{seed}"
    s = run_trial(TrialOptions(surface="carpet", seed=seed, single_process=True, bag=str(bag), after_flip=0.3,
                               overrides={"rhex_sim": dict(FAULTS["imu_drop_10"])}))
    assert s.success and s.thrusts == 1 and s.tail_lift_max <= 0.010, (s.message, s.thrusts, s.tail_lift_max)
    att, truth = _by_stamp(bag, "/rhex/attitude"), _by_stamp(bag, "/rhex/ground_truth")
    phases = sorted((st, m.phase) for st, (_, m) in _by_stamp(bag, "/rhex/flip_state").items())
    first = [k for k, (_, p) in enumerate(phases) if p in (Phase.THRUST_I, Phase.THRUST_II)][0]
    end = next(k for k in range(first, len(phases)) if phases[k][1] not in (Phase.THRUST_I, Phase.THRUST_II))
    end = max(st for st, _ in phases[first:end] if st in att and st in truth)   # the first thrust's last sample
    est, true = att[end][1], truth[end][1]
    err = max(abs(est.velocity.x - true.velocity.x), abs(est.velocity.z - true.velocity.z))
    assert err <= 3.0 * est.velocity_sigma, (err, est.velocity_sigma)


def test_carpet_flips_on_a_21_volt_battery(tmp_path):
    """Reliability target: the battery sagging from 23.5 to 21 V at the goal still flips carpet. The tail-down
    thrusts cannot (closed loop 0/20: apex 0.67-0.85 rad, the pumping at its fixed point; docs/MEASUREMENTS.md,
    "Where pumping stops"); the tail-free retry from rest does, with the tail lifted."""
    runs = [run_trial(TrialOptions(surface="carpet", seed=seed, single_process=True, bag=str(tmp_path / f"s{seed}"),
                                   after_flip=0.3, overrides={"rhex_sim": dict(FAULTS["battery_21V"])}))
            for seed in (1, 2)]
    assert all(s.success and s.thrusts >= 2 and s.retried for s in runs), [(s.message, s.thrusts) for s in runs]
    assert all(s.tail_lift_max > 0.010 for s in runs), [s.tail_lift_max for s in runs]   # the retry's, not hidden


# -- the same faults in the closed loop (rhex_flip.closed_loop.run_flip, flip_sweep --trial closed-loop) --------
class _RecordingSimulator(Simulator):
    """The simulator, noting the duty each step holds and when the step starts."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.steps = {}

    def step(self, duty6, dt=None):
        self.steps[round(self.time / self.sim_params.control_period)] = np.asarray(duty6, dtype=float).copy()
        super().step(duty6, dt)


def _closed_loop(monkeypatch, faults, seed=1, surface="linoleum"):
    from rhex_flip import closed_loop
    made = []

    def make(*args, **kwargs):
        made.append(_RecordingSimulator(*args, **kwargs))
        return made[-1]
    monkeypatch.setattr(closed_loop, "Simulator", make)
    log = closed_loop.run_flip(ROBOT, load_surface(surface), load_sim_params(), seed=seed, t_max=2.0,
                               settle_after_flip=0.2, rest_time=1.0, faults=faults)
    return log, made[0].steps


@pytest.mark.parametrize("latency, periods", [(0.0, 0), (0.005, 3)])
def test_closed_loop_latency_holds_each_sample_back_and_its_duty_acts_a_period_after_it_arrives(
        monkeypatch, latency, periods):
    """5 ms rounds up to 3 periods, as rhex_sim's delay line does: the duty computed from the sample taken at
    step k acts in step k + 3 + 1."""
    log, steps = _closed_loop(monkeypatch, {"fault.sensor_latency": latency})
    period = load_sim_params().control_period
    k = np.round(log.array("t") / period).astype(int)
    duty = log.array("duty")
    moving = np.flatnonzero(np.abs(duty).max(axis=1) > 0)
    assert len(moving) > 200 and log.flipped
    answered = [i for i in moving if k[i] + periods + 1 in steps]   # the last few: the run ended first
    assert len(answered) >= len(moving) - periods - 2
    for i in answered:
        np.testing.assert_array_equal(steps[k[i] + periods + 1], duty[i])
    assert k[0] == 0 and np.diff(k).max() == 1   # every sample reaches the controller


def test_closed_loop_drops_imu_samples_from_rhex_sims_seeded_stream(monkeypatch):
    from rhex_flip.sim.message_faults import SensorMessageFaults
    log, steps = _closed_loop(monkeypatch, FAULTS["imu_drop_10"], seed=4)
    period = load_sim_params().control_period
    seen = set(np.round(log.array("t") / period).astype(int).tolist())
    stream = SensorMessageFaults(0.0, 0.10, seed=4)
    dropped = {k for k in range(max(seen) + 1) if stream.drop_imu()}
    assert 0.07 < len(dropped) / (max(seen) + 1) < 0.13
    assert seen == set(range(max(seen) + 1)) - dropped
    # no answer comes for a lost sample: over its period the drivers hold the duty of the one before
    held = [k for k in sorted(dropped) if k - 1 not in dropped and k in steps]
    assert len(held) > 20
    for k in held:
        np.testing.assert_array_equal(steps[k], steps[k - 1])
    assert log.flipped


def test_closed_loop_plant_faults_strike_at_their_time(monkeypatch):
    log, _ = _closed_loop(monkeypatch, FAULTS["battery_21V"])
    t, battery = log.array("t"), log.array("battery")
    assert battery[t < 0.99].min() > 23.0 and battery[(t > 1.01) & (t < 1.05)].max() < 21.5


def test_closed_loop_faults_are_checked():
    from rhex_flip.closed_loop import run_flip
    with pytest.raises(ParameterError, match="fault.friction_scal"):
        run_flip(ROBOT, SURFACE, load_sim_params(), faults={"fault.friction_scal": 0.5})
    with pytest.raises(ValueError, match="MuJoCo plant only"):
        run_flip(ROBOT, SURFACE, load_sim_params(), plant="model", faults=FAULTS["latency_5ms"])


def test_a_closed_loop_sweep_trial_applies_its_fault():
    """flip_sweep --trial closed-loop --faults: each fault row runs its fault (it once ran the nominal plant)."""
    from rhex_flip.trial.sweep import closed_loop_trial
    rows = {f: closed_loop_trial("linoleum", "model_based", 1, "mujoco", None, 4.0, (), f)
            for f in ("", "latency_5ms")}
    assert all(r["success"] for r in rows.values())
    assert rows[""]["flip_time"] != rows["latency_5ms"]["flip_time"]
