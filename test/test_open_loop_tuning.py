"""The open-loop baseline's default sweep is what the paper's tuning rule picks (bench.open_loop_tuning)."""
from rhex_flip.bench import open_loop_tuning as olt
from rhex_flip.control.open_loop import SweepConfig
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.sim_params import load_sim_params


def cand(g, v, tail):
    return olt.Candidate(g, v, tail, 0.5, 0, 1)


def test_choose_takes_the_fastest_tail_down_sweep_then_the_stiffest_rear():
    cs = [cand(0.0, 40, 0.0), cand(0.05, 40, 0.002), cand(0.1, 40, 0.08), cand(1.0, 8, 0.001), cand(0.05, 36, 0.0)]
    assert olt.choose(cs) == cs[1]
    assert olt.choose([cand(1.0, 8, 0.05)]) is None


def test_speed_grid_stops_at_the_no_load_hip_speed():
    robot = load_robot()
    top = olt.no_load_hip_speed(robot)
    assert 40.0 < top < 45.0   # 59.21 rad/(V s) * 24 V / 33
    grid = olt.speed_grid(robot)
    assert grid[-1] <= top < grid[-1] + 4.0


def test_default_sweep_is_the_rules_choice_on_linoleum():
    """At the top speed the default rear gain keeps the tail down and the next stiffer one does not."""
    robot, surface, sp = load_robot(), load_surface("linoleum"), load_sim_params()
    d = SweepConfig()
    top = olt.speed_grid(robot)[-1]
    assert d.speed == top
    scales = olt.REAR_GAIN_SCALES
    stiffer = scales[scales.index(d.pair_gain_scale[0]) + 1]
    got, best = olt.tune(robot, surface, sp, seeds=(1,), rear_gain_scales=(d.pair_gain_scale[0], stiffer),
                         speeds=(top,))
    assert best is not None and (best.rear_gain_scale, best.speed) == (d.pair_gain_scale[0], d.speed), got
    assert got[1].tail_lift_max > olt.TAIL_LIMIT, got
    assert best.successes == 0, got    # measured after the choice: the baseline still fails
