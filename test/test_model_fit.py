"""flip_model_fit: the paper's Fig. 8 procedure (thrust-phase pitch-rate prediction against mu_t) on
recorded simulated trials: linoleum (plant and controller mu_t 0.39) and a plant whose toe friction is
overridden to 0.5 while the controller keeps 0.39."""
import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from rhex_flip.model.params import config_dir, load_robot, load_surface
from rhex_flip.trial import model_fit as mf
from rhex_flip.trial import model_fit_report
from rhex_flip.trial.runner import TrialOptions, run_trial

# The sim's plant reproduces the paper's procedure only over the tail-down part of the thrust and with the
# motors' rotor inertia taken off the logged torques (measured: see test_default_procedure_...).
TRACKING = ["--phases", "THRUST_I", "--rotor-inertia"]


def sim_params_with_mu_t(path: Path, mu_t: float) -> Path:
    doc = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    doc["/**"]["ros__parameters"]["sim"]["override"] = {"surface": {"mu_t": mu_t}}
    path.write_text(yaml.safe_dump(doc))
    return path


def trial(tmp: Path, name: str, seed: int, sim_params=None) -> str:
    s = run_trial(TrialOptions(surface="linoleum", seed=seed, single_process=True, bag=str(tmp / name),
                               sim_params_file=str(sim_params) if sim_params else None))
    assert s.success and s.thrusts == 1, s.message
    return s.bag


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("model_fit")
    mu50 = sim_params_with_mu_t(tmp / "sim_mu_t_0.5.yaml", 0.5)
    return {"linoleum": [trial(tmp, "lin_s1", 1), trial(tmp, "lin_s2", 2)],
            "plant_0.5": [trial(tmp, "mu50_s1", 1, mu50)]}


def best_mu_t(capsys, argv) -> float:
    assert model_fit_report.main(argv) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("best mu_t = "))
    return float(line.split()[3])


def test_model_alpha_dd_at_the_controllers_mu_t_is_the_optimizers_logged_prediction(bags):
    """States, torques, contacts and hip angles are joined on the right stamps: at the controller's own
    surface the fit's alpha_dd equals the predicted_pitch_acceleration the optimizer logged with that torque."""
    robot, surface = load_robot(), load_surface("linoleum")
    s = mf.load_samples(bags["linoleum"][0])
    checked = 0
    for first, end, _ in mf.thrust_runs(s):
        for k in range(first, end):
            if s.fallback[k]:
                continue
            a = mf.model_alpha_dd(robot, surface, s, k)
            assert a == pytest.approx(s.logged_alpha_dd[k], rel=1e-9, abs=1e-9), k
            checked += 1
    assert checked > 150


def test_fit_recovers_the_mu_t_that_generated_the_pitch_rate(bags):
    """The procedure itself: replace each thrust phase's measured pitch rate by the model's own integral
    at mu_t = 0.457 (states and torques as logged); the fit finds exactly that mu_t with zero error."""
    robot, surface = load_robot(), load_surface("linoleum")
    grid = mf.mu_grid()
    mu_true = float(grid[10])
    s = mf.load_samples(bags["linoleum"][1])
    tau = mf.interval_torques(robot, s)
    truth = dataclasses.replace(surface, mu_t=mu_true)
    held = 0.0
    for first, end, _ in mf.thrust_runs(s):
        for k in range(first, min(end, len(s.t) - 1)):
            a = mf.model_alpha_dd(robot, truth, s, k, tau[k])
            held = held if a is None else a
            s.pitch_rate[k + 1] = s.pitch_rate[k] + held * (s.t[k + 1] - s.t[k])
    result = mf.fit([s], robot, surface, grid)
    assert result.best.mu_t == pytest.approx(mu_true)
    assert result.best.mean < 1e-9
    assert all(f.mean > 1e-3 for f in result.fits if f is not result.best)


