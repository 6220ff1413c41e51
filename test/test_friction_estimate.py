"""The online toe friction fit (control/friction_estimate.py): synthetic samples that obey its relations,
what it refuses to learn from, and the closed loop on the simulated robot."""
import dataclasses
import json
import math
import subprocess

import numpy as np
import pytest

from rhex_flip.closed_loop import run_flip
from rhex_flip.control.flip_machine import Measurement, Phase
from rhex_flip.control.friction_estimate import ACTUATION_DELAY, ForceSample, FrictionEstimator, OnlineFriction
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.model.dynamics import GRAVITY
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.trial.bag_io import load_trial
from rhex_flip.trial.processes import executable
from rhex_flip.trial.runner import TrialOptions

ROBOT = load_robot()
LINO = load_surface("linoleum")


def synthetic(rng, mu, mu_b=LINO.mu_b, noise=0.0):
    """A Thrust I sample built from the fit's own relations at toe friction mu: middle and front toes sliding
    backward, the rear toe stuck under its spring, the tail sliding forward."""
    p = ROBOT
    r = p.toe_radius
    gamma = np.array([rng.uniform(0.6, 1.3), rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0)])
    compression = np.array([rng.uniform(0.005, 0.015), rng.uniform(-0.004, 0.002), rng.uniform(-0.004, 0.002)])
    l_c = p.l - r - compression
    tau = np.zeros(3)
    tau[1:] = rng.uniform(-8.0, -3.0, 2)
    g_z = -tau / (l_c * np.cos(gamma) + mu * (l_c * np.sin(gamma) + r))
    g_y = mu * g_z
    # the stuck rear toe: any ground force whose radial part its spring carries, balanced by its torque
    g_z[0] = rng.uniform(20.0, 60.0)
    spring = p.motors_per_pair * p.leg_stiffness * compression[0]
    g_y[0] = (math.sin(gamma[0]) * g_z[0] - spring) / math.cos(gamma[0])
    tau[0] = -(l_c[0] * math.cos(gamma[0]) * g_z[0] + (l_c[0] * math.sin(gamma[0]) + r) * g_y[0])
    f_zc = rng.uniform(0.0, 50.0)
    acc = np.array([(g_y.sum() - mu_b * f_zc) / p.m, 0.0, (g_z.sum() + f_zc) / p.m - GRAVITY])
    acc += noise * rng.standard_normal(3)
    return ForceSample(0.1, acc, gamma, tau + noise * rng.standard_normal(3), np.ones(3, bool), compression,
                       np.array([0.0, -0.3, -0.4]), np.full(3, 0.01), 0.2, 0.01)


@pytest.mark.parametrize("mu", [0.25, 0.39, 0.7, 1.1])
def test_samples_that_obey_the_relations_give_back_their_friction(mu):
    rng = np.random.default_rng(3)
    fit = FrictionEstimator(ROBOT, LINO)
    for _ in range(20):
        assert fit.update(synthetic(rng, mu, noise=0.05))
    e = fit.estimate()
    assert e.mu_t == pytest.approx(mu, abs=0.02) and e.samples == 20   # noise 0.05 m/s^2 and N m per sample
    assert 0.0 < e.sigma < 0.02 and e.confident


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
    online.fit.update = lambda s: seen.append(s.leg_torque) or False
    phases = [Phase.POSE_II, Phase.THRUST_I, Phase.THRUST_I, Phase.THRUST_I, Phase.THRUST_II, Phase.THRUST_II]
    for k, phase in enumerate(phases):
        online.record(_measurement(0.002 * k), phase, np.full(6, -1.0 - k))
    # samples 3, 4, 5 measured the commands of samples 1, 2, 3 (Thrust I); sample 2 that of the Pose II one
    assert len(seen) == 3 and ACTUATION_DELAY == 2
    assert [round(float(tau[1]), 6) for tau in seen] == [-4.0, -6.0, -8.0]   # two motors of -2, -3, -4 N m


def test_the_closed_loop_fit_on_linoleum_reads_the_plant_s_friction_and_the_flip_still_succeeds():
    log = run_flip(ROBOT, LINO, load_sim_params(None), seed=1, thrust_config=MaxThrustConfig(estimate_friction=True))
    assert log.success and log.mu_t_samples >= 10
    assert log.mu_t_estimate == pytest.approx(LINO.mu_t, abs=0.05)   # measured 0.36-0.40 over seeds 1-20


def test_flip_trial_estimate_friction_reports_the_fit_from_the_graph(tmp_path):
    """The installed flip_trial, one process: FlipState carries the fit, the JSON its end value."""
    out = subprocess.run([executable("flip_trial"), "--estimate-friction", "--single-process", "--no-report",
                          "--json", "--bag", str(tmp_path / "bag")], capture_output=True, text=True,
                         timeout=TrialOptions().wall_timeout + 60.0)   # past the trial's own bound: its message
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["mu_t_estimate"] == pytest.approx(LINO.mu_t, abs=0.05)
    assert 0.0 < summary["mu_t_sigma"] < 0.1
    states = load_trial(tmp_path / "bag", keys=("rhex/flip_state",)).series["rhex/flip_state"]
    fitted = np.isfinite(np.asarray(states["mu_t_estimate"], dtype=float))
    assert fitted.any() and not fitted.all()        # nan until Thrust I's first samples
    assert np.all(np.asarray(states["mu_t"], dtype=float) == LINO.mu_t)   # never confident: the file's value
