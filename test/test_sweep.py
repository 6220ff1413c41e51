"""flip_sweep: seeded trials per scenario in parallel worker processes (one ROS domain each), summarised
like the paper's Table IV in Markdown and CSV."""
import csv
import io
import json
import statistics
from collections import Counter

import pytest

from rhex_flip.trial import sweep, sweep_table
from rhex_flip.trial.sweep_scenarios import Scenario


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    rc = sweep.main(["--seeds", "2", "--scenarios", "linoleum,linoleum:open_loop", "--jobs", "2",
                     "--out", str(out)])
    return rc, out


def records(out):
    return [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]


def test_two_seeds_two_scenarios_give_one_row_each_in_markdown_and_csv(swept):
    rc, out = swept
    assert rc == 0
    md = (out / "sweep.md").read_text().splitlines()
    table = [line for line in md if line.startswith("|")]
    assert len(table) == 2 + 2  # header, rule, one row per scenario
    assert table[2].startswith("| linoleum |") and table[3].startswith("| linoleum:open_loop |")
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["scenario"] for r in rows] == ["linoleum", "linoleum:open_loop"]
    assert all(r["trials"] == "2" and r["errors"] == "0" for r in rows)
    assert rows[0]["paper_success"] == "100 %" and rows[1]["paper_note"] == "max pitch ~0.75 rad"


def test_table_values_are_those_of_the_per_trial_json(swept):
    _, out = swept
    recs = records(out)
    assert sorted((r["scenario"], r["seed"]) for r in recs) == [
        ("linoleum", 1), ("linoleum", 2), ("linoleum:open_loop", 1), ("linoleum:open_loop", 2)]
    for row in csv.DictReader((out / "sweep.csv").open()):
        mine = [r for r in recs if r["scenario"] == row["scenario"]]
        flipped = [r for r in mine if r["success"]]
        assert int(row["successes"]) == len(flipped)
        assert float(row["success_rate"]) == pytest.approx(len(flipped) / len(mine))
        pitch = [r["max_pitch"] for r in mine]
        assert float(row["max_pitch_mean"]) == pytest.approx(statistics.fmean(pitch), rel=1e-5)
        assert float(row["max_pitch_std"]) == pytest.approx(statistics.pstdev(pitch), rel=1e-4, abs=1e-6)
        tails = [r["tail_lift_max"] for r in mine]
        assert float(row["tail_lift_max"]) == pytest.approx(max(tails), rel=1e-5)
        assert int(row["tail_down"]) == sum(t <= sweep_table.TAIL_DOWN for t in tails)
        assert all(len(r["thrust_apex"]) == r["thrusts"] for r in mine)
        assert float(row["apex_1"]) == pytest.approx(statistics.fmean(r["thrust_apex"][0] for r in mine), rel=1e-5)
        reported = [r for r in mine if r["flip_time"] is not None]  # the controller reached FLIPPED
        assert int(row["flipped_reported"]) == len(reported) >= len(flipped)
        if reported:
            mode = Counter(r["thrusts"] for r in reported).most_common(1)[0][0]
            assert int(row["thrusts_mode"]) == mode
            assert float(row["flip_time_mean"]) == pytest.approx(
                statistics.fmean(r["flip_time"] for r in reported), rel=1e-5)
        else:
            assert row["thrusts_mode"] == "" and row["flip_time_mean"] == ""


def test_each_worker_runs_on_its_own_ros_domain_and_bags_are_deleted(swept):
    _, out = swept
    recs = records(out)
    domains = {r["worker"]: r["domain_id"] for r in recs}
    assert len(domains) == 2 and len(set(domains.values())) == 2
    assert all(r["bag_deleted"] for r in recs)
    assert not (out / "bags").exists()
    assert all((out / "logs" / f"worker_{w}.log").is_file() for w in domains)