def test_cli_writes_the_fig8_table_csv_and_figure_next_to_the_first_bag(bags, capsys):
    assert model_fit_report.main(bags["linoleum"]) == 0
    out = capsys.readouterr().out
    first = Path(bags["linoleum"][0])
    rows = list(csv.DictReader((first / "model_fit.csv").open()))
    assert [round(float(r["mu_t"]), 4) for r in rows] == [round(x, 4) for x in np.linspace(0.1, 0.6, 15)]
    assert all(r["bags"] == "2" and float(r["mu_b"]) == 0.4 for r in rows)
    means = [float(r["rms_mean"]) for r in rows]
    best = rows[int(np.argmin(means))]
    assert f"best mu_t = {float(best['mu_t']):.3f}" in out
    assert sum(1 for line in out.splitlines() if line.strip()[:1].isdigit()) == 15  # the printed table
    runs = list(csv.DictReader((first / "model_fit_runs.csv").open()))
    assert len(runs) == 15 * 4 and {r["phase"] for r in runs} == {"THRUST_I", "THRUST_II"}
    assert (first / "model_fit.png").stat().st_size > 10_000
    skipped = sum(int(r["skipped"]) for r in runs if r["mu_t"] == best["mu_t"])
    assert int(best["skipped"]) == skipped and f"{skipped} of {best['samples']} states skipped" in out


def test_fit_recovers_the_sims_mu_t_within_0_05_over_the_tail_down_thrust(bags, capsys, tmp_path):
    mu = best_mu_t(capsys, [*bags["linoleum"], "--out", str(tmp_path / "a"), *TRACKING])
    assert abs(mu - 0.39) <= 0.05


def test_fit_finds_the_plants_toe_friction_not_the_controllers(bags, capsys, tmp_path):
    """Plant mu_t 0.5 (sim override), controller still 0.39: the fit follows the plant."""
    mu = best_mu_t(capsys, [*bags["plant_0.5"], "--out", str(tmp_path / "b"), *TRACKING])
    assert abs(mu - 0.5) <= 0.05
    assert mu > best_mu_t(capsys, [*bags["linoleum"], "--out", str(tmp_path / "c"), *TRACKING])


@pytest.mark.xfail(strict=True, reason=(
    "measured: with THRUST_II included the best mu_t is the grid edge 0.6 for plant mu_t 0.25, 0.39 and "
    "0.5 alike (RMS ~1.1 rad/s, THRUST_II ~1 rad/s vs THRUST_I ~0.07): in the sim the tail leaves the "
    "ground at ~0.23 rad and the rear toes stick from the start, outside the model's tail-down configurations"))
def test_default_procedure_recovers_the_sims_mu_t_within_0_05(bags, capsys, tmp_path):
    assert abs(best_mu_t(capsys, [*bags["linoleum"], "--out", str(tmp_path / "d")]) - 0.39) <= 0.05


def copy_without(src: str, dst: Path, drop: str):
    with Reader(src) as r, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest,
                                        offered_qos_profiles=c.ext.offered_qos_profiles)
                 for c in r.connections if c.topic != drop}
        for c, t, raw in r.messages():
            if c.id in conns:
                w.write(conns[c.id], t, raw)


def test_bag_without_ground_truth_fits_the_same(bags, tmp_path):
    robot, surface = load_robot(), load_surface("linoleum")
    robot_bag = tmp_path / "robot_like"
    copy_without(bags["linoleum"][0], robot_bag, "/rhex/ground_truth")
    with Reader(robot_bag) as r:
        assert "/rhex/ground_truth" not in r.topics and "/rhex/attitude" in r.topics
    a = mf.fit([mf.load_samples(bags["linoleum"][0])], robot, surface)
    b = mf.fit([mf.load_samples(robot_bag)], robot, surface)
    assert [f.mean for f in a.fits] == [f.mean for f in b.fits]


def test_skipped_states_hold_the_last_prediction_and_are_counted(bags):
    robot, surface = load_robot(), load_surface("linoleum")
    s = mf.load_samples(bags["linoleum"][0])
    first, end, phase = mf.thrust_runs(s)[0]
    k = first + 5
    s.pair_torque[k - 1] = np.nan  # the command acting on interval k is lost (actuation delay 1)
    run = mf.predict_run(robot, surface, s, first, end, phase, mf.interval_torques(robot, s))
    assert run.skipped == 1
    j = k - first
    slope_before = (run.predicted[j] - run.predicted[j - 1]) / (s.t[k] - s.t[k - 1])
    slope_held = (run.predicted[j + 1] - run.predicted[j]) / (s.t[k + 1] - s.t[k])
    assert slope_held == pytest.approx(slope_before)


def test_cli_refuses_a_bag_without_the_suites_topics(tmp_path, capsys):
    empty = tmp_path / "empty"
    with Writer(empty, version=9, storage_plugin=StoragePlugin.MCAP):
        pass
    assert model_fit_report.main([str(empty)]) == 2
    assert "no messages on rhex/attitude" in capsys.readouterr().err
