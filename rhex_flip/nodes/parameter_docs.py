"""docs/PARAMETERS.md from the specs: every node's parameters, default, unit, allowed values, meaning.

    python -m rhex_flip.nodes.parameter_docs > docs/PARAMETERS.md
"""
from rhex_flip import spec
from rhex_flip.control.attitude import AttitudeConfig
from rhex_flip.control.auto_right import AutoRightConfig
from rhex_flip.control.contact_state import ContactConfig
from rhex_flip.control.flip_machine import FlipConfig
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.control.open_loop import SweepConfig
from rhex_flip.control.start_gate import StartGateConfig
from rhex_flip.model.params import RobotParams, SurfaceParams
from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorSettings
from rhex_flip.nodes.base import SensorQosSettings, SyncSettings
from rhex_flip.nodes.duty_mapper import DutyMapperSettings
from rhex_flip.nodes.rhex_sim import RhexSimSettings
from rhex_flip.nodes.scheduling import SchedulingSettings
from rhex_flip.nodes.thrust_optimizer import ThrustOptimizerSettings
from rhex_flip.sim.faults import PlantFaults
from rhex_flip.sim.sim_params import SimParams

# node -> the configs it declares (declare_config), besides robot.* (every node) and surface.*
NODE_CONFIGS = {
    "attitude_estimator": (AttitudeEstimatorSettings, AttitudeConfig, SyncSettings, SensorQosSettings,
                           SchedulingSettings),
    "toe_stiction_detector": (ContactConfig, SyncSettings, SensorQosSettings, SchedulingSettings),
    "thrust_optimizer": (ThrustOptimizerSettings, FlipConfig, SweepConfig, MaxThrustConfig, StartGateConfig,
                         AutoRightConfig, SyncSettings, SensorQosSettings, SchedulingSettings),
    "duty_mapper": (DutyMapperSettings, SyncSettings, SensorQosSettings, SchedulingSettings),
    "rhex_sim": (RhexSimSettings, PlantFaults, SchedulingSettings),
}
SHARED = {"robot.*": (RobotParams, "config/robot.yaml; read-only; every node"),
          "surface.*": (SurfaceParams, "config/surfaces/NAME.yaml, all or none (default linoleum); read-only; "
                                       "thrust_optimizer, rhex_sim"),
          "sim.*": (SimParams, "sim_params_file (default config/sim.yaml); rhex_sim")}


def node_help(node_class) -> str:
    """The parameter table of one node (its name from the class's module), for --help."""
    node = node_class.__module__.rsplit(".", 1)[-1]
    shared = [f"{group}: {where}" for group, (cls, where) in SHARED.items() if node in where or "every node" in where]
    return "\n".join([f"Parameters of {node}:", "", spec.markdown_table(*NODE_CONFIGS[node]), "",
                       "Also: " + "; ".join(shared) + " (docs/PARAMETERS.md)"])


def document() -> str:
    out = ["# Node parameters", "",
           "Generated from the config specs (rhex_flip.spec) by `python -m rhex_flip.nodes.parameter_docs`;",
           "test/test_spec.py checks that it is current. A value outside its range stops the node at start,",
           "and a run-time change outside it is refused (the old value stays).", ""]
    for node, configs in NODE_CONFIGS.items():
        out += [f"## {node}", "", spec.markdown_table(*configs), ""]
    for group, (cls, where) in SHARED.items():
        out += [f"## {group}", "", f"From {where}.", "", spec.markdown_table(cls), ""]
    return "\n".join(out)


if __name__ == "__main__":
    print(document(), end="")