def test_summary_counts_failed_runs_apart_and_thrusts_over_reported_flips():
    recs = [
        {"scenario": "carpet", "seed": 1, "success": True, "thrusts": 1, "max_pitch": 1.4, "flip_time": 0.5,
         "tail_lift_max": 0.004, "stick_delay": 0.010, "thrust_apex": [1.4], "thrust_peak_energy": [19.0],
         "wall_time": 3.0, "error": None},
        {"scenario": "carpet", "seed": 2, "success": True, "thrusts": 3, "retried": True, "max_pitch": 1.5,
         "flip_time": 2.5,
         "tail_lift_max": 0.030, "stick_delay": -0.050, "thrust_apex": [0.7, 0.8, 1.5],
         "thrust_peak_energy": [12.0, 14.0, 19.0], "wall_time": 3.0, "error": None},
        {"scenario": "carpet", "seed": 3, "success": True, "thrusts": 1, "retried": False, "max_pitch": 1.6,
         "flip_time": 0.6,
         "tail_lift_max": 0.008, "stick_delay": 0.020, "thrust_apex": [1.6], "thrust_peak_energy": [20.0],
         "wall_time": 3.0, "error": None},
        {"scenario": "carpet", "seed": 4, "success": False, "thrusts": 5, "retried": True, "max_pitch": 0.7,
         "flip_time": None,
         "tail_lift_max": None, "stick_delay": None, "thrust_apex": [], "thrust_peak_energy": [],
         "wall_time": 3.0, "error": None},
        {"scenario": "carpet", "seed": 5, "error": "TrialError: boom", "wall_time": 1.0},
        # FLIPPED reported, but the ground truth does not lie upright at the end: not a success.
        {"scenario": "carpet", "seed": 6, "success": False, "thrusts": 1, "max_pitch": 1.45, "flip_time": 0.7,
         "tail_lift_max": 0.012, "stick_delay": 0.040, "thrust_apex": [1.45], "thrust_peak_energy": [18.0],
         "wall_time": 3.0, "error": None},
    ]
    (row,) = sweep_table.summarise(recs, [Scenario("carpet")])
    assert (row["trials"], row["errors"], row["successes"], row["flipped_reported"]) == (5, 1, 3, 4)
    assert row["success_rate"] == pytest.approx(0.6)
    assert (row["thrusts_mode"], row["thrusts_min"], row["thrusts_max"]) == (1, 1, 3)
    assert row["max_pitch_mean"] == pytest.approx(1.33)
    assert row["flip_time_mean"] == pytest.approx(4.3 / 4)
    assert (row["tail_down"], row["tail_known"]) == (2, 4) and row["tail_lift_median"] == pytest.approx(0.010)
    assert row["one_thrust_tail_down"] == 2          # seeds 1 and 3: flipped, 1 thrust, tail <= 10 mm
    # of the successes, seed 2 took the retry, seed 3 did not, seed 1's record (an older trials.jsonl) does not say
    assert (row["flipped_by_retry"], row["retry_known"]) == (1, 2)
    assert (row["stick_on_time"], row["stick_known"]) == (2, 4) and row["stick_delay_min"] == pytest.approx(-0.05)
    assert row["apex_1"] == pytest.approx((1.4 + 0.7 + 1.6 + 1.45) / 4) and row["apex_3"] == pytest.approx(1.5)
    assert row["mu_t"] == 0.7 and row["paper_success"] == "100 %"
    md = sweep_table.markdown([row], [1, 2, 3, 4, 5, 6])
    assert ("| carpet | 0.7 | 5, 1 could not run | 60 % (3/5) | 2/5 | 1/2 | 1 (1-3) | 10 (30), 2/4 <= 10 "
            "| +15 (-50..+40), 2/4 in 0-30 | 1.29 / 0.80 / 1.50 | 17.2 / 14.0 / 19.0 | 1.33 ± 0.32 "
            "| 1.075 ± 0.826 |") in md


def test_scenarios_name_a_surface_and_optionally_a_controller_and_a_plant():
    assert Scenario.parse("linoleum:open_loop") == Scenario("linoleum", "open_loop")
    assert Scenario.parse("carpet").name == "carpet"
    assert Scenario.parse("carpet:open_loop@model") == Scenario("carpet", "open_loop", "", "model")
    with pytest.raises(ValueError, match="controller"):
        Scenario.parse("carpet:magic")
    with pytest.raises(ValueError, match="plant"):
        Scenario.parse("carpet@lego")
    with pytest.raises(ValueError, match="mujoco plant only"):
        Scenario.parse("carpet@model+imu_drop_10")
    assert sweep.main(["--scenarios", "moon_dust", "--out", "/nonexistent/x"]) == 2


def test_model_plant_rows_run_in_the_closed_loop_beside_the_robots(tmp_path):
    """--plant crosses every scenario with the paper's rigid model (closed loop, no ROS)."""
    out = tmp_path / "out"
    assert sweep.main(["--seeds", "1", "--scenarios", "linoleum", "--plant", "mujoco,model", "--trial",
                       "closed-loop", "--jobs", "2", "--out", str(out)]) == 0
    recs = {r["scenario"]: r for r in records(out)}
    assert set(recs) == {"linoleum", "linoleum@model"}
    assert recs["linoleum@model"]["plant"] == "model" and recs["linoleum@model"]["trial"] == "closed-loop"
    assert all(r["success"] and r["thrusts"] == 1 for r in recs.values())
    table = [line for line in (out / "sweep.md").read_text().splitlines() if line.startswith("| linoleum")]
    assert len(table) == 2 and table[1].startswith("| linoleum@model |") and "100 %" in table[1]


