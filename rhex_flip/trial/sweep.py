"""flip_sweep: N seeded simulated flip trials per scenario, summarised like the paper's Table IV.

A scenario is SURFACE[:CONTROLLER][@PLANT][+FAULT] (trial.sweep_scenarios);
--faults crosses every scenario with a list of fault presets, --plant with a
list of plants. Trials run in --jobs worker processes
(multiprocessing 'spawn'). A ROS trial (--trial ros, the default) runs the
five nodes in the worker's process, lockstep on sim time (run_trial,
single_process=True), each worker on its own ROS 2 domain (worker i prefers
--domain-base + i and skips any that another run on this machine holds:
trial.domains; discovery on localhost only) set before rclpy is imported. A
closed-loop trial (--trial closed-loop; always on the model plant, whose
stick the paper reads from the true toe velocity) runs the same controller
cores without ROS (rhex_flip.closed_loop.run_flip; fault presets act there
as in rhex_sim, lockstep). Either is deterministic
in its seed. Ctrl-C or SIGTERM stops the sweep: each worker stops its running
trial (its bag closed), and the table of the ended trials is written.

Writes into --out: logs/worker_<i>.log (the nodes' console output), trials.jsonl (one TrialSummary JSON object per trial, in
completion order; failed runs carry "error"), sweep.csv and sweep.md (one row
per scenario, with the paper's Table IV values beside: trial.sweep_table). Bags (~1 MB per second
of trial) are deleted once summarised unless --keep-bags. Progress goes to
stderr as plain text. Exit 0 when every trial ran, 1 when some could not run,
2 on bad arguments.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

from rhex_flip import suite
from rhex_flip.model.params import ParameterError, load_surface
from rhex_flip.trial import domains, param_overrides, random_plants
from rhex_flip.trial.sweep_scenarios import DEFAULT_SCENARIOS, FAULTS, PLANTS, Scenario
from rhex_flip.trial.sweep_table import markdown, summarise, write_csv

TRIAL_KINDS = ("ros", "closed-loop")
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STOP_GRACE = 30.0   # [s] for the workers to stop their trials and close their bags (~1-2 s each, measured)


# -- worker processes ---------------------------------------------------------------------------------
def closed_loop_trial(surface: str, controller: str, seed: int, plant: str, sim_params: str | None,
                      sim_timeout: float | None, params=(), fault: str = "") -> dict:
    """One trial of the controller cores against a plant without ROS; the record's fields as run_trial's.
    With a fault preset the attempt starts when the ROS trial's goal goes (suite.GOAL_TIME), the time the
    presets' faults strike."""
    from rhex_flip.model.params import load_robot
    from rhex_flip.closed_loop import run_flip
    from rhex_flip.sim.sim_params import load_sim_params
    from rhex_flip.trial import metrics
    robot, t0 = load_robot(), time.monotonic()
    timing = {"faults": FAULTS[fault], "rest_time": suite.GOAL_TIME} if fault else {}
    log = run_flip(robot, load_surface(surface), load_sim_params(sim_params), controller=controller, seed=seed,
                   t_max=1.0 + (sim_timeout or 12.0), plant=plant, **timing,
                   **param_overrides.closed_loop_kwargs(params))
    return {**metrics.log_figures(robot, log), "wall_time": time.monotonic() - t0}


def random_plant_file(surface: str, k: int, sim_params: str | None, bag: str) -> tuple[dict, str]:
    """Randomised plant k on top of the sweep's sim params, as a file in the sweep's plants/ folder; returns
    the draw and the file."""
    from rhex_flip.model.params import load_robot
    from rhex_flip.sim.sim_params import load_sim_params
    plant = random_plants.draw(k, load_robot(), load_surface(surface))
    path = Path(bag).parent.parent / "plants" / f"{Path(bag).name}.yaml"
    random_plants.write(random_plants.sim_params(load_sim_params(sim_params), plant), path)
    return plant, str(path)


def join_domain(preferred: int) -> int:
    """In a worker, before rclpy starts there: a ROS domain of its own on this machine (the preferred one
    unless another run holds it: trial.domains), discovery on this machine only; returns it."""
    domain_id = domains.claim(preferred)
    domains.use(domain_id)
    os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
    return domain_id


