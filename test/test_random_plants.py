"""Randomised plants for unknown-plant sweeps (trial.random_plants, flip_sweep --randomize)."""
import json
import subprocess

import pytest

from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.sim.simulator import Simulator
from rhex_flip.trial import random_plants as rp
from rhex_flip.trial.processes import executable

R, S = load_robot(), load_surface("carpet")


def test_a_draw_is_seeded_within_its_ranges_and_each_k_is_another_plant():
    draws = [rp.draw(k, R, S) for k in range(1, 41)]
    assert rp.draw(7, R, S) == draws[6]
    for key, (lo, hi) in rp.PLANT_RANGES.items():
        part, name = key.split(".")
        nominal = getattr(R if part == "robot" else S, name)
        factors = [d[part][name] / nominal for d in draws]
        assert lo <= min(factors) and max(factors) <= hi
        assert max(factors) - min(factors) > 0.6 * (hi - lo)        # 40 draws span most of the range
    emf = [d["battery_voltage"] for d in draws]
    assert rp.EMF_RANGE[0] <= min(emf) and max(emf) <= rp.EMF_RANGE[1]


def test_the_plant_file_gives_the_simulator_the_drawn_plant_and_the_controller_nothing(tmp_path):
    plant = rp.draw(3, R, S)
    path = rp.write(rp.sim_params(load_sim_params(), plant), tmp_path / "p3.yaml")
    sp = load_sim_params(path)
    sim = Simulator(R, sp, S, seed=1)
    for name, value in plant["robot"].items():
        assert getattr(sim.plant_robot, name) == pytest.approx(value)
    assert sim.plant_surface.mu_t == pytest.approx(plant["surface"]["mu_t"])
    assert sp.battery_voltage == pytest.approx(plant["battery_voltage"])
    assert load_robot() == R and load_surface("carpet") == S     # the controller's files untouched


def test_a_randomized_sweep_runs_the_nominal_and_the_random_rows(tmp_path):
    out = tmp_path / "sweep"
    proc = subprocess.run([str(executable("flip_sweep")), "--trial", "closed-loop", "--scenarios", "linoleum",
                           "--seeds", "1", "--randomize", "2", "--out", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    records = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert sorted((r["scenario"], r["seed"]) for r in records) == [("linoleum", 1), ("linoleum~random", 1),
                                                                   ("linoleum~random", 2)]
    for r in records:
        assert r["error"] is None
        if r["scenario"] == "linoleum~random":
            assert r["plant_draw"] == rp.draw(r["seed"], R, load_surface("linoleum"))
            assert (out / "plants" / f"linoleum_random_s{r['seed']}.yaml").is_file()
    table = (out / "sweep.md").read_text()
    assert "| linoleum~random | 0.39 | 2 |" in table and "randomised plant k" in table
