"""Plant faults of the simulated RHex 1.5: a wrapper around rhex_flip.sim.Simulator (no ROS).

What a fault-injection study changes in the *plant*, while the controller
keeps its own constants (message-level faults, IMU drops and latency, belong
to the rhex_sim node):

- gyro bias step: from sim time ``gyro_bias_time`` the gyro reads
  ``gyro_bias_step`` (rad/s, base_link x, y, z) more. The planar pitch rate is
  about base_link y.
- battery sag: from ``battery_drop_time`` the pack's EMF is
  ``sim.battery_voltage - battery_drop`` (with sim.battery_resistance > 0 the
  current-dependent sag of the simulator comes on top). The measured battery
  voltage follows, so a controller that reads it sees the drop.
- toe friction along the ground: MuJoCo has one friction per geom pair, and
  every toe has its own explicit ground pair (rhex_flip.sim.mjcf), so before
  each control period every toe pair's friction is set to
  ``mu_t(x_toe) = plant mu_t * friction_scale * shape(x_toe)`` with x_toe the
  toe sphere centre's world x at the start of the period (the toes move a few
  mm per period; held for the 4 physics steps). shape: ``none`` 1;
  ``step`` 1 before ``friction_step_x`` and ``friction_step_scale`` from there
  on; ``sine`` ``1 + friction_sine_amplitude sin(2 pi x / friction_sine_wavelength)``.
  ``friction_scale`` alone (shape none) is a uniform mu_t error, e.g. 0.8 for
  a plant 20 % more slippery than the controller's surface value.
  Chosen over a piecewise ground of several strips because it needs no change
  of the generated MJCF, is exact at every toe, and keeps body friction mu_b.
- torque error: already a setting of the simulator (sim.torque_error_rms).

Everything is deterministic: no fault draws random numbers.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np

from rhex_flip.spec import ParameterError, param, validate

from . import physical

PROFILES = ("none", "step", "sine")


@dataclass(frozen=True)
class PlantFaults:
    """Plant fault settings; the defaults are no fault at all."""

    PREFIX: ClassVar[str] = "fault."

    gyro_bias_step: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), "gyro bias step (base_link x, y, z; pitch is y) from fault.gyro_bias_time", "rad/s",
        -10.0, 10.0, size=3, items="x, y, z")
    gyro_bias_time: float = param(0.0, "sim time of the gyro bias step", "s", 0.0, 1e6)
    battery_drop: float = param(0.0, "battery EMF drop from fault.battery_drop_time", "V", 0.0, 50.0)
    battery_drop_time: float = param(0.0, "sim time of the battery drop", "s", 0.0, 1e6)
    friction_profile: str = param("none", "toe friction along the ground", choices=PROFILES)
    friction_scale: float = param(1.0, "factor on the plant's mu_t everywhere (the controller keeps its own)", "-",
                                  0.01, 10.0)
    friction_step_x: float = param(0.0, "world x from which fault.friction_step_scale applies", "m", -1e3, 1e3)
    friction_step_scale: float = param(1.0, "mu_t factor beyond fault.friction_step_x", "-", 0.01, 10.0)
    friction_sine_amplitude: float = param(0.0, "relative amplitude of the sinusoidal mu_t", "-", 0.0, 0.99)
    friction_sine_wavelength: float = param(0.5, "wavelength of the sinusoidal mu_t", "m", 0.01, 1e3)

    def __post_init__(self):
        validate(self)

    @classmethod
    def from_dict(cls, values: dict) -> "PlantFaults":
        unknown = sorted(set(values) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ParameterError(f"unknown fault parameter(s): {', '.join('fault.' + u for u in unknown)}")
        return cls(**values)

    @property
    def friction_varies(self) -> bool:
        return self.friction_profile != "none" or self.friction_scale != 1.0

    def friction_factor(self, x) -> np.ndarray:
        """[-] factor on the plant's mu_t at world x [m] (array in, array out)."""
        x = np.asarray(x, dtype=float)
        shape = np.ones_like(x)
        if self.friction_profile == "step":
            shape = np.where(x >= self.friction_step_x, self.friction_step_scale, 1.0)
        elif self.friction_profile == "sine":
            shape = 1.0 + self.friction_sine_amplitude * np.sin(2.0 * math.pi * x / self.friction_sine_wavelength)
        return self.friction_scale * shape

    def gyro_bias(self, t: float) -> np.ndarray:
        return np.asarray(self.gyro_bias_step) if t >= self.gyro_bias_time - 1e-12 else np.zeros(3)

    def battery_emf(self, nominal: float, t: float) -> float:
        return nominal - self.battery_drop if self.battery_drop and t >= self.battery_drop_time - 1e-12 else nominal


class FaultySimulator:
    """A Simulator with PlantFaults applied; otherwise the same API (attributes pass through).

    step() sets the toe friction and the battery EMF for the coming period,
    then steps the simulator; sample() adds the gyro bias step. reset()
    restores the nominal plant and re-arms every fault (sim time restarts at 0).
    """

    def __init__(self, sim, faults: PlantFaults):
        self._sim, self.faults = sim, faults
        m = sim.model
        self._nominal_params = sim.sim_params
        toe_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"toe_{n}") for n in physical.HIP_NAMES]
        self._toe_geoms = np.array(toe_geoms)
        self._toe_pairs = np.array([int(np.flatnonzero((m.pair_geom1 == g) | (m.pair_geom2 == g))[0])
                                    for g in toe_geoms])
        self._mu_t = float(m.pair_friction[self._toe_pairs[0], 0])  # the plant's mu_t (sim.yaml overrides included)
        self._emf = sim.sim_params.battery_voltage
        self._sample = None
        self._apply(sim.time)

    def __getattr__(self, name):
        return getattr(self._sim, name)

    @property
    def toe_friction(self) -> np.ndarray:
        """(6,) sliding friction of each toe's ground pair in force now."""
        return self._sim.model.pair_friction[self._toe_pairs, 0].copy()

    def _apply(self, t: float) -> None:
        sim, f = self._sim, self.faults
        if f.friction_varies:
            x = sim.data.geom_xpos[self._toe_geoms, 0]
            mu = self._mu_t * f.friction_factor(x)
            sim.model.pair_friction[self._toe_pairs, 0] = mu
            sim.model.pair_friction[self._toe_pairs, 1] = mu
        emf = f.battery_emf(self._nominal_params.battery_voltage, t)
        if emf != self._emf:
            self._emf = emf
            sim.set_battery_emf(emf)

    def step(self, duty6, dt: float | None = None) -> None:
        self._apply(self._sim.time)
        self._sim.step(duty6, dt)
        self._sample = None

    def sample(self):
        if self._sample is None:
            s = self._sim.sample()
            bias = self.faults.gyro_bias(s.t)
            self._sample = dataclasses.replace(s, gyro=s.gyro + bias) if bias.any() else s
        return self._sample

    def reset(self, *args, **kwargs):
        self._sim.sim_params = self._nominal_params
        self._emf = self._nominal_params.battery_voltage
        self._sim.reset(*args, **kwargs)
        self._sample = None
        self._apply(self._sim.time)
        return self.sample()
