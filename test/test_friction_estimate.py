"""The online toe friction fit (control/friction_estimate.py): synthetic samples that obey its relations,
what it refuses to learn from, and the closed loop on the simulated robot."""
import dataclasses
import json
import math
import subprocess

import numpy as np
import pytest

from rhex_flip.bench import friction_rows
from rhex_flip.closed_loop import run_flip
from rhex_flip.control.flip_machine import Measurement, Phase
from rhex_flip.control.friction_estimate import (ACTUATION_DELAY, ForceSample, FrictionConfig, FrictionEstimator,
                                                OnlineFriction)
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.model import legs
from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.trial.bag_io import load_trial
from rhex_flip.trial.processes import executable
from rhex_flip.trial.runner import TrialOptions

ROBOT = load_robot()
LINO = load_surface("linoleum")
EXACT = FrictionConfig(mass_sigma=0.0, resistance_sigma=0.0, stiffness_sigma=0.0)   # the constants taken as exact


def synthetic(rng, mu, mu_b=LINO.mu_b, noise=0.0, forces=False, robot=ROBOT):
    """A Thrust I sample built from the fit's own relations at toe friction mu: middle and front toes sliding
    backward and speeding up, the rear toe stuck under its spring and damper, the tail sliding forward; the
    legs' torques and the body's acceleration what the ground forces leave after the toes' masses took
    theirs (robot: the constants that made it)."""
    p = robot
    r, n = p.toe_radius, p.motors_per_pair
    m_toe = n * legs.leg_masses(p)[1]        # a pair's toes
    gamma = np.array([rng.uniform(0.6, 1.3), rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0)])
    compression = np.array([rng.uniform(0.005, 0.015), rng.uniform(-0.004, 0.002), rng.uniform(-0.004, 0.002)])
    rate = np.array([rng.uniform(-0.2, 0.2), 0.0, 0.0])
    toe_acc = np.array([0.0, rng.uniform(-40.0, 0.0), rng.uniform(-40.0, 0.0)])
    l_c = p.l - r - compression
    toe_moment = m_toe * (p.l - compression) * (np.cos(gamma) * GRAVITY + np.sin(gamma) * toe_acc)
    tau = np.zeros(3)
    tau[1:] = rng.uniform(-8.0, -3.0, 2)
    g_z = (toe_moment - tau) / (l_c * np.cos(gamma) + mu * (l_c * np.sin(gamma) + r))
    g_y = mu * g_z
    # the stuck rear toe: any ground force whose radial part its spring and damper carry, balanced by its torque
    g_z[0] = rng.uniform(20.0, 60.0)
    spring = n * (p.leg_stiffness * compression[0] + legs.leg_damping(p) * rate[0])
    g_y[0] = (math.sin(gamma[0]) * g_z[0] - spring) / math.cos(gamma[0])
    tau[0] = toe_moment[0] - (l_c[0] * math.cos(gamma[0]) * g_z[0] + (l_c[0] * math.sin(gamma[0]) + r) * g_y[0])
    f_zc = rng.uniform(0.0, 50.0)
    body = p.m - 3 * m_toe
    acc = np.array([(g_y.sum() - mu_b * f_zc - m_toe * toe_acc.sum()) / body, 0.0,
                    (g_z.sum() + f_zc - p.m * GRAVITY) / body])
    acc += noise * rng.standard_normal(3)
    sample = ForceSample(0.1, acc, gamma, tau + noise * rng.standard_normal(3), np.ones(3, bool), compression,
                         np.array([0.0, -0.3, -0.4]), np.full(3, 0.01), 0.2, 0.01, rate, toe_acc)
    return (sample, (g_z, g_y, f_zc, -mu_b * f_zc)) if forces else sample


