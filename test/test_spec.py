"""One spec per configuration: the core and the nodes refuse the same values with the same message.

The config dataclasses carry unit, range, choices and description on their fields (rhex_flip.spec);
nodes.base.declare_config declares the node parameters from them and validates start and run-time
values against them.
"""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter

from rhex_flip import spec
from rhex_flip.control.attitude import AttitudeConfig
from rhex_flip.control.contact_state import ContactConfig
from rhex_flip.control.flip_machine import FlipConfig
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.control.open_loop import SweepConfig
from rhex_flip.control.start_gate import StartGateConfig
from rhex_flip.model.params import RobotParams, SurfaceParams, load_robot
from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorNode
from rhex_flip.nodes.base import StartupError
from rhex_flip.nodes.duty_mapper import DutyMapperNode
from rhex_flip.nodes.rhex_sim import RhexSimNode
from rhex_flip.nodes.thrust_optimizer import ThrustOptimizerNode
from rhex_flip.nodes.toe_stiction_detector import ToeStictionDetectorNode
from rhex_flip.sim.faults import PlantFaults
from rhex_flip.sim.sim_params import SimParams
from rhex_flip.spec import ParameterError
from node_harness import Harness

NODE_CLASSES = (AttitudeEstimatorNode, ToeStictionDetectorNode, ThrustOptimizerNode, DutyMapperNode, RhexSimNode)
CONFIGS = (RobotParams, SurfaceParams, SimParams, PlantFaults, FlipConfig, MaxThrustConfig, SweepConfig,
           AttitudeConfig, ContactConfig, StartGateConfig)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_every_field_of_every_config_has_a_spec_with_a_description(cls):
    fields = [f.name for f in dataclasses.fields(cls)]
    specs = spec.specs(cls)
    assert set(fields) - set(specs) <= {"robot_override", "surface_override"}
    for name, s in specs.items():
        assert s.doc, name
        k = spec.kind(cls, name)
        assert not s.choices or k == "str", name
        assert k not in ("int", "float") or (s.lo is not None and s.hi is not None), f"{name} has no range"
        assert k != "vector" or s.size, name


@pytest.mark.parametrize("cls, field, bad", [
    (FlipConfig, "kp", -1.0), (FlipConfig, "max_thrusts", 2.5), (SweepConfig, "speed", 60.0),
    (MaxThrustConfig, "method", "simplex"), (MaxThrustConfig, "tail_force_margin", 500.0),
    (AttitudeConfig, "rest_gyro", 5.0), (ContactConfig, "method", "magic"), (ContactConfig, "debounce", 0)])
def test_a_bad_value_is_refused_naming_the_ros_parameter_and_its_range(cls, field, bad):
    with pytest.raises(ParameterError) as err:
        cls(**{field: bad})
    s = spec.specs(cls)[field]
    msg = str(err.value)
    assert f"'{spec.full_name(cls, field)}'" in msg
    assert (", ".join(s.choices) in msg) if s.choices else ("integer" in msg or s.interval in msg)


@pytest.mark.parametrize("node_class, cls, field, bad", [
    (ThrustOptimizerNode, FlipConfig, "kp", -1.0), (ThrustOptimizerNode, SweepConfig, "speed", 60.0),
    (ThrustOptimizerNode, MaxThrustConfig, "method", "simplex"),
    (AttitudeEstimatorNode, AttitudeConfig, "impact_window", 2.0),
    (ToeStictionDetectorNode, ContactConfig, "method", "magic")])
def test_the_node_refuses_at_start_what_the_core_refuses_with_the_same_message(node_class, cls, field, bad):
    with pytest.raises(ParameterError) as core:
        cls(**{field: bad})
    with pytest.raises(StartupError) as node:
        Harness(node_class, **{spec.full_name(cls, field): bad})
    assert str(node.value) == str(core.value)