def _worker(index: int, domain_id: int, tasks, results, keep_bags: bool, sim_timeout: float | None, log: str,
            sim_params: str | None = None, params=()):
    """Worker process: its own ROS domain, then trials from `tasks` until None.

    The nodes' console output goes to the worker's log file, not over the progress bar.
    """
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = os.fdopen(1, "w", buffering=1)
    sys.stderr = os.fdopen(2, "w", buffering=1)
    domain_id = join_domain(domain_id)
    from rhex_flip.trial.processes import end_with_parent
    end_with_parent()   # a killed flip_sweep leaves no worker sweeping on: SIGTERM, a stop as below
    stopping = threading.Event()

    def stop(signum, frame):
        """Stop the running trial as flip_trial does (its bag closed), then take no more; a worker still
        there STOP_GRACE later ends by SIGALRM (the parent, killed, may not be there to end it)."""
        if not stopping.is_set():
            signal.alarm(int(STOP_GRACE))
        stopping.set()
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, stop)
    while (task := tasks.get()) is not None and not stopping.is_set():
        record = run_task(task, index, domain_id, keep_bags, sim_timeout, sim_params, params, stopping.is_set)
        if stopping.is_set():
            print(f"flip_sweep worker {index}: stopped during {record['scenario']} s{record['seed']}: "
                  f"not recorded", file=sys.stderr)
            break
        results.put(record)


def run_task(task: tuple, worker: int, domain_id: int, keep_bags: bool, sim_timeout: float | None,
             sim_params: str | None = None, params=(), stop=lambda: False) -> dict:
    """One trial of the sweep (in a worker whose ROS_DOMAIN_ID is domain_id); its record, also on failure.
    stop(): an early-stop request for a ROS trial (runner.run_trial's)."""
    from rhex_flip.trial.runner import TrialError, TrialOptions, run_trial  # after the domain is set
    surface, controller, seed, bag, fault, plant, kind, random = task
    record = {"scenario": Scenario(surface, controller, fault, plant, random).name, "surface": surface,
              "controller": controller, "plant": plant, "trial": kind, "seed": seed, "worker": worker,
              "domain_id": domain_id, "sim_params": sim_params, "fault": fault,
              "params": [p.text for p in params]}
    t0 = time.monotonic()
    try:
        trial_sim_params = sim_params
        if random:
            record["plant_draw"], trial_sim_params = random_plant_file(surface, seed, sim_params, bag)
        if kind == "closed-loop":
            record.update(closed_loop_trial(surface, controller, seed, plant, trial_sim_params, sim_timeout,
                                            params, fault))
        else:
            overrides = param_overrides.ros_overrides(params)
            if fault:
                overrides.setdefault("rhex_sim", {}).update(FAULTS[fault])
            opts = TrialOptions(surface=surface, controller=controller, seed=seed, bag=bag, single_process=True,
                                sim_params_file=trial_sim_params, overrides=overrides)
            if sim_timeout:
                opts.sim_timeout = sim_timeout
            record.update(run_trial(opts, stop=stop).as_dict())
        record["error"] = None
    except (TrialError, Exception) as exc:  # one bad trial must not end the sweep
        record.update(error=f"{type(exc).__name__}: {exc}", wall_time=time.monotonic() - t0)
    if not keep_bags:
        shutil.rmtree(bag, ignore_errors=True)
        record["bag_deleted"] = True
    return record


