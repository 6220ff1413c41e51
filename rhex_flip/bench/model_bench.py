"""Per-call cost of the controller's core: the thrust policy's cycle as the node runs it, and the LP by each solver.

Run: ``python -m rhex_flip.bench.model_bench [--problems N] [--repeat K] [--seed S]``.
On one set of random operating-region states (rhex_flip.bench.operating_region,
half with sliding toes, half with the rear toe stuck; some have no allowed
torque) it prints median and p99 microseconds per call of MaxThrust.thrust
(the contact model, T(q) with both tail rows, and the LP: what
thrust_optimizer runs each cycle), and of solve() by "geometric", "osqp" and
"highs" on the same LPs, and the OSQP/geometric speed ratio. Targets:
geometric median <= 30 us and >= 20x faster than OSQP; full cycle median
<= 150 us, p99 <= 400 us. A third column, the p99 of each problem's fastest
of its repeated calls, separates the computation from preemption by other
processes on a shared machine.

Then, per sample of closed-loop flips (rhex_flip.closed_loop, ``--flips``
seeds), each controller core as the nodes call it: attitude estimator,
contact detector, flip machine with its policy, duty mapper; their sum is
the compute a 2 ms period must hold besides the ROS messages.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from rhex_flip.closed_loop import CORE_TIMES, run_flip
from rhex_flip.control.flip_machine import Phase
from rhex_flip.control.max_thrust import MaxThrust, MaxThrustConfig, contact_model
from rhex_flip.model.dynamics import Contact
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.model.thrust_lp import METHODS, solve
from rhex_flip.sim.sim_params import load_sim_params

from .operating_region import random_state


def _times(fn, args_list, repeat: int) -> np.ndarray:
    """Seconds per call, shape (problems, repeat): each argument set called ``repeat`` times."""
    out = np.empty((len(args_list), repeat))
    clock = time.perf_counter
    for i, args in enumerate(args_list):
        for k in range(repeat):
            t0 = clock()
            fn(*args)
            out[i, k] = clock() - t0
    return out


def run(problems: int = 1000, repeat: int = 5, seed: int = 0, surface: str = "linoleum") -> dict:
    """Benchmark figures: {name: (median_us, p99_us, p99_us of per-problem best)} plus 'osqp/geometric'."""
    robot, surf = load_robot(), load_surface(surface)
    policy = MaxThrust(robot, surf)
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(problems):
        st = random_state(robot, rng, Contact.SLIDING if i % 2 == 0 else Contact.STUCK_REAR)
        cases.append((st.measurement(), st.in_contact, Phase.THRUST_I))
    answers = [policy.thrust(*c) for c in cases]
    lps = [(p,) for m, active, _ in cases
           if not isinstance(p := policy.problem(m, active, contact_model(m, active)), str)]
    for args in cases[:50]:  # warm caches and lazy imports before timing
        policy.thrust(*args)
    figures = {"full cycle": _times(policy.thrust, cases, repeat)}
    for method in METHODS:
        solve(lps[0][0], method)
        figures[f"LP {method}"] = _times(lambda pr, m=method: solve(pr, m), lps, repeat if method == "geometric" else 2)
    # (median, p99) over all calls, and p99 of each problem's fastest call: the latter drops the calls
    # that another process on the machine preempted, the former keeps them
    stats = {k: (float(np.median(t)) * 1e6, float(np.percentile(t, 99)) * 1e6,
                 float(np.percentile(t.min(axis=1), 99)) * 1e6) for k, t in figures.items()}
    stats["osqp/geometric"] = stats["LP osqp"][0] / stats["LP geometric"][0]
    stats["n"] = (len(cases), len(lps), sum(a.ok for a in answers))
    return stats


def core_cycle(flips: int = 3, surface: str = "linoleum", estimate_friction: bool = False) -> dict:
    """{core: (median_us, p99_us)} per sample over closed-loop flips (seeds 1..flips), plus 'sum' per sample."""
    robot, surf, sim = load_robot(), load_surface(surface), load_sim_params()
    config = MaxThrustConfig(estimate_friction=estimate_friction)
    times = np.concatenate([run_flip(robot, surf, sim, seed=k, t_max=6.0, thrust_config=config).array("core_time")
                            for k in range(1, flips + 1)])
    out = {name: (float(np.median(t)) * 1e6, float(np.percentile(t, 99)) * 1e6) for name, t in zip(CORE_TIMES, times.T)}
    total = times.sum(axis=1)
    out["sum"] = (float(np.median(total)) * 1e6, float(np.percentile(total, 99)) * 1e6)
    out["n"] = len(times)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--surface", default="linoleum")
    ap.add_argument("--flips", type=int, default=3, help="closed-loop flips for the per-sample table (0: none)")
    ap.add_argument("--estimate-friction", action="store_true",
                    help="the per-sample table with the online friction fit on (thrust_optimizer estimate_friction)")
    a = ap.parse_args(argv)
    stats = run(a.problems, a.repeat, a.seed, a.surface)
    n_states, n_lps, n_ok = stats.pop("n")
    ratio = stats.pop("osqp/geometric")
    print(f"{n_states} operating-region states, {n_lps} LPs ({n_ok} with an allowed torque)")
    print(f"{'':18s} {'median us':>10s} {'p99 us':>10s} {'p99 best-of-repeats us':>23s}")
    for name, (med, p99, p99_best) in stats.items():
        print(f"{name:18s} {med:10.1f} {p99:10.1f} {p99_best:23.1f}")
    print(f"OSQP / geometric median ratio: {ratio:.1f}x")
    if a.flips:
        cycle = core_cycle(a.flips, a.surface, a.estimate_friction)
        fit = ", the friction fit on" if a.estimate_friction else ""
        print(f"\ncontroller cores per sample, {cycle.pop('n')} samples of {a.flips} closed-loop flips{fit}")
        print(f"{'':22s} {'median us':>10s} {'p99 us':>10s}")
        for name, (med, p99) in cycle.items():
            print(f"{name:22s} {med:10.1f} {p99:10.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
