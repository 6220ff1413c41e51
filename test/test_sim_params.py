"""config/sim.yaml loading: validation names the key and range; overrides reach the plant only."""
import dataclasses

import pytest
import yaml

from rhex_flip.model.params import ParameterError, config_dir, load_robot, load_surface
from rhex_flip.sim import SimParams, Simulator, load_sim_params
from rhex_flip.sim import physical


def _raw():
    return dataclasses.asdict(load_sim_params())


def _from(**changes):
    d = _raw()
    d.pop("robot_override"), d.pop("surface_override")
    d.update(changes)
    return SimParams.from_dict(d)


def test_default_file_loads_with_500_hz_control_period():
    p = load_sim_params()
    assert p.dimension == "planar"
    assert p.control_period == pytest.approx(0.002)
    assert p.robot_override == {} and p.surface_override == {}


@pytest.mark.parametrize("key, value, fragment", [
    ("timestep", 0.0, "sim.timestep"),
    ("timestep", -1e-3, "sim.timestep"),
    ("impratio", 0.5, "sim.impratio"),
    ("battery_voltage", float("nan"), "sim.battery_voltage"),
    ("substeps", 2.5, "sim.substeps"),
    ("dimension", "2d", "sim.dimension"),
    ("contact_solimp", [0.9, 0.5, 0.001], "sim.contact_solimp[1]"),
    ("contact_solimp", [0.9, 0.95], "sim.contact_solimp"),
    ("solver_iterations", "many", "sim.solver_iterations"),
])
def test_out_of_range_value_names_the_key(key, value, fragment):
    with pytest.raises(ParameterError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        _from(**{key: value})


def test_contact_timeconst_below_two_steps_is_rejected():
    with pytest.raises(ParameterError, match="contact_timeconst"):
        _from(contact_timeconst=0.0009, timestep=0.0005)


def test_unknown_and_missing_keys_are_rejected():
    with pytest.raises(ParameterError, match="unknown sim parameter.*bogus"):
        _from(bogus=1)
    d = _raw()
    d.pop("robot_override"), d.pop("surface_override"), d.pop("timestep")
    with pytest.raises(ParameterError, match="missing sim parameter.*timestep"):
        SimParams.from_dict(d)


def test_override_file_changes_the_plant_not_the_controller_constants(tmp_path):
    doc = yaml.safe_load((config_dir() / "sim.yaml").read_text())
    doc["/**"]["ros__parameters"]["sim"]["override"] = {"robot": {"m": 9.0, "leg_stiffness": 1700.0},
                                                       "surface": {"mu_t": 0.3}}
    path = tmp_path / "sim.yaml"
    path.write_text(yaml.safe_dump(doc))
    p = load_sim_params(path)
    robot, surface = load_robot(), load_surface("linoleum")
    sim = Simulator(robot, p, surface, seed=0)
    assert sim.plant_robot.m == 9.0 and robot.m == 8.5
    assert sim.plant_surface.mu_t == 0.3
    assert sim.model.body_mass.sum() == pytest.approx(9.0)
    leg = sim.model.jnt_stiffness[sim.model.joint("leg_rear_left").id]
    assert leg == 1700.0
    assert sim.model.pair_friction[1, 0] == 0.3  # pair 0 is the body, 1.. the toes


def test_override_is_validated_with_the_constants_own_ranges():
    p = _from(override={"robot": {"m": -1.0}})
    with pytest.raises(ParameterError, match="robot.m"):
        p.plant(load_robot(), load_surface("linoleum"))
    with pytest.raises(ParameterError, match="sim.override"):
        _from(override={"motor": {}})


def test_replace_validates_and_keeps_overrides():
    p = _from(override={"surface": {"mu_b": 0.5}}).replace(dimension="3d")
    assert p.dimension == "3d" and p.surface_override == {"mu_b": 0.5}
    with pytest.raises(ParameterError):
        p.replace(substeps=0)


def test_six_hips_are_required():
    robot = dataclasses.replace(load_robot(), motors_per_pair=1)
    with pytest.raises(ValueError, match="six hips"):
        Simulator(robot, load_sim_params(), load_surface("linoleum"))
    assert physical.n_legs(load_robot()) == 6
