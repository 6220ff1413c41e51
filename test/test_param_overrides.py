"""Node parameters for sweeps: parsed once, handed to the nodes, or mapped onto the closed loop's cores."""
import pytest

from rhex_flip import spec
from rhex_flip.control.contact_state import ContactConfig
from rhex_flip.control.flip_machine import FlipConfig
from rhex_flip.control.max_thrust import MaxThrustConfig
from rhex_flip.control.open_loop import SweepConfig
from rhex_flip.trial.param_overrides import CLOSED_LOOP, ParamOverride, closed_loop_kwargs, ros_overrides


def test_values_are_read_as_yaml():
    p = ParamOverride.parse("toe_stiction_detector:stick_debounce=6")
    assert (p.node, p.name, p.value) == ("toe_stiction_detector", "stick_debounce", 6)
    assert ParamOverride.parse("thrust_optimizer:spring_aware=false").value is False
    assert ParamOverride.parse("thrust_optimizer:tail_force_margin=2.5").value == 2.5


@pytest.mark.parametrize("text", ["stick_debounce=6", "toe_stiction_detector:stick_debounce", "moon:x=1",
                                  "toe_stiction_detector:=1"])
def test_malformed_or_unknown_nodes_are_refused(text):
    with pytest.raises(ValueError):
        ParamOverride.parse(text)


def test_ros_overrides_group_by_node():
    ps = [ParamOverride.parse(t) for t in ("toe_stiction_detector:stick_debounce=6",
                                           "toe_stiction_detector:stick_sigmas=4.0", "duty_mapper:x=1")]
    assert ros_overrides(ps) == {"toe_stiction_detector": {"stick_debounce": 6, "stick_sigmas": 4.0},
                                 "duty_mapper": {"x": 1}}


def test_closed_loop_sets_the_field_the_node_sets():
    ps = [ParamOverride.parse(t) for t in ("toe_stiction_detector:stick_debounce=6",
                                           "thrust_optimizer:spring_aware=false",
                                           "thrust_optimizer:open_loop.sweep_speed=20",
                                           "thrust_optimizer:fall_time=0")]
    kw = closed_loop_kwargs(ps)
    assert kw["contact_config"].debounce == 6
    assert kw["contact_config"].latched_debounce == ContactConfig().latched_debounce
    assert kw["thrust_config"].spring_aware is False and kw["sweep_config"].speed == 20
    assert kw["flip_config"].fall_time == 0 and kw["flip_config"].max_thrusts == FlipConfig().max_thrusts
    configs = {"contact": ContactConfig, "sweep": SweepConfig, "thrust": MaxThrustConfig, "flip": FlipConfig}
    for (node, name), (target, field) in CLOSED_LOOP.items():  # the node's name for the field, by its spec
        assert spec.full_name(configs[target], field) == name, (node, name)
    with pytest.raises(ValueError, match="no closed-loop counterpart"):
        closed_loop_kwargs([ParamOverride.parse("duty_mapper:watchdog_timeout=0.1")])
