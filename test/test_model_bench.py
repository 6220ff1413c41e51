"""The benchmark command runs and prints every figure (its targets are checked by running it, not here)."""
from rhex_flip.bench import model_bench


def test_bench_command_prints_every_figure(capsys):
    assert model_bench.main(["--problems", "20", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    for name in ("full cycle", "LP geometric", "LP osqp", "LP highs", "OSQP / geometric"):
        assert name in out
