"""Robot and surface parameter loading: Table II values, ranges, missing and unknown keys."""
import math

import pytest
import yaml

from rhex_flip import spec
from rhex_flip.model import params
from rhex_flip.model.params import ParameterError, RobotParams, SurfaceParams


def _robot_values():
    return params.read_ros_parameters(params.config_dir() / "robot.yaml", "robot")


def _surface_values():
    return params.read_ros_parameters(params.surface_path("linoleum"), "surface")


def test_robot_yaml_holds_table_ii():
    p = params.load_robot()
    assert (p.d, p.h, p.m, p.I, p.l) == (0.25, 0.05, 8.5, 0.144, 0.17)
    assert p.leg_offsets == (-0.19, 0.015, 0.22)
    assert p.r_total == pytest.approx(2.1)


def test_linoleum_surface_loads_by_name_and_path():
    s = params.load_surface("linoleum")
    assert (s.mu_t, s.mu_b, s.k_r) == (0.39, 0.4, 0.67)
    assert params.load_surface(params.surface_path("linoleum")) == s


def _outside(lo, hi, lo_open, hi_open):
    """Values just outside [lo, hi] (or on an open end)."""
    vals = [lo if lo_open else lo - 1.0]
    if math.isfinite(hi):
        vals.append(hi if hi_open else hi + 1.0)
    return vals


@pytest.mark.parametrize("section, values, cls", [
    ("robot", _robot_values, RobotParams), ("surface", _surface_values, SurfaceParams)])
def test_every_range_error_names_the_parameter_and_its_range(section, values, cls):
    for name, s in spec.specs(cls).items():
        if s.lo is None or s.size:  # strings; vectors are checked item by item below
            continue
        lo, hi = s.lo, s.hi
        for bad in _outside(lo, hi, s.lo_open, s.hi_open) + [float("nan"), "x"]:
            v = values()
            v[name] = bad
            with pytest.raises(ParameterError) as err:
                cls.from_dict(v)
            msg = str(err.value)
            assert f"{section}.{name}" in msg
            if bad != "x":
                assert f"{lo}" in msg and f"{hi}" in msg


@pytest.mark.parametrize("values, cls, section", [(_robot_values, RobotParams, "robot"),
                                                   (_surface_values, SurfaceParams, "surface")])
def test_missing_and_unknown_keys_are_named(values, cls, section):
    v = values()
    key = sorted(v)[0]
    del v[key]
    with pytest.raises(ParameterError, match=f"missing {section} parameter.*{key}"):
        cls.from_dict(v)
    v = values()
    v["bogus"] = 1
    with pytest.raises(ParameterError, match=f"unknown {section} parameter.*bogus"):
        cls.from_dict(v)


def test_leg_offsets_must_be_three_ordered_values_within_the_body():
    for bad in ([0.1, 0.0, 0.2], [0.1, 0.2], [-0.3, 0.0, 0.2]):
        v = _robot_values()
        v["leg_offsets"] = bad
        with pytest.raises(ParameterError, match="leg_offsets"):
            RobotParams.from_dict(v)


def test_motors_per_pair_must_be_an_integer():
    v = _robot_values()
    v["motors_per_pair"] = 1.5
    with pytest.raises(ParameterError, match="motors_per_pair.*integer"):
        RobotParams.from_dict(v)


def test_torque_scale_must_be_three_values_in_0_1():
    for bad in ([1.0, 1.0], [0.0, 1.0, 1.0], [1.0, 1.5, 1.0]):
        v = _surface_values()
        v["torque_scale"] = bad
        with pytest.raises(ParameterError, match="torque_scale"):
            SurfaceParams.from_dict(v)


def test_unknown_surface_lists_the_known_ones():
    with pytest.raises(ParameterError, match="unknown surface 'ice'.*linoleum"):
        params.load_surface("ice")


def test_unreadable_or_malformed_parameter_files(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        params.load_robot(tmp_path / "missing.yaml")
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump({"node": {"nothing": 1}}))
    with pytest.raises(ParameterError, match="ros__parameters"):
        params.load_robot(f)
    f.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"other": {"a": 1}}}}))
    with pytest.raises(ParameterError, match="no 'robot' parameters"):
        params.load_robot(f)
