"""The pumping bench reads each thrust's energy at middle-leg lift-off and each collision from a closed-loop log."""
import math

import numpy as np
import pytest

from rhex_flip.bench import pumping
from rhex_flip.closed_loop import run_flip
from rhex_flip.control.flip_types import Phase
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.sim_params import load_sim_params


@pytest.fixture(scope="module")
def scaled_log():
    """linoleum_scaled: the paper's multi-thrust case, which pumps here as far as its fixed point."""
    return run_flip(load_robot(), load_surface("linoleum_scaled"), load_sim_params(), seed=1,
                    flip_config=pumping.PUMPING_ONLY)


def test_every_thrust_is_read_at_its_middle_legs_lift_off(scaled_log):
    a = scaled_log.array
    per = pumping.thrust_energies(scaled_log)
    assert [t.thrust for t in per] == list(range(1, scaled_log.thrusts + 1)) and len(per) >= 2
    for t in per:
        k = int(np.flatnonzero(np.isclose(a("pitch"), t.lift_off_pitch) & np.isclose(a("energy"), t.lift_off_energy))[0])
        assert a("pair_contact")[k - 1, 1] and not a("pair_contact")[k, 1]   # the middle pair just left the ground
        assert a("thrusts")[k] == t.thrust and 0.3 < t.lift_off_pitch < t.apex
        assert t.lift_off_rate > 0.0 and t.peak_energy >= t.lift_off_energy


def test_each_collision_is_counted_once_and_takes_energy(scaled_log):
    a = scaled_log.array
    hits = pumping.collisions(scaled_log)
    starts = np.flatnonzero(np.diff((a("phase") == int(Phase.COLLISION)).astype(int)) == 1)
    assert len(hits) == len(starts) == scaled_log.thrusts - 1   # a collision before each thrust after the first
    for c in hits:
        assert c.rate_in < 0.0 and c.energy_out < c.energy_in   # falling in; the legs' springs hold the rest


def test_a_one_thrust_flip_has_no_collision():
    log = run_flip(load_robot(), load_surface("linoleum"), load_sim_params(), seed=1)
    per = pumping.thrust_energies(log)
    assert log.success and len(per) == 1 and math.isfinite(per[0].lift_off_energy)
    assert pumping.collisions(log) == []


def test_the_bench_prints_a_row_per_seed(capsys):
    assert pumping.main(["--surface", "linoleum", "--seeds", "1", "--battery", "23.5"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "linoleum, battery 23.5 V, closed loop" and out[2].startswith("1 | True | T1 ")
