"""Sweep scenarios: SURFACE[:CONTROLLER][@PLANT][~random][+FAULT], and the fault presets a scenario may name.

SURFACE is a file of config/surfaces/; CONTROLLER model_based (default) or
open_loop; PLANT mujoco (the simulated RHex, default) or model (the paper's
rigid model, sim.model_plant, Sec. VI-D); ~random: seed k's trial runs on
randomised plant k (trial.random_plants), the controller nominal; FAULT one
of FAULTS, rhex_sim fault.* parameters (mujoco plant only).
"""
from __future__ import annotations

from dataclasses import dataclass

from rhex_flip.control.controller import CONTROLLERS
from rhex_flip.model.params import load_surface

PLANTS = ("mujoco", "model")
DEFAULT_SCENARIOS = ("linoleum", "carpet", "asphalt", "packed_dirt", "thin_grass", "thick_grass",
                     "linoleum_scaled", "linoleum:open_loop")


# Fault presets: rhex_sim parameters (rhex_flip.nodes.rhex_sim, rhex_flip.sim.faults). The goal goes at
# t = 1 s (suite.GOAL_TIME): time-triggered faults strike then, mid-attempt for the controller.
FAULTS = {
    "imu_drop_10": {"fault.imu_drop_rate": 0.10},
    "latency_5ms": {"fault.sensor_latency": 0.005},
    "gyro_bias_0.05": {"fault.gyro_bias_step": [0.0, 0.05, 0.0], "fault.gyro_bias_time": 1.0},
    "battery_21V": {"fault.battery_drop": 2.5, "fault.battery_drop_time": 1.0},  # 23.5 V -> 21 V EMF
    "mu_t_-20%": {"fault.friction_scale": 0.8},  # the plant's toes; the controller keeps the surface's mu_t
}


@dataclass(frozen=True)
class Scenario:
    surface: str
    controller: str = "model_based"
    fault: str = ""
    plant: str = "mujoco"
    random: bool = False     # seed k's trial on randomised plant k

    @property
    def name(self) -> str:
        base = self.surface if self.controller == "model_based" else f"{self.surface}:{self.controller}"
        base = base if self.plant == "mujoco" else f"{base}@{self.plant}"
        base = f"{base}~random" if self.random else base
        return f"{base}+{self.fault}" if self.fault else base

    @classmethod
    def parse(cls, text: str) -> "Scenario":
        head, _, fault = text.strip().partition("+")
        head, tilde, random = head.partition("~")
        if tilde and random != "random":
            raise ValueError(f"scenario '{text}': after '~' only 'random' (randomised plants)")
        head, _, plant = head.partition("@")
        surface, _, controller = head.partition(":")
        controller, plant = controller or "model_based", plant or "mujoco"
        if controller not in CONTROLLERS:
            raise ValueError(f"scenario '{text}': controller must be one of {', '.join(CONTROLLERS)}")
        if plant not in PLANTS:
            raise ValueError(f"scenario '{text}': plant must be one of {', '.join(PLANTS)}")
        if fault and fault not in FAULTS:
            raise ValueError(f"scenario '{text}': fault must be one of {', '.join(FAULTS)}")
        if fault and plant == "model":
            raise ValueError(f"scenario '{text}': faults are rhex_sim parameters, for the mujoco plant only")
        load_surface(surface)  # ParameterError names the known surfaces
        return cls(surface, controller, fault, plant, bool(tilde))

