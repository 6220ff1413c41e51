"""Where hybrid energy pumping gains and loses energy, thrust by thrust (Sec. IV-E, Fig. 2).

Pumping raises the apex only if each thrust leaves the rear legs more energy
than the last. Per thrust of a closed-loop run this prints the body's energy
(ground truth: kinetic + potential, not the leg springs') and pitch rate
where the middle legs lift off (the rear legs go on alone from there), the
apex, and each collision's energy in and out (the COLLISION phase's first
and last samples). Battery EMF and surface as asked; the controller nominal
but for its tail-free retry, which is not pumping and is switched off here.

    pumping [--surface carpet] [--battery 21.0] [--seeds 5]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from rhex_flip.closed_loop import run_flip
from rhex_flip.control.flip_machine import FlipConfig
from rhex_flip.control.flip_types import THRUST_PHASES, Phase
from rhex_flip.model.params import load_robot, load_surface
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.trial import metrics


PUMPING_ONLY = FlipConfig(tail_free_retry=False)   # the paper's state machine: no retry after pumping stops


@dataclasses.dataclass(frozen=True)
class ThrustEnergy:
    thrust: int
    lift_off_energy: float   # [J] where the middle legs leave the ground (nan: they never did)
    lift_off_rate: float     # [rad/s] pitch rate there
    lift_off_pitch: float    # [rad]
    apex: float              # [rad]
    peak_energy: float       # [J]


@dataclasses.dataclass(frozen=True)
class Collision:
    pitch: float          # [rad] at the first COLLISION sample
    energy_in: float      # [J] the sample before
    energy_out: float     # [J] the phase's last sample
    rate_in: float        # [rad/s]


def thrust_energies(log) -> list[ThrustEnergy]:
    a = log.array
    phase, thrusts, pitch, rate, energy = a("phase"), a("thrusts"), a("pitch"), a("pitch_rate"), a("energy")
    middle = a("pair_contact")[:, 1]
    out = []
    for per in metrics.thrust_summaries(phase, thrusts, pitch, energy):   # apex and peak energy per thrust
        n = per["thrust"]
        idx = np.flatnonzero((thrusts == n) & np.isin(phase, [int(p) for p in THRUST_PHASES]))
        off = [k for k in idx if k > 0 and middle[k - 1] and not middle[k]]
        at = (lambda v: float(v[off[-1]])) if off else (lambda v: float("nan"))
        out.append(ThrustEnergy(n, at(energy), at(rate), at(pitch), per["apex"], per["peak_energy"]))
    return out


def collisions(log) -> list[Collision]:
    a = log.array
    phase, pitch, rate, energy = a("phase"), a("pitch"), a("pitch_rate"), a("energy")
    hit = np.flatnonzero(phase == int(Phase.COLLISION))
    out = []
    for run in np.split(hit, np.flatnonzero(np.diff(hit) > 1) + 1) if hit.size else []:
        first, last = int(run[0]), int(run[-1])
        out.append(Collision(float(pitch[first]), float(energy[max(first - 1, 0)]), float(energy[last]),
                             float(rate[max(first - 1, 0)])))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="pumping", description=__doc__.split("\n\n")[0])
    p.add_argument("--surface", default="carpet")
    p.add_argument("--battery", type=float, default=None, help="battery EMF [V] (default: config/sim.yaml's)")
    p.add_argument("--seeds", type=int, default=5)
    args = p.parse_args(argv)
    robot, surface, sim_params = load_robot(), load_surface(args.surface), load_sim_params()
    if args.battery is not None:
        sim_params = dataclasses.replace(sim_params, battery_voltage=args.battery)
    print(f"{args.surface}, battery {sim_params.battery_voltage:g} V, closed loop")
    print("seed | flipped | per thrust: energy [J] and pitch rate [rad/s] at middle-leg lift-off (pitch), apex "
          "[rad] | collisions: pitch, energy in -> out [J]")
    for seed in range(1, args.seeds + 1):
        log = run_flip(robot, surface, sim_params, seed=seed, flip_config=PUMPING_ONLY)
        per = "; ".join(f"T{t.thrust} {t.lift_off_energy:.1f} J {t.lift_off_rate:.2f} rad/s ({t.lift_off_pitch:.2f}),"
                        f" apex {t.apex:.3f}" for t in thrust_energies(log))
        hits = "; ".join(f"{c.pitch:.2f} rad {c.energy_in:.1f} -> {c.energy_out:.1f}" for c in collisions(log))
        print(f"{seed} | {log.success} | {per} | {hits or '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
