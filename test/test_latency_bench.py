"""Smoke run of the 500 Hz latency benchmark (not timed: the figures depend on the machine's load)."""
import json
import subprocess
import sys


def test_latency_bench_runs_and_reports_its_figures():
    out = subprocess.run([sys.executable, "-m", "rhex_flip.bench.latency_bench", "--duration", "2", "--mode", "single",
                          "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    (r,) = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["setup"] == "1 process" and r["samples"] > 500  # ~1000 samples at 500 Hz in 2 s
    assert r["answered"] > 0.5 * r["samples"]
    assert 0.0 < r["latency_ms"]["p50"] <= r["latency_ms"]["p99"] <= r["latency_ms"]["max"]
    assert r["missed"] == r["missed_answers"] + r["late_ticks"]
    assert sum(r["cpu_percent"].values()) > 0.0
    assert "p99 <= 2 ms" in out.stdout


def test_latency_bench_refuses_a_too_short_run():
    out = subprocess.run([sys.executable, "-m", "rhex_flip.bench.latency_bench", "--duration", "0.1"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--duration" in out.stderr


def test_latency_bench_floor_runs_the_topology_with_empty_nodes():
    out = subprocess.run([sys.executable, "-m", "rhex_flip.bench.latency_bench", "--duration", "2", "--mode", "floor",
                          "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    (r,) = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["setup"].startswith("floor") and r["samples"] > 500 and r["answered"] > 0.5 * r["samples"]
    assert set(r["cpu_percent"]) >= {"attitude_estimator", "toe_stiction_detector", "thrust_optimizer", "duty_mapper"}


def test_latency_bench_composed_runs_the_sim_and_flip_controller():
    out = subprocess.run([sys.executable, "-m", "rhex_flip.bench.latency_bench", "--duration", "2", "--mode", "composed",
                          "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    (r,) = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["setup"].startswith("2 processes") and r["answered"] > 0.5 * r["samples"] > 250
    assert {"rhex_sim", "flip_controller"} <= set(r["cpu_percent"])