class Progress:
    """A plain-text progress bar on stderr (redrawn in place on a terminal, one line per trial otherwise)."""

    def __init__(self, total: int, stream=sys.stderr, width: int = 30):
        self.total, self.done, self.stream, self.width = total, 0, stream, width
        self.t0 = time.monotonic()
        self.tty = hasattr(stream, "isatty") and stream.isatty()

    def line(self, last: str = "") -> str:
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.width))
        elapsed = time.monotonic() - self.t0
        eta = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        eta_text = "--:--" if math.isnan(eta) else _mmss(eta)
        return (f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} "
                f"elapsed {_mmss(elapsed)} eta {eta_text}  {last}")

    def update(self, record: dict):
        self.done += 1
        text = self.line(_outcome(record))
        if self.tty:
            self.stream.write("\r\033[K" + text + ("\n" if self.done == self.total else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


def _mmss(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m:02d}:{s:02d}"


def _outcome(r: dict) -> str:
    head = f"{r['scenario']} s{r['seed']}: "
    if r.get("error"):
        return head + "ERROR " + r["error"].splitlines()[0][:80]
    tail = r.get("tail_lift_max")
    lift = "" if tail is None else f", tail up {1000 * tail:.0f} mm"
    if r["success"]:   # its max pitch is the truth's as FLIPPED came, ~the threshold: the flip time says more
        flip = "" if r.get("flip_time") is None else f" in {r['flip_time']:.2f} s"
        return head + f"flipped, {r['thrusts']} thrust(s){flip}{lift}, {r['wall_time']:.1f} s"
    return head + f"no flip, {r['thrusts']} thrust(s), max pitch {r['max_pitch']:.2f} rad{lift}, {r['wall_time']:.1f} s"


def run_sweep(scenarios: list[Scenario], seeds: list[int], out: Path, jobs: int = 2, domain_base: int | None = None,
              keep_bags: bool = False, sim_timeout: float | None = None, progress: Progress | None = None,
              sim_params: str | None = None, trial: str = "ros", params=(), random_seeds=(),
              cluster: str | None = None) -> list[dict]:
    """Run every (scenario, seed) trial in `jobs` spawned worker processes or, with cluster (an address, or
    "local" for a LocalCluster of `jobs` workers), as tasks on a Dask cluster; returns the per-trial records.

    random_seeds: the seeds (= plant draws) of ~random scenarios, if not `seeds`.
    trial: "ros" or "closed-loop"; model-plant scenarios always run closed-loop. params: ParamOverrides
    set in every trial."""
    out.mkdir(parents=True, exist_ok=True)
    bags = out / "bags"
    tasks = [(sc.surface, sc.controller, seed, str(bags / f"{_file_name(sc.name)}_s{seed}"), sc.fault, sc.plant,
              "closed-loop" if sc.plant == "model" else trial, sc.random)
             for sc in scenarios for seed in (random_seeds if sc.random and random_seeds else seeds)]
    for task in tasks:
        if Path(bag := task[3]).exists():
            raise FileExistsError(f"{bag} exists already: choose another --out")
    jobs = max(1, min(jobs, len(tasks)))
    if domain_base is None:
        domain_base = 1 + os.getpid() % (101 - jobs)
    records = []
    with (out / "trials.jsonl").open("w") as log:
        def collect(r: dict):
            records.append(r)
            log.write(json.dumps(r) + "\n")
            log.flush()
            if progress:
                progress.update(r)
        trial_args = (keep_bags, sim_timeout, sim_params, tuple(params))
        if cluster:
            from rhex_flip.trial import sweep_cluster
            sweep_cluster.run(tasks, cluster, jobs, domain_base, trial_args, collect)
        else:
            _run_pool(tasks, out / "logs", jobs, domain_base, trial_args, collect)
    if not keep_bags and bags.is_dir() and not any(bags.iterdir()):
        bags.rmdir()
    return records


def _run_pool(tasks, logs: Path, jobs: int, domain_base: int, trial_args: tuple, collect) -> None:
    """The local worker pool: `jobs` spawned processes, worker i on ROS domain domain_base + i."""
    ctx = mp.get_context("spawn")
    task_q, result_q = ctx.Queue(), ctx.Queue()
    for t in tasks:
        task_q.put(t)
    for _ in range(jobs):
        task_q.put(None)
    logs.mkdir(exist_ok=True)
    keep_bags, sim_timeout, sim_params, params = trial_args
    workers = [ctx.Process(target=_worker, args=(i, domain_base + i, task_q, result_q, keep_bags, sim_timeout,
                                                 str(logs / f"worker_{i}.log"), sim_params, params),
                           name=f"flip_sweep_worker_{i}", daemon=True) for i in range(jobs)]
    for w in workers:
        w.start()
    done = 0
    try:
        while done < len(tasks):
            try:
                r = result_q.get(timeout=5.0)
            except Exception:  # queue.Empty: check that the workers are still there
                if not any(w.is_alive() for w in workers) and result_q.empty():
                    raise RuntimeError(f"all workers exited after {done} of {len(tasks)} trials")
                continue
            done += 1
            collect(r)
    except BaseException:   # interrupted: each worker stops its trial and closes its bag, however we were told
        for w in workers:
            if w.is_alive():
                os.kill(w.pid, signal.SIGTERM)
        _join(workers, STOP_GRACE)
        raise
    _join(workers, 10.0)


def _join(workers, timeout: float) -> None:
    """Wait up to `timeout` [s] for all workers, then end those left (SIGTERM, then SIGKILL)."""
    deadline = time.monotonic() + timeout
    for w in workers:
        w.join(timeout=max(deadline - time.monotonic(), 0.0))
    for w in workers:
        if w.is_alive():
            w.terminate()
            w.join(timeout=5.0)
        if w.is_alive():
            w.kill()
            w.join()


def _randomised(name: str) -> str:
    """SURFACE[:C][@P][+F] -> the same with ~random before the fault."""
    head, plus, fault = name.partition("+")
    return f"{head}~random{plus}{fault}"


def _file_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)


# -- the command line ----------------------------------------------------------------------------------
def parse_seeds(args) -> list[int]:
    if args.seed_list:
        return [int(x) for x in args.seed_list.split(",") if x.strip()]
    return list(range(args.first_seed, args.first_seed + args.seeds))


def parse_args(argv):
    p = argparse.ArgumentParser(prog="flip_sweep", description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=10, help="trials (seeds) per scenario (default 10)")
    p.add_argument("--first-seed", type=int, default=1, help="first seed (default 1)")
    p.add_argument("--seed-list", help="explicit comma-separated seeds (instead of --seeds/--first-seed)")
    p.add_argument("--scenarios", default=",".join(DEFAULT_SCENARIOS),
                   help="comma-separated SURFACE[:CONTROLLER][@PLANT] (default: the 6 Table IV surfaces, "
                        "linoleum_scaled and linoleum:open_loop)")
    p.add_argument("--plant", default="mujoco", help="comma-separated plants crossed with every scenario: "
                                                     f"{', '.join(PLANTS)} (the paper's rigid model; default mujoco)")
    p.add_argument("--trial", choices=TRIAL_KINDS, default="ros",
                   help="ros: the node graph, lockstep (default); closed-loop: the same cores without ROS "
                        "(model-plant scenarios always)")
    p.add_argument("--faults", default="", help="comma-separated fault presets (" + ", ".join(FAULTS).replace("%", "%%") + "; 'none' "
                                               "for no fault) crossed with every scenario (default: no fault)")
    p.add_argument("--randomize", type=int, default=0, metavar="N",
                   help="beside each scenario, the same on N randomised plants (seeds 1..N = plant draws 1..N: "
                        "mass +-10 %%, pitch inertia +-15 %%, leg stiffness +-30 %%, motor resistance +-20 %%, "
                        "battery EMF 21-24.5 V, mu_t +-30 %%; the controller nominal), rows SCENARIO~random")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2; with --cluster local: its "
                                                       "workers)")
    p.add_argument("--cluster", metavar="ADDRESS",
                   help="run each trial as a task on a Dask distributed cluster: a scheduler address "
                        "(tcp://host:8786; workers with one thread each) or 'local' (a LocalCluster of --jobs "
                        "workers); each worker on its own ROS domain. Default: the local worker pool")
    p.add_argument("--out", help="output folder (default trials/sweep_<time>)")
    p.add_argument("--domain-base", type=int, help="ROS_DOMAIN_ID worker 0 prefers; worker i base + i, or the "
                                                   "next one no other run on this machine holds (default "
                                                   "derived from the process id)")
    bags = p.add_mutually_exclusive_group()
    bags.add_argument("--no-bags", dest="keep_bags", action="store_false",
                      help="delete each bag once summarised (the default)")
    bags.add_argument("--keep-bags", dest="keep_bags", action="store_true", help="keep every trial's bag")
    p.set_defaults(keep_bags=False)
    p.add_argument("--sim-params", help="sim-only YAML for every trial (format of config/sim.yaml, optional "
                                        "override: for model-mismatch studies)")
    p.add_argument("--param", action="append", default=[], metavar="NODE:NAME=VALUE",
                   help="a node parameter for every trial (repeatable), e.g. toe_stiction_detector:stick_debounce=6; "
                        "closed-loop trials take those with a core counterpart (trial.param_overrides)")
    p.add_argument("--table-only", action="store_true",
                   help="run nothing: rewrite sweep.md and sweep.csv of --out from its trials.jsonl")
    p.add_argument("--sim-timeout", type=float, help="[s] sim time after the goal before a trial gives up "
                                                     "(default: the runner's)")
    return p.parse_args(argv)


