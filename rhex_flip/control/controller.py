"""One place that wires the controller: the thrust policy, the flip machine and the start gate.

The thrust_optimizer node (alone or in the composed flip_controller) and the
closed loop (rhex_flip.closed_loop) build the controller here, so the same
configuration gives the same controller in both. The cycle they run:
estimate (control.attitude) -> contact state (control.contact_state) ->
FlipMachine.step with the policy -> duty (control.duty_map).
"""
from __future__ import annotations

from rhex_flip.model.params import RobotParams, SurfaceParams

from .flip_machine import FlipConfig, FlipMachine, ThrustPolicy
from .max_thrust import MaxThrust, MaxThrustConfig
from .open_loop import OpenLoopSweep, SweepConfig

CONTROLLERS = ("model_based", "open_loop")   # model_based: maximal thrust LP; open_loop: the paper's baseline


def check_controller(controller: str) -> str:
    if controller not in CONTROLLERS:
        raise ValueError(f"controller {controller!r} must be one of {', '.join(CONTROLLERS)}")
    return controller


def make_policy(robot: RobotParams, surface: SurfaceParams, controller: str, sweep: SweepConfig = SweepConfig(),
                thrust: MaxThrustConfig = MaxThrustConfig()) -> ThrustPolicy:
    """The thrust phases' policy: the maximal-thrust LP or the open-loop sweep."""
    if check_controller(controller) == "open_loop":
        return OpenLoopSweep(sweep)
    return MaxThrust(robot, surface, thrust)


def make_machine(robot: RobotParams, surface: SurfaceParams, controller: str, flip: FlipConfig = FlipConfig(),
                 sweep: SweepConfig = SweepConfig(), thrust: MaxThrustConfig = MaxThrustConfig()) -> FlipMachine:
    """The energy-pumping state machine driving the chosen policy."""
    return FlipMachine(robot, make_policy(robot, surface, controller, sweep, thrust), flip)
