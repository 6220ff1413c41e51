"""Run-time parameter changes through the parameter services, as `ros2 param set` makes them.

Each declared parameter is applied live (its description says when) or refused with a reason:
out of its spec, read-only (takes effect at restart), or "a flip is running".
"""
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters

from rhex_flip.model.params import config_dir
from rhex_flip.nodes.attitude_estimator import AttitudeEstimatorNode
from rhex_flip.nodes.duty_mapper import DutyMapperNode
from rhex_flip.nodes.rhex_sim import RhexSimNode
from rhex_flip.nodes.thrust_optimizer import ThrustOptimizerNode
from rhex_flip.nodes.toe_stiction_detector import ToeStictionDetectorNode
from node_harness import Harness
from ros_helpers import spin_until
from test_node_process import beside


def _value(v) -> ParameterValue:
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
    if isinstance(v, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)


class ParamClient:
    """The services `ros2 param set/get/describe` call: from the harness's tester node, or from a node of
    the test's own for a node running as its own process (name)."""

    def __init__(self, h: Harness | None = None, name: str | None = None, tester=None, executor=None):
        self.tester = h.tester if h else tester
        self.spin_until = h.spin_until if h else (lambda pred, timeout: spin_until(executor, pred, timeout))
        name = h.node.get_name() if h else name
        self.clients = {srv: self.tester.create_client(t, f"/{name}/{srv}") for srv, t in
                        (("set_parameters", SetParameters), ("get_parameters", GetParameters),
                         ("describe_parameters", DescribeParameters))}
        assert self.spin_until(lambda: all(c.service_is_ready() for c in self.clients.values()), 30.0)

    def _call(self, srv, request):
        future = self.clients[srv].call_async(request)
        assert self.spin_until(future.done, 10.0), srv
        return future.result()

    def set(self, name, value):
        res = self._call("set_parameters", SetParameters.Request(parameters=[ParameterMsg(name=name, value=_value(value))]))
        return res.results[0]

    def get(self, name):
        v = self._call("get_parameters", GetParameters.Request(names=[name])).values[0]
        return {ParameterType.PARAMETER_BOOL: v.bool_value, ParameterType.PARAMETER_DOUBLE: v.double_value,
                ParameterType.PARAMETER_INTEGER: v.integer_value, ParameterType.PARAMETER_STRING: v.string_value}[v.type]

    def describe(self, name):
        return self._call("describe_parameters", DescribeParameters.Request(names=[name])).descriptors[0]


def test_thrust_optimizer_applies_between_goals_refuses_during_a_flip_and_checks_strings():
    with Harness(ThrustOptimizerNode) as h:
        p = ParamClient(h)
        for name, bad in (("controller", "bogus"), ("lp_method", "foo")):
            res = p.set(name, bad)
            assert not res.successful and name in res.reason and p.get(name) != bad
        assert p.set("lp_method", "osqp").successful and h.node.thrust_cfg.method == "osqp"
        assert p.set("tail_force_margin", 2.0).successful
        assert p.set("start_gate.rest_time", 0.5).successful and h.node.gate.cfg.rest_time == 0.5
        machine = h.node.make_machine(h.node.controller)          # what the next goal runs
        assert machine.policy.cfg.method == "osqp" and machine.policy.cfg.tail_force_margin == 2.0
        assert "next goal" in p.describe("leg_kp").description
        h.node.goal = object()                                    # a flip is running
        res = p.set("leg_kp", 30.0)
        assert not res.successful and "flip is running" in res.reason and p.get("leg_kp") == 20.0
        assert p.set("input_timeout", 0.03).successful and h.node.input_timeout == 0.03   # at once
        h.node.goal = None
        assert p.set("leg_kp", 30.0).successful and h.node.flip_cfg.kp == 30.0
        res = p.set("surface.mu_t", 0.5)
        assert not res.successful and "read-only" in res.reason


def test_estimator_and_detector_apply_at_once():
    with Harness(AttitudeEstimatorNode) as h:
        p = ParamClient(h)
        assert p.set("rest_gyro", 0.2).successful and h.node.est.cfg.rest_gyro == 0.2
        res = p.set("rest_gyro", 5.0)
        assert not res.successful and "rest_gyro" in res.reason and h.node.est.cfg.rest_gyro == 0.2
        assert p.set("input_sync_timeout", 0.01).successful and h.node.sync.max_wait_ns == 10_000_000
    with Harness(ToeStictionDetectorNode) as h:
        p = ParamClient(h)
        assert p.set("stiction_method", "acceleration").successful and h.node.det.cfg.method == "acceleration"
        assert not p.set("stiction_method", "magic").successful and h.node.det.cfg.method == "acceleration"


def test_duty_mapper_applies_its_timeout_at_once():
    with Harness(DutyMapperNode) as h:
        p = ParamClient(h)
        assert p.set("command_timeout", 0.05).successful and h.node.mapper.command_timeout == 0.05
        assert not p.set("command_timeout", "fast").successful and p.get("command_timeout") == 0.05


@pytest.mark.parametrize("name, value", [("sim.timestep", 0.001), ("fault.imu_drop_rate", 0.5),
                                         ("clock_mode", "realtime"), ("robot.m", 8.0)])
def test_simulator_settings_are_read_only_and_say_they_take_effect_at_restart(name, value):
    with Harness(RhexSimNode) as h:
        p = ParamClient(h)
        before = p.get(name)
        res = p.set(name, value)
        assert not res.successful and "read-only" in res.reason and p.get(name) == before
        d = p.describe(name)
        assert d.read_only and ("takes effect at restart" in d.description or name.startswith("robot."))


def test_the_installed_optimizer_process_answers_ros2_param_set():
    """As `ros2 run rhex_flip thrust_optimizer` + `ros2 param set`: a live, a bad and a read-only change."""
    with beside("thrust_optimizer") as side:
        p = ParamClient(name="thrust_optimizer", tester=side.node, executor=side.ex)
        assert p.set("lp_method", "osqp").successful and p.get("lp_method") == "osqp"
        res = p.set("lp_method", "foo")
        assert not res.successful and "lp_method" in res.reason and p.get("lp_method") == "osqp"
        res = p.set("robot.m", 8.0)
        assert not res.successful and "read-only" in res.reason
        assert "next goal" in p.describe("tail_force_margin").description


def test_a_node_given_no_surface_file_starts_from_the_prior_and_says_so(capfd):
    with Harness(ThrustOptimizerNode):
        pass
    err = capfd.readouterr().err
    assert "starting from the prior, linoleum's values (mu_t 0.39" in err and "estimate_friction" in err
    with Harness(ThrustOptimizerNode, files=[str(config_dir() / "surfaces" / "carpet.yaml")]) as h:
        assert h.node.surface.mu_t == 0.7
    assert "prior" not in capfd.readouterr().err
