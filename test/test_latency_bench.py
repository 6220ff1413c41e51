"""Smoke run of the 500 Hz latency benchmark (not timed: the figures depend on the machine's load)."""
import json
import subprocess
import sys


def bench(*args):
    out = subprocess.run([sys.executable, "-m", "rhex_flip.bench.latency_bench", "--duration", "2", *args, "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    (r,) = json.loads(out.stdout.strip().splitlines()[-1])
    return r, out.stdout


def assert_ran(r):
    """It ran and answered, whatever the load (how well is the benchmark's business, not a test's): at most
    one sample per 2 ms period (the one-process set-up published 85 in 2 s beside a loaded make test)."""
    assert 0 < r["samples"] <= 500 * r["duration"] * 1.1 + 10 and 0 < r["answered"] <= r["samples"], r
    assert r["missed"] == r["missed_answers"] + r["late_ticks"]


def test_latency_bench_runs_and_reports_its_figures():
    r, stdout = bench("--mode", "single")
    assert r["setup"] == "1 process"
    assert_ran(r)
    assert 0.0 < r["latency_ms"]["p50"] <= r["latency_ms"]["p99"] <= r["latency_ms"]["max"]
    assert sum(r["cpu_percent"].values()) > 0.0
    assert "p99 <= 2 ms" in stdout


def test_latency_bench_refuses_a_too_short_run():
    out = subprocess.run([sys.executable, "-m", "rhex_flip.bench.latency_bench", "--duration", "0.1"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--duration" in out.stderr


def test_latency_bench_floor_runs_the_topology_with_empty_nodes():
    r, _ = bench("--mode", "floor")
    assert r["setup"].startswith("floor")
    assert_ran(r)
    assert set(r["cpu_percent"]) >= {"attitude_estimator", "toe_stiction_detector", "thrust_optimizer", "duty_mapper"}


def test_latency_bench_composed_runs_the_sim_and_flip_controller():
    r, _ = bench("--mode", "composed")
    assert r["setup"].startswith("2 processes")
    assert_ran(r)
    assert {"rhex_sim", "flip_controller"} <= set(r["cpu_percent"])


def test_shell_bench_times_the_composed_nodes_without_dds():
    """The four controller nodes on one LocalBus, handed samples directly: it runs and prints both figures
    (how fast is the benchmark's business)."""
    out = subprocess.run([sys.executable, "-m", "rhex_flip.bench.shell_bench", "--samples", "50", "--blocks", "1"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = [ln for ln in out.stdout.splitlines() if "us per sample" in ln]
    assert [ln.split()[0] for ln in lines] == ["paced", "back"], out.stdout