def test_progress_bar_is_plain_text_with_count_and_eta():
    stream = io.StringIO()
    p = sweep.Progress(4, stream=stream, width=8)
    p.update({"scenario": "carpet", "seed": 1, "success": True, "thrusts": 1, "max_pitch": 1.4, "wall_time": 2.0})
    line = stream.getvalue()
    assert line.startswith("[##......] 1/4 elapsed 00:00 eta ") and "carpet s1: flipped, 1 thrust(s)" in line


def test_table_only_rewrites_the_same_table_from_trials_jsonl(swept, tmp_path):
    _, out = swept
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "trials.jsonl").write_text((out / "trials.jsonl").read_text())
    assert sweep.main(["--table-only", "--out", str(copy)]) == 0
    assert (copy / "sweep.csv").read_text() == (out / "sweep.csv").read_text()
    table = [line for line in (copy / "sweep.md").read_text().splitlines() if line.startswith("|")]
    assert table == [line for line in (out / "sweep.md").read_text().splitlines() if line.startswith("|")]
    assert sweep.main(["--table-only", "--out", str(tmp_path / "nothing")]) == 2


def test_an_interrupted_sweep_writes_the_table_of_the_trials_that_ended(swept, tmp_path, monkeypatch):
    """Ctrl-C: exit 130 (no traceback), and sweep.md / sweep.csv of what trials.jsonl holds; none: no table."""
    _, out = swept
    done = (out / "trials.jsonl").read_text().splitlines()[:3]

    def interrupted_after(n):
        def run_sweep(scenarios, seeds, out, *args):
            out.mkdir(parents=True)
            (out / "trials.jsonl").write_text("".join(line + "\n" for line in done[:n]))
            raise KeyboardInterrupt
        return run_sweep
    monkeypatch.setattr(sweep, "run_sweep", interrupted_after(3))
    cut = tmp_path / "cut"
    assert sweep.main(["--seeds", "2", "--scenarios", "linoleum,linoleum:open_loop", "--out", str(cut)]) == 130
    rows = list(csv.DictReader((cut / "sweep.csv").open()))
    assert sorted(r["scenario"] for r in rows) == ["linoleum", "linoleum:open_loop"]
    assert sum(int(r["trials"]) for r in rows) == 3
    monkeypatch.setattr(sweep, "run_sweep", interrupted_after(0))
    assert sweep.main(["--seeds", "2", "--out", str(tmp_path / "none")]) == 130
    assert not (tmp_path / "none" / "sweep.md").exists()


def test_param_reaches_the_cores_in_both_kinds_of_trial(tmp_path):
    """--param: the paper's acceleration detector switches before the true stick, the kinematic one after it,
    whether the parameter goes to the ROS node or to the closed loop's core."""
    delays = {}
    for kind in ("ros", "closed-loop"):
        for method in ("kinematic", "acceleration"):
            out = tmp_path / f"{kind}_{method}"
            assert sweep.main(["--seeds", "1", "--scenarios", "linoleum", "--trial", kind, "--jobs", "1",
                               "--param", f"toe_stiction_detector:stiction_method={method}",
                               "--out", str(out)]) == 0
            (rec,) = records(out)
            assert rec["params"] == [f"toe_stiction_detector:stiction_method={method}"]
            assert f"`toe_stiction_detector:stiction_method={method}`" in (out / "sweep.md").read_text()
            delays[kind, method] = rec["stick_delay"]
    for kind in ("ros", "closed-loop"):
        assert delays[kind, "acceleration"] < 0.0 <= delays[kind, "kinematic"], delays


def test_params_are_checked_before_any_trial_runs(tmp_path):
    out = str(tmp_path / "x")
    assert sweep.main(["--scenarios", "linoleum", "--param", "stick_debounce=6", "--out", out]) == 2
    assert sweep.main(["--scenarios", "linoleum", "--param", "moon:stick_debounce=6", "--out", out]) == 2
    assert sweep.main(["--scenarios", "linoleum", "--trial", "closed-loop",
                       "--param", "duty_mapper:watchdog_timeout=0.1", "--out", out]) == 2
    assert not (tmp_path / "x").exists()


def _children(pid):
    import subprocess
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _running(pid):
    """Not gone, and not a zombie awaiting its reaper."""
    from pathlib import Path
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


def _sweep_in_its_first_trials(out, *extra):
    """flip_sweep (2 workers, 20 linoleum seeds: ~100 s of trials each) a few seconds into its workers' first
    trials; (process, its children: the workers and multiprocessing's helper)."""
    import subprocess
    import time
    from rhex_flip.trial.processes import executable
    proc = subprocess.Popen([str(executable("flip_sweep")), "--jobs", "2", "--seeds", "20", "--scenarios", "linoleum",
                             "--out", str(out), *extra], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.glob("bags/*"))) < 2:   # both workers recording
        time.sleep(0.2)
    time.sleep(2.0)                                        # into their first trials (one process each)
    left = _children(proc.pid)
    assert len(left) >= 2, left
    return proc, left