def table_only(out: Path | None, scenarios: list[Scenario]) -> int:
    """sweep.md / sweep.csv again from out/trials.jsonl (e.g. after an interrupted sweep)."""
    log = out / "trials.jsonl" if out else None
    if log is None or not log.is_file():
        print(f"flip_sweep: --table-only needs --out DIR with a trials.jsonl (got {out})", file=sys.stderr)
        return 2
    records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    present = {r["scenario"] for r in records}
    order = [sc for sc in scenarios if sc.name in present]
    order += [Scenario.parse(name) for name in sorted(present - {sc.name for sc in order})]
    seeds = sorted({r["seed"] for r in records})
    rows = summarise(records, order)
    write_csv(rows, out / "sweep.csv")
    text = markdown(rows, seeds, sim_params=next((r["sim_params"] for r in records if r.get("sim_params")), None),
                    params=next((r["params"] for r in records if r.get("params")), ()))
    (out / "sweep.md").write_text(text)
    print(text)
    return 0


def _interrupted(out: Path, scenarios: list[Scenario], total: int, signum: int) -> int:
    """Ctrl-C or SIGTERM: the trials that ended are in trials.jsonl; their table is written as --table-only
    would. Exit code 128 + the signal's number, as a shell reports it."""
    log = out / "trials.jsonl"
    done = sum(1 for line in log.read_text().splitlines() if line.strip()) if log.is_file() else 0
    print(f"\nflip_sweep: interrupted ({signal.Signals(signum).name}) after {done} of {total} trials ({log})",
          file=sys.stderr)
    if done:
        table_only(out, scenarios)
    return 128 + signum


