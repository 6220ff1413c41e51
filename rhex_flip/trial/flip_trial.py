"""flip_trial: one recorded, simulated self-righting trial, from the installed executables.

Brings up rhex_sim and the four controller nodes (--layout: a process per
node by default; in real time rhex_sim + flip_controller, the robot's set-up,
under SCHED_FIFO where allowed), records every topic of the suite to
a rosbag2 bag (MCAP), sends the SelfRight goal, shows the phases as they
come, writes the report figures and the animation into the bag's folder and
prints a summary.
Exit 0 when the trial ran, whatever its outcome; 2 when it could not run.
Ctrl-C stops early and still leaves a valid bag.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys

from rhex_flip.model.params import ParameterError, surface_path
from rhex_flip.nodes.scheduling import fifo_allowed
from rhex_flip.trial import domains
from rhex_flip.trial.report import write_report
from rhex_flip.trial.runner import TrialError, TrialOptions, run_trial


LAYOUTS = ("per-node", "composed", "single")
# Real-time trials on this project's 2-core machines flipped 10/10 as rhex_sim + flip_controller under
# SCHED_FIFO 50, and 2/5 without it (README, "Latency"); lockstep needs neither.
REALTIME_PRIORITY = 50


def parse_args(argv):
    p = argparse.ArgumentParser(prog="flip_trial", description=__doc__.split("\n")[0])
    p.add_argument("--surface", default="linoleum", help="a file of config/surfaces (default linoleum)")
    p.add_argument("--controller", default="model_based", choices=("model_based", "open_loop"))
    p.add_argument("--seed", type=int, default=1, help="seed of the simulator's noise (default 1)")
    p.add_argument("--sim-params", help="sim-only YAML (section sim:, optional override:) for model-mismatch studies")
    p.add_argument("--bag", help="bag folder to create (default trials/<surface>_<controller>_s<seed>_<time>)")
    p.add_argument("--realtime", action="store_true", help="step on the wall clock (default: lockstep on sim time)")
    p.add_argument("--layout", choices=LAYOUTS,
                   help="how the five nodes run: per-node (a process each), composed (rhex_sim and "
                        "flip_controller, the four controller nodes in one process: the robot's set-up) or single "
                        "(all in this process); default per-node in lockstep, composed in real time")
    p.add_argument("--single-process", action="store_true", help="the same as --layout single")
    p.add_argument("--realtime-priority", type=int, choices=range(0, 100), metavar="N",
                   help="SCHED_FIFO priority 1-99 of the node processes (their realtime_priority; in one "
                        f"process: of this process); 0: the default scheduler; default {REALTIME_PRIORITY} in "
                        "real time, 0 in lockstep")
    p.add_argument("--autonomous", action="store_true",
                   help="send no goal: thrust_optimizer's auto_right starts the flip once the robot has lain on "
                        "its back at rest for auto_right_delay (2 s)")
    p.add_argument("--max-thrusts", type=int, default=0, help="give up after this many thrusts (0: node default)")
    p.add_argument("--estimate-friction", action="store_true",
                   help="the toe friction fitted online during Thrust I (thrust_optimizer estimate_friction): "
                        "reported as mu_t_estimate, and used by the LP once confident")
    p.add_argument("--kill", metavar="NODE@PHASE[+RESTART_DELAY]",
                   help="fail-safe study (separate processes): SIGKILL a controller node when the flip first "
                        "reaches PHASE (e.g. thrust_optimizer@THRUST_I) and, with +SECONDS, restart it that "
                        "much sim time later")
    p.add_argument("--no-report", action="store_true", help="skip the figures and the animation")
    p.add_argument("--no-animation", action="store_true", help="skip the animation (animation.gif)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object, the last line")
    p.add_argument("--domain", default="own",
                   help="ROS domain of the trial's graph: 'own' (default: a domain 1-101 no other trial or sweep on "
                        "this machine holds, discovery on this machine only, so that trials side by side and a "
                        "running graph do not talk to each other), 'ambient' (ROS_DOMAIN_ID as set, to watch with ros2 tools) or "
                        "a number 0-232")
    args = p.parse_args(argv)
    if args.single_process:
        if args.layout not in (None, "single"):
            p.error(f"--single-process contradicts --layout {args.layout}")
        args.layout = "single"
    args.layout = args.layout or ("composed" if args.realtime else "per-node")
    if args.realtime_priority is None:
        args.realtime_priority = REALTIME_PRIORITY if args.realtime else 0
    return args


def _use_domain(choice: str) -> int | None:
    """Set ROS_DOMAIN_ID (before rclpy starts; child processes inherit it); returns it, None for 'ambient'."""
    if choice == "ambient":
        return None
    if choice == "own":
        domain = domains.claim(1 + os.getpid() % len(domains.DOMAINS))
    elif choice.isdigit() and 0 <= int(choice) <= 232:
        domain = int(choice)
    else:
        raise ValueError(f"--domain {choice!r} must be 'own', 'ambient' or a number 0-232")
    domains.use(domain)
    return domain


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        surface_path(args.surface)
    except ParameterError as exc:
        print(f"flip_trial: {exc}", file=sys.stderr)
        return 2
    try:
        domain = _use_domain(args.domain)
    except ValueError as exc:
        print(f"flip_trial: {exc}", file=sys.stderr)
        return 2
    stop = {"requested": False}

    def on_sigint(signum, frame):
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True
        print("\nflip_trial: stopping (Ctrl-C again to abort at once); closing the bag", file=sys.stderr)

    if args.realtime_priority and not fifo_allowed():
        print(f"flip_trial: SCHED_FIFO {args.realtime_priority} is not allowed here (needs root or CAP_SYS_NICE): "
              f"the nodes run on the default scheduler", file=sys.stderr)
        args.realtime_priority = 0
    signal.signal(signal.SIGINT, on_sigint)
    signal.signal(signal.SIGTERM, on_sigint)
    opts = TrialOptions(surface=args.surface, controller=args.controller, seed=args.seed,
                        sim_params_file=args.sim_params, bag=args.bag, realtime=args.realtime,
                        single_process=args.layout == "single", composed=args.layout == "composed",
                        max_thrusts=args.max_thrusts, kill=args.kill, realtime_priority=args.realtime_priority,
                        autonomous=args.autonomous,
                        overrides={"thrust_optimizer": {"estimate_friction": True}} if args.estimate_friction else {})

    def progress(phase, max_pitch, thrusts, t):
        print(f"  t={t:6.3f} s  {phase:<10s} max pitch {max_pitch:5.2f} rad  thrusts {thrusts}", file=sys.stderr)

    print(f"flip_trial: {args.surface}, {args.controller}, seed {args.seed}, "
          f"{'real time' if args.realtime else 'lockstep'}, "
          f"{dict(single='one process', composed='rhex_sim + flip_controller').get(args.layout, 'a process per node')}"
          + (f", kill {args.kill}" if args.kill else "")
          + (", autonomous (no goal)" if args.autonomous else "")
          + (f", SCHED_FIFO {args.realtime_priority}" if args.realtime_priority else "")
          + (f"; ROS domain {domain} (watch: ROS_DOMAIN_ID={domain} ros2 topic list)" if domain is not None else ""),
          file=sys.stderr)
    try:
        s = run_trial(opts, progress=progress, stop=lambda: stop["requested"])
    except TrialError as exc:
        print(f"flip_trial: the trial could not run: {exc}", file=sys.stderr)
        return 2
    out = s.as_dict()
    if not args.no_report:
        try:
            rep = write_report(s.bag, animate=not args.no_animation)
            out["figures"] = rep.get("figures", [])
            out["animation"] = rep.get("animation", {}).get("gif")
        except Exception as exc:  # the trial ran; a report failure must not hide its outcome
            print(f"flip_trial: report failed: {exc}", file=sys.stderr)
    # A flip's max pitch is the truth's as FLIPPED came (~the threshold): its flip time is the measurement.
    if s.success:
        outcome = f"FLIPPED: {s.thrusts} thrust(s)" + ("" if s.flip_time is None else f" in {s.flip_time:.3f} s") + ", "
    else:
        outcome = f"did not flip: {s.thrusts} thrust(s), max pitch {s.max_pitch:.3f} rad, "
    print(outcome
          + ("" if s.tail_lift_max is None else f"tail corner up {1000 * s.tail_lift_max:.1f} mm during the thrusts, ")
          + ("" if s.stick_delay is None else f"stuck-toe switch {1000 * s.stick_delay:+.0f} ms after the true stick, ")
          + ("" if s.mu_t_estimate is None else f"toe friction fitted {s.mu_t_estimate:.3f}"
             + ("" if s.mu_t_sigma is None else f" +- {s.mu_t_sigma:.3f}") + ", ")
          + s.message)
    print(f"bag: {s.bag}" + (f"  figures: {s.bag}/*.png" if out.get("figures") else "")
          + (f"  animation: {out['animation']}" if out.get("animation") else ""))
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