def _gone_within(pids, seconds):
    """The pids still running after `seconds` (SIGKILLed then, so that a failure leaves none behind)."""
    import os
    import signal
    import time
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(_running(p) for p in pids):
        time.sleep(0.2)
    alive = [p for p in pids if _running(p)]
    for p in alive:
        os.kill(p, signal.SIGKILL)
    return alive


def test_a_killed_sweep_leaves_no_worker_sweeping_on(tmp_path):
    """SIGKILL of flip_sweep mid-run: its workers end too (they had swept on for minutes, loading the
    machine), each once it has stopped its trial (SIGTERM from the kernel at the parent's death)."""
    proc, left = _sweep_in_its_first_trials(tmp_path / "sweep")
    proc.kill()
    proc.wait()
    bound = sweep.STOP_GRACE + 10.0   # each stops in ~1-3 s; one that does not is ended by its own alarm
    alive = _gone_within(left, bound)
    assert not alive, f"{len(alive)} of {len(left)} processes still running {bound} s after the sweep was killed"


def test_a_sigterm_to_the_sweep_alone_stops_its_trials_with_their_bags_closed(tmp_path):
    """SIGTERM to flip_sweep only (a service manager, `timeout`, `kill`): exit 143 with the table of the trials
    that ended, the running trials stopped as Ctrl-C stops flip_trial, and every bag a valid one holding the
    ground truth up to the stop (SIGTERM had killed the sweep at once, its workers' bags left unclosed)."""
    import signal
    import time
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    out = tmp_path / "sweep"
    proc, left = _sweep_in_its_first_trials(out, "--keep-bags")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and sum(f.stat().st_size > 2**18 for f in out.glob("bags/*/*.mcap")) < 2:
        time.sleep(0.2)                        # both trials running: their bags' first chunks written
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=sweep.STOP_GRACE + 30)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "interrupted (SIGTERM)" in err
    assert not _gone_within(left, 5.0)
    done = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    bags = sorted((out / "bags").iterdir())
    assert len(bags) >= len(done) + 2, (bags, done)   # the two stopped trials' bags besides the ended ones'
    for bag in bags:   # metadata.yaml written (a writer that never closed leaves none) and the messages readable
        with AnyReader([Path(bag)]) as r:
            truth = [c for c in r.connections if c.topic == "/rhex/ground_truth"]
            assert sum(1 for _ in r.messages(connections=truth)) == sum(c.msgcount for c in truth) > 0, bag
    assert (out / "sweep.md").is_file() == bool(done)


def test_two_sweeps_asked_for_the_same_domain_run_side_by_side_apart(tmp_path):
    """Two flip_sweeps on one machine with the same --domain-base: each worker claims a domain no other run
    holds (trial.domains), so both trials run as one alone does. Sharing the domain, the same pair had one
    sweep's goals refused (the other graph's robot was moving) and the other's seed changed."""
    import subprocess
    from rhex_flip.trial.processes import executable
    outs = [tmp_path / name for name in ("a", "b")]
    procs = [subprocess.Popen([str(executable("flip_sweep")), "--jobs", "1", "--seeds", "1", "--scenarios", "linoleum",
                               "--domain-base", "45", "--out", str(out)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for out in outs]
    errs = [p.communicate(timeout=600)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e[-1000:] for e in errs]
    (a,), (b,) = (records(out) for out in outs)
    assert a["domain_id"] != b["domain_id"]
    same = ("max_pitch", "sim_time", "thrusts")
    assert a["success"] and [a[k] for k in same] == [b[k] for k in same]


def test_a_sweep_on_a_local_dask_cluster_gives_the_rows_of_the_local_pool(tmp_path):
    """--cluster local: each trial a task on a 2-worker LocalCluster (a ROS trial on the simulated robot and a
    closed-loop one on the model plant); the same records and rows as the local pool's, each worker on its own
    ROS domain."""
    def run(name, *extra):
        out = tmp_path / name
        assert sweep.main(["--seeds", "1", "--scenarios", "linoleum", "--plant", "mujoco,model", "--jobs", "2",
                           "--out", str(out), *extra]) == 0
        return out
    pool, cluster = run("pool"), run("cluster", "--cluster", "local")
    own = ("worker", "domain_id", "wall_time", "bag")
    by_task = [{(r["scenario"], r["seed"]): {k: v for k, v in r.items() if k not in own} for r in records(out)}
               for out in (pool, cluster)]
    assert by_task[0] == by_task[1] and len(by_task[0]) == 2
    assert len({r["domain_id"] for r in records(cluster)}) == len({r["worker"] for r in records(cluster)})

    def rows(out):
        return [{k: v for k, v in row.items() if k != "wall_time_mean"}
                for row in csv.DictReader(io.StringIO((out / "sweep.csv").read_text()))]
    assert rows(pool) == rows(cluster)