def _on_sigterm(signum, frame):
    raise KeyboardInterrupt(signum)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        scenarios = [Scenario.parse(s) for s in args.scenarios.split(",") if s.strip()]
        plants = [q.strip() for q in args.plant.split(",") if q.strip()]
        scenarios = [Scenario.parse(sc.name.replace("+", f"@{q}+", 1) if sc.fault else f"{sc.name}@{q}")
                     if q != "mujoco" and sc.plant == "mujoco" else sc for q in plants for sc in scenarios]
        if args.faults:
            faults = [f.strip() for f in args.faults.split(",") if f.strip()]
            scenarios = [Scenario.parse(f"{sc.name}+{f}" if f != "none" else sc.name)
                         for sc in scenarios for f in faults]
        if args.randomize < 0:
            raise ValueError("--randomize must be >= 0")
        if args.randomize:
            scenarios = [x for sc in scenarios for x in (sc, Scenario.parse(_randomised(sc.name)))]
        seeds = parse_seeds(args)
        params = [param_overrides.ParamOverride.parse(t) for t in args.param]
        if args.trial == "closed-loop" or any(sc.plant == "model" for sc in scenarios):
            param_overrides.check_closed_loop(params)
    except (ValueError, ParameterError) as exc:
        print(f"flip_sweep: {exc}", file=sys.stderr)
        return 2
    if not scenarios or not seeds or args.jobs < 1:
        print("flip_sweep: need at least one scenario, one seed and --jobs >= 1", file=sys.stderr)
        return 2
    if args.domain_base is not None and not 0 <= args.domain_base <= 101 - args.jobs:
        print(f"flip_sweep: --domain-base must be in [0, {101 - args.jobs}] for {args.jobs} job(s)", file=sys.stderr)
        return 2
    if args.table_only:
        return table_only(Path(args.out) if args.out else None, scenarios)
    out = Path(args.out) if args.out else Path("trials") / time.strftime("sweep_%Y%m%d_%H%M%S")
    random_seeds = list(range(1, args.randomize + 1))
    total = sum(len(random_seeds) if sc.random and random_seeds else len(seeds) for sc in scenarios)
    print(f"flip_sweep: {len(scenarios)} scenario(s) x {len(seeds)} seed(s)"
          + (f" (random plants: {args.randomize})" if args.randomize else "") + f" = {total} trials, "
          f"{args.jobs} worker(s) -> {out}", file=sys.stderr)
    t0 = time.monotonic()
    signal.signal(signal.SIGTERM, _on_sigterm)   # as Ctrl-C: a stop, not a crash
    try:
        records = run_sweep(scenarios, seeds, out, args.jobs, args.domain_base, args.keep_bags, args.sim_timeout,
                            Progress(total), str(Path(args.sim_params).resolve()) if args.sim_params else None,
                            args.trial, params, random_seeds, args.cluster)
    except (FileExistsError, RuntimeError) as exc:
        print(f"flip_sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:
        return _interrupted(out, scenarios, total, stop.args[0] if stop.args else signal.SIGINT)
    wall = time.monotonic() - t0
    rows = summarise(records, scenarios)
    write_csv(rows, out / "sweep.csv")
    text = markdown(rows, seeds, wall, args.jobs, args.sim_params, [p.text for p in params])
    (out / "sweep.md").write_text(text)
    print(text)
    print(f"wrote {out / 'sweep.md'}, {out / 'sweep.csv'}, {out / 'trials.jsonl'}", file=sys.stderr)
    return 1 if any(r.get("error") for r in records) else 0


if __name__ == "__main__":
    raise SystemExit(main())
