"""Node parameters set for every trial of a sweep: NODE:NAME=VALUE.

A ROS trial hands them to the node as parameters (a typo'd node is refused
here; the node itself refuses a value out of range). A closed-loop trial
runs the same cores without ROS, so only the parameters that map onto a core
setting are accepted there, each onto the field the node sets from it.
"""
from __future__ import annotations

import dataclasses

import yaml

# (node, parameter) -> (closed-loop target, field): "contact" ContactConfig, "sweep" SweepConfig,
# "thrust" MaxThrustConfig, "flip" FlipConfig, "run" a keyword of closed_loop.run_flip.
CLOSED_LOOP = {
    ("toe_stiction_detector", "stiction_method"): ("contact", "method"),
    ("toe_stiction_detector", "contact_tolerance"): ("contact", "contact_tolerance"),
    ("toe_stiction_detector", "stick_sigmas"): ("contact", "stick_sigmas"),
    ("toe_stiction_detector", "stick_debounce"): ("contact", "debounce"),
    ("toe_stiction_detector", "latched_debounce"): ("contact", "latched_debounce"),
    ("toe_stiction_detector", "arming_pitch"): ("contact", "arming_pitch"),
    ("toe_stiction_detector", "alpha_dd_jump"): ("contact", "alpha_dd_jump"),
    ("thrust_optimizer", "tail_force_margin"): ("thrust", "tail_force_margin"),
    ("thrust_optimizer", "spring_aware"): ("thrust", "spring_aware"),
    ("thrust_optimizer", "spring_sigmas"): ("thrust", "spring_sigmas"),
    ("thrust_optimizer", "estimate_friction"): ("thrust", "estimate_friction"),
    ("thrust_optimizer", "fall_time"): ("flip", "fall_time"),
    ("thrust_optimizer", "open_loop.sweep_speed"): ("sweep", "speed"),
    ("thrust_optimizer", "open_loop.sweep_angle"): ("sweep", "angle"),
    ("thrust_optimizer", "open_loop.kp"): ("sweep", "kp"),
    ("thrust_optimizer", "open_loop.kd"): ("sweep", "kd"),
}


@dataclasses.dataclass(frozen=True)
class ParamOverride:
    node: str
    name: str
    value: object

    @classmethod
    def parse(cls, text: str) -> ParamOverride:
        """NODE:NAME=VALUE; VALUE is read as YAML (5, 0.5, true, kinematic)."""
        head, sep, raw = text.partition("=")
        node, colon, name = head.strip().partition(":")
        if not sep or not colon or not node or not name or not raw.strip():
            raise ValueError(f"parameter '{text}' must read NODE:NAME=VALUE (e.g. toe_stiction_detector:stick_debounce=6)")
        from rhex_flip.trial.graph import NODES
        if node not in NODES:
            raise ValueError(f"parameter '{text}': node must be one of {', '.join(NODES)}")
        return cls(node, name.strip(), yaml.safe_load(raw))

    @property
    def text(self) -> str:
        return f"{self.node}:{self.name}={self.value}"


def ros_overrides(params) -> dict:
    """node -> {parameter: value} for run_trial's overrides."""
    out: dict = {}
    for p in params:
        out.setdefault(p.node, {})[p.name] = p.value
    return out


def check_closed_loop(params) -> None:
    for p in params:
        if (p.node, p.name) not in CLOSED_LOOP:
            known = ", ".join(f"{n}:{k}" for n, k in CLOSED_LOOP)
            raise ValueError(f"parameter '{p.text}' has no closed-loop counterpart; closed-loop trials take {known}")


def _config_targets() -> dict:
    """Closed-loop target -> (run_flip keyword, the core config it builds)."""
    from rhex_flip.control.contact_state import ContactConfig
    from rhex_flip.control.flip_machine import FlipConfig
    from rhex_flip.control.max_thrust import MaxThrustConfig
    from rhex_flip.control.open_loop import SweepConfig
    return {"contact": ("contact_config", ContactConfig), "sweep": ("sweep_config", SweepConfig),
            "thrust": ("thrust_config", MaxThrustConfig), "flip": ("flip_config", FlipConfig)}


def closed_loop_kwargs(params) -> dict:
    """run_flip keywords that set what the parameters set in the nodes."""
    check_closed_loop(params)
    targets = _config_targets()
    groups: dict = {target: {} for target in (*targets, "run")}
    for p in params:
        target, field = CLOSED_LOOP[(p.node, p.name)]
        groups[target][field] = p.value
    out = dict(groups["run"])
    for target, (keyword, config) in targets.items():
        if groups[target]:
            out[keyword] = dataclasses.replace(config(), **groups[target])
    return out
