"""The benchmark command runs and prints every figure (its targets are checked by running it, not here)."""
from rhex_flip.bench import model_bench


def test_bench_command_prints_every_figure(capsys):
    assert model_bench.main(["--problems", "20", "--repeat", "1", "--flips", "1"]) == 0
    out = capsys.readouterr().out
    for name in ("full cycle", "LP geometric", "LP osqp", "LP highs", "OSQP / geometric", "attitude estimator",
                 "contact detector", "flip machine + policy", "duty mapper"):
        assert name in out


def test_core_cycle_times_every_sample_of_the_flip():
    """One figure per core over every sample of the run; the per-sample sum bounds each core's median."""
    from rhex_flip.closed_loop import CORE_TIMES
    cycle = model_bench.core_cycle(1)
    assert cycle.pop("n") > 500          # a flip from 0.5 s of rest is over 1 s at 500 Hz
    total = cycle.pop("sum")
    assert set(cycle) == set(CORE_TIMES)
    for median, p99 in cycle.values():
        assert 0.0 < median <= p99 and median <= total[0]