def test_every_row_holds_for_the_ground_forces_that_made_the_sample():
    """The balances with the toes' masses, each pair's torque, the stuck rear leg's spring and damper: given
    the forces the sample was built from, nothing is left over; a force off by 1 N shows in its rows."""
    fit = FrictionEstimator(ROBOT, LINO)
    sample, (g_z, g_y, f_zc, g_yc) = synthetic(np.random.default_rng(2), 0.5, forces=True)
    errors = fit.row_errors(sample, g_z, g_y, f_zc, g_yc)
    assert set(errors) == {"z", "y", "tau0", "tau1", "tau2", "spring"}
    assert max(abs(e) for e in errors.values()) < 1e-9
    off = fit.row_errors(sample, g_z + np.array([1.0, 0.0, 0.0]), g_y, f_zc, g_yc)
    assert off["z"] == pytest.approx(-1.0) and off["y"] == pytest.approx(0.0, abs=1e-9)
    assert abs(off["tau0"]) > 0.05 and abs(off["spring"]) > 0.5 and off["tau1"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("mu", [0.25, 0.39, 0.7, 1.1])
def test_samples_that_obey_the_relations_give_back_their_friction(mu):
    rng = np.random.default_rng(3)
    fit, exact = FrictionEstimator(ROBOT, LINO), FrictionEstimator(ROBOT, LINO, EXACT)
    for _ in range(20):
        sample = synthetic(rng, mu, noise=0.05)
        assert fit.update(sample) and exact.update(sample)
    e, x = fit.estimate(), exact.estimate()
    assert x.mu_t == pytest.approx(mu, abs=0.02) and x.samples == 20   # noise 0.05 m/s^2 and N m per sample
    assert 0.0 < x.sigma < 0.02 and x.confident and x.constants_sigma == 0.0
    # the constants' uncertainty moves nothing but the sigma, in quadrature with the noise's
    assert e.mu_t == pytest.approx(x.mu_t, rel=1e-12) and e.constants_sigma > 3.0 * x.sigma
    assert e.sigma == pytest.approx(math.hypot(x.sigma, e.constants_sigma), rel=1e-12)


@pytest.mark.parametrize("constant", ["m", "leg_stiffness"])
def test_a_constant_one_sigma_off_biases_the_fit_by_about_its_share_of_the_sigma(constant):
    """Samples of a robot whose mass (or leg stiffness) is one of its sigma off the fit's constants: the
    estimate is off by at most the constants' sigma and within twice its own; for the mass, far outside the
    noise's sigma, which cannot see a bias every sample shares."""
    rng = np.random.default_rng(7)
    relative = FrictionConfig().constant_errors()[constant]
    plant = dataclasses.replace(ROBOT, **{constant: getattr(ROBOT, constant) * (1.0 + relative)})
    fit, exact = FrictionEstimator(ROBOT, LINO), FrictionEstimator(ROBOT, LINO, EXACT)
    told = FrictionEstimator(plant, LINO, EXACT)                # a fit that knows the plant's constant
    for _ in range(20):
        sample = synthetic(rng, 0.5, noise=0.05, robot=plant)
        fit.update(sample), exact.update(sample), told.update(sample)
    e, x = fit.estimate(), exact.estimate()
    share = x.mu_t - told.estimate().mu_t                      # what the constant's error alone moves
    assert told.estimate().mu_t == pytest.approx(0.5, abs=0.02)
    assert abs(share) <= e.constants_sigma + 1e-9 and abs(e.mu_t - 0.5) < 2.0 * e.sigma
    if constant == "m":   # a mass error shifts every balance alike: the residuals' spread does not show it
        assert abs(share) > 3.0 * x.sigma


def test_few_samples_or_a_wide_fit_are_not_confident():
    rng = np.random.default_rng(4)
    fit = FrictionEstimator(ROBOT, LINO)
    for _ in range(3):
        fit.update(synthetic(rng, 0.5, noise=0.05))
    assert not fit.estimate().confident          # fewer than min_samples
    noisy = FrictionEstimator(ROBOT, LINO)
    for _ in range(20):
        noisy.update(synthetic(rng, 0.5, noise=3.0))
    e = noisy.estimate()
    assert e.sigma > noisy.cfg.confident_sigma and not e.confident


def test_static_front_toes_and_a_resting_rear_toe_and_tail_teach_nothing():
    rng = np.random.default_rng(5)
    fit = FrictionEstimator(ROBOT, LINO)
    s = synthetic(rng, 0.5)
    assert not fit.update(dataclasses.replace(s, toe_speed=np.array([0.0, -0.3, -0.01])))   # front toe at rest
    assert not fit.update(dataclasses.replace(s, in_contact=np.array([True, False, False])))  # neither touches
    assert not fit.update(dataclasses.replace(s, tail_speed=0.0))   # rear stuck, tail at rest: no dof left
    assert not fit.update(dataclasses.replace(s, acceleration=np.full(3, np.nan)))
    assert fit.samples == 0 and math.isnan(fit.estimate().mu_t) and not fit.estimate().confident


def test_one_sample_the_model_does_not_describe_barely_moves_the_fit():
    """A toe off the ground for one period (MuJoCo's sliding contacts chatter) reads as a wild sample."""
    rng = np.random.default_rng(6)
    fit = FrictionEstimator(ROBOT, LINO)
    for _ in range(20):
        fit.update(synthetic(rng, 0.6, noise=0.05))
    wild = synthetic(rng, 0.6)
    fit.update(dataclasses.replace(wild, acceleration=wild.acceleration + np.array([-6.0, 0.0, -8.0])))
    assert fit.estimate().mu_t == pytest.approx(0.6, abs=0.02)


def _measurement(t, hip_speed=0.0):
    return Measurement(t, 0.1, 0.5, 0.0, np.zeros(6), np.full(6, hip_speed), 24.0, np.ones(3, bool), False,
                       np.zeros(3), np.zeros(3), np.array([0.0, -0.3, -0.3]), np.full(3, 0.01), np.zeros(3), 0.01)


def test_the_loop_feeds_a_sample_the_torque_commanded_actuation_delay_cycles_before_and_only_thrust_i_s():
    online = OnlineFriction(ROBOT, LINO)
    seen = []
    online.fit.update = lambda s, variant_torque=None: seen.append(s.leg_torque) or False
    phases = [Phase.POSE_II, Phase.THRUST_I, Phase.THRUST_I, Phase.THRUST_I, Phase.THRUST_II, Phase.THRUST_II]
    for k, phase in enumerate(phases):
        online.record(_measurement(0.002 * k), phase, np.full(6, -1.0 - k))
    # samples 3, 4, 5 measured the commands of samples 1, 2, 3 (Thrust I); sample 2 that of the Pose II one
    assert len(seen) == 3 and ACTUATION_DELAY == 2
    assert [round(float(tau[1]), 6) for tau in seen] == [-4.0, -6.0, -8.0]   # two motors of -2, -3, -4 N m


def test_the_closed_loop_fit_on_linoleum_reads_the_plant_s_friction_and_the_flip_still_succeeds():
    log = run_flip(ROBOT, LINO, load_sim_params(None), seed=1, thrust_config=MaxThrustConfig(estimate_friction=True))
    assert log.success and log.mu_t_samples >= 10 and len(log.friction_samples) == log.mu_t_samples
    assert log.mu_t_estimate == pytest.approx(LINO.mu_t, abs=0.05)   # measured 0.36-0.42 over seeds 1-20
    # Each row's error with the simulator's own ground forces in it is of the size the fit weights it with
    # (its sigma: the RMS over four surfaces, bench/friction_rows.py), and the horizontal balance, with the
    # toes' masses, is not biased by the ~4 N the body's mass alone leaves (docs/MEASUREMENTS.md).
    cfg = FrictionConfig()
    errors = {kind: np.asarray(e) for kind, e in friction_rows.row_errors(ROBOT, LINO, log).items()}
    assert set(errors) == set(friction_rows.KINDS)
    for kind, field in friction_rows.KINDS.items():
        rms = float(np.sqrt(np.mean(errors[kind] ** 2)))
        assert 0.5 * getattr(cfg, field) < rms < 2.0 * getattr(cfg, field), (kind, rms)
    assert abs(np.median(errors["horizontal balance"])) < 2.0


def test_on_a_plant_with_hotter_windings_the_fit_s_sigma_covers_its_bias_and_the_lp_keeps_the_file():
    """The plant's armature resistance 20 % above config/robot.yaml's (the sweep's edge): the motors give less
    torque than the fit's forces say, and it reads that as less friction. Its noise sigma alone puts the error
    at many sigma; with the constants' it is within two, so the fit never claims confidence and the LP
    flies on the surface file's mu_t (measured: error -0.24, sigma 0.17, noise 0.03, seeds 1-3)."""
    hot = load_sim_params(None).replace(override={"robot": {"r_a": 1.2 * ROBOT.r_a}, "surface": {}})
    log = run_flip(ROBOT, LINO, hot, seed=1, thrust_config=MaxThrustConfig(estimate_friction=True))
    assert log.success and log.mu_t_samples >= 10
    error = log.mu_t_estimate - LINO.mu_t
    exact = FrictionEstimator(ROBOT, LINO, EXACT)   # the same samples, the constants taken as exact
    assert all(exact.update(sample) for sample in log.friction_samples)
    assert exact.estimate().mu_t == pytest.approx(log.mu_t_estimate, rel=1e-9)
    assert error < -3.0 * exact.estimate().sigma     # the noise's sigma alone: overconfident
    assert abs(error) < 2.0 * log.mu_t_sigma         # the constants' with it: covered
    assert np.all(log.array("mu_t") == LINO.mu_t)    # never confident: the LP kept the file's value


def test_a_robot_with_measured_constants_flies_on_the_fit_of_a_floor_more_slippery_than_its_file():
    """Mass to 0.5 %, winding resistance to 1 %, legs to 5 %: on a 0.25 plant under linoleum's 0.39 the fit's
    sigma falls below confident_sigma in Thrust I and the LP takes its mu_t from then on; the flip succeeds
    (closed loop, seeds 1-20: 19/20 trials took the fit, sigma 0.023-0.032, all in one thrust)."""
    slippery = load_sim_params(None).replace(override={"robot": {}, "surface": {"mu_t": 0.25}})
    measured = MaxThrustConfig(estimate_friction=True, friction_mass_sigma=0.005, friction_resistance_sigma=0.01,
                               friction_stiffness_sigma=0.05)
    log = run_flip(ROBOT, LINO, slippery, seed=1, thrust_config=measured)
    lp_mu = log.array("mu_t")
    took = np.flatnonzero(lp_mu != LINO.mu_t)
    assert log.success and log.thrusts == 1 and took.size
    assert log.array("phase")[took[0]] == Phase.THRUST_I and np.all(np.abs(lp_mu[took] - 0.25) < 0.05)
    assert log.mu_t_sigma <= FrictionConfig().confident_sigma


def test_flip_trial_estimate_friction_reports_the_fit_from_the_graph(tmp_path):
    """The installed flip_trial, one process: FlipState carries the fit, the JSON its end value."""
    out = subprocess.run([executable("flip_trial"), "--estimate-friction", "--single-process", "--no-report",
                          "--json", "--bag", str(tmp_path / "bag")], capture_output=True, text=True,
                         timeout=TrialOptions().wall_timeout + 60.0)   # past the trial's own bound: its message
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["mu_t_estimate"] == pytest.approx(LINO.mu_t, abs=0.05)
    assert 0.1 < summary["mu_t_sigma"] < 0.4   # the constants' uncertainty: 0.23-0.27 closed loop, seeds 1-20
    states = load_trial(tmp_path / "bag", keys=("rhex/flip_state",)).series["rhex/flip_state"]
    fitted = np.isfinite(np.asarray(states["mu_t_estimate"], dtype=float))
    assert fitted.any() and not fitted.all()        # nan until Thrust I's first samples
    assert np.all(np.asarray(states["mu_t"], dtype=float) == LINO.mu_t)   # never confident: the file's value
