"""Sensor models of the simulated RHex 1.5: MEMS gyro/accelerometer, hip encoders.

Each model is sampled once per step() call (the 500 Hz sensor period) from
its own seeded numpy Generator, so a run is reproducible bit for bit and the
noise of one sensor does not depend on whether another is enabled.
"""
from __future__ import annotations

import math

import numpy as np

from rhex_flip.model.kinematics import wrap


class InertialAxis3:
    """Three axes of a MEMS rate or acceleration sensor: white noise, constant bias, bias random walk.

    reading = truth + b0 + w_k + n_k, with b0 ~ N(0, bias_sigma) drawn at
    reset, w_{k+1} = w_k + bias_walk sqrt(dt) N(0, 1) and n_k ~ N(0, sigma):
    noise_density [unit/sqrt(Hz)] is one-sided, as on data sheets, and the
    output is band-limited at the Nyquist frequency 1/(2 dt), so sigma =
    noise_density sqrt(1 / (2 dt)).
    """

    def __init__(self, noise_density: float, bias_sigma: float, bias_walk: float, rng: np.random.Generator):
        self.noise_density = noise_density
        self.bias_sigma = bias_sigma
        self.bias_walk = bias_walk
        self.rng = rng
        self.bias = np.zeros(3)

    def reset(self) -> None:
        """Draw a new constant bias (the random-walk part starts at zero)."""
        self.bias = self.bias_sigma * self.rng.standard_normal(3)

    def measure(self, truth: np.ndarray, dt: float) -> np.ndarray:
        """One sample of period dt [s]; advances the bias random walk by dt."""
        draws = self.rng.standard_normal(6)
        self.bias = self.bias + self.bias_walk * math.sqrt(dt) * draws[:3]
        return truth + self.bias + (self.noise_density / math.sqrt(2.0 * dt)) * draws[3:]


class HipEncoders:
    """Incremental encoders on the motor shafts, read as hip angle and velocity.

    The count is floor(phi / resolution) of the continuous hip angle (the
    encoders are homed at phi = 0); the reported angle is count x resolution,
    wrapped to (-pi, pi]; the velocity is the count difference over the
    sample period, as an encoder interface measures it.
    """

    def __init__(self, resolution: float):
        self.resolution = resolution
        self.counts = np.zeros(6)

    def reset(self, phi: np.ndarray) -> None:
        self.counts = np.floor(np.asarray(phi) / self.resolution)

    def measure(self, phi: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(angle wrapped to (-pi, pi], velocity) from the continuous hip angles phi."""
        counts = np.floor(np.asarray(phi) / self.resolution)
        velocity = (counts - self.counts) * (self.resolution / dt)
        self.counts = counts
        angle = counts * self.resolution
        return wrap(angle), velocity