def test_an_open_bound_the_ros_range_cannot_express_is_refused_at_start():
    with pytest.raises(StartupError, match=r"'robot.m' = 0.0 is outside the allowed range \(0.0, 100.0\]"):
        Harness(AttitudeEstimatorNode, **{"robot.m": 0.0})


@pytest.mark.parametrize("node_class, name, bad", [
    (ThrustOptimizerNode, "controller", "magic"), (ThrustOptimizerNode, "lp_method", "simplex"),
    (ToeStictionDetectorNode, "stiction_method", "magic"), (AttitudeEstimatorNode, "accel_cutoff", 0.5),
    (ThrustOptimizerNode, "start_gate.max_up_z", 0.5)])
def test_a_run_time_change_the_spec_refuses_is_refused_with_its_reason_and_the_old_value_stays(node_class, name, bad):
    with Harness(node_class) as h:
        before = h.node.get_parameter(name).value
        res = h.node.set_parameters([Parameter(name, value=bad)])[0]
        assert not res.successful and name in res.reason
        assert h.node.get_parameter(name).value == before
        good = h.node.set_parameters([Parameter(name, value=before)])[0]
        assert good.successful


def test_descriptors_carry_the_spec_range_unit_and_read_only():
    with Harness(ThrustOptimizerNode) as h:
        d = h.node.describe_parameter("leg_kp")
        assert d.description.startswith("[N m/rad] ") and not d.read_only
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 200.0)
        d = h.node.describe_parameter("max_thrusts")
        assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 50)
        d = h.node.describe_parameter("robot.d")
        assert d.read_only and "(0.0, 2.0]" in d.description
        assert h.node.describe_parameter("surface.mu_t").read_only
        assert "geometric" in h.node.describe_parameter("lp_method").description


def test_the_configs_the_nodes_build_are_the_cores_defaults():
    with Harness(ThrustOptimizerNode) as h:
        assert h.node.flip_cfg == FlipConfig() and h.node.sweep_cfg == SweepConfig()
        assert h.node.thrust_cfg == MaxThrustConfig() and h.node.robot == load_robot()


def test_a_parameter_table_is_generated_from_a_spec():
    table = spec.markdown_table(SweepConfig)
    assert "| `open_loop.sweep_speed` | `40.0` | rad/s | [0.1, 50.0] |" in table
    assert "pair_gain_scale" not in table   # not a node parameter


def test_the_parameter_docs_are_current():
    from rhex_flip.nodes.parameter_docs import document
    path = Path(__file__).resolve().parents[1] / "docs" / "PARAMETERS.md"
    assert path.read_text() == document(), "regenerate: python -m rhex_flip.nodes.parameter_docs > docs/PARAMETERS.md"


@pytest.mark.parametrize("node_class", NODE_CLASSES, ids=lambda c: c.__name__)
def test_the_parameter_docs_list_every_parameter_the_node_declares(node_class):
    from rhex_flip.nodes.parameter_docs import NODE_CONFIGS, SHARED
    with Harness(node_class) as h:
        declared = set(h.node._parameters) - {"use_sim_time", "start_type_description_service"}  # rclpy's own
        name = h.node.get_name()
    groups = {g.split(".")[0] for g in SHARED}
    documented = {spec.full_name(cls, f) for cls in NODE_CONFIGS[name] for f, s in spec.specs(cls).items()
                  if s.declared}
    documented |= {n for n in declared if n.split(".")[0] in groups}
    assert declared == documented
    assert any(n.startswith("robot.") for n in declared)


def test_all_finite_takes_numbers_sequences_and_arrays_and_finds_any_nan_or_inf():
    import array

    from rhex_flip.spec import all_finite
    assert all_finite(1.0, 2, [0.5, -3.0], (True, 1e300), np.zeros(6), array.array("d", [1.0]))
    assert all_finite()
    for bad in (math.nan, [1.0, math.inf], (0.0, -math.inf), np.array([0.0, np.nan])):
        assert not all_finite(0.0, bad)
