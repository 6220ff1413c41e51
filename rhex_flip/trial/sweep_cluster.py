"""flip_sweep --cluster: each trial a task on a Dask distributed cluster (sweeps past one machine).

Each worker gets a ROS domain of its own before the first task (domain_base
plus its index in the scheduler's sorted worker list), so two workers on one
machine never see each other's graph; trials in one worker run one at a
time (workers with one thread each: a single-process trial holds its rclpy
context for its run). A task runs sweep.run_task exactly as a pool worker
does, so the records, and the table made of them, are the same for the same
seeds whichever way they ran (only `worker` and `domain_id` differ).
"""
from __future__ import annotations

import os

MAX_DOMAIN = 101   # flip_sweep's domains are 0-101; tests use 110-229


def _join_domain(domain_id: int, index: int) -> None:
    """On a worker, before its first task: its own ROS domain (sweep.join_domain) and its index."""
    from rhex_flip.trial.sweep import join_domain
    join_domain(domain_id)
    os.environ["RHEX_SWEEP_WORKER"] = str(index)


def _task(task: tuple, trial_args: tuple) -> dict:
    from rhex_flip.trial.sweep import run_task
    return run_task(task, int(os.environ["RHEX_SWEEP_WORKER"]), int(os.environ["ROS_DOMAIN_ID"]), *trial_args)


def run(tasks: list[tuple], address: str, jobs: int, domain_base: int, trial_args: tuple, collect) -> None:
    """Submit every task to the cluster at `address` ('local': a LocalCluster of `jobs` one-thread worker
    processes); collect(record) as each finishes."""
    from dask.distributed import Client, LocalCluster, as_completed
    cluster = None
    if address == "local":
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster if cluster is not None else address)
    try:
        workers = client.scheduler_info()["workers"]
        threaded = sorted(w for w, info in workers.items() if info.get("nthreads", 1) != 1)
        if threaded:
            raise RuntimeError(f"cluster workers with more than one thread: {', '.join(threaded)} (start them "
                               f"with --nthreads 1: a trial holds its ROS context for its run)")
        if not workers or domain_base + len(workers) - 1 > MAX_DOMAIN:
            raise RuntimeError(f"{len(workers)} cluster workers from ROS domain {domain_base} on: need "
                               f"1..{MAX_DOMAIN - domain_base + 1}")
        for i, w in enumerate(sorted(workers)):
            client.run(_join_domain, domain_base + i, i, workers=[w])
        futures = [client.submit(_task, task, trial_args, pure=False) for task in tasks]
        for future in as_completed(futures):
            collect(future.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
