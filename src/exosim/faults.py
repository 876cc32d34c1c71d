"""Device faults, injected between the simulated arm and the controller, seeded.

The controller only sees measured joint states and only commands motors; a fault changes one of
the two, never the physics:

  encoder_noise_rad        Gaussian noise (std) on each measured angle
  velocity_noise_rad_s     Gaussian noise (std) on each measured joint speed
  encoder_resolution_rad   quantization of the measured angle (0: none)
  sensor_delay_ticks       the controller sees the measurement of that many 1 ms ticks ago
  dropout_probability      per tick, the measurement is lost and the last one delivered is reused
  actuator_delay_ticks     the motors apply the command of that many ticks ago (0 Nm before)
  torque_limit_scale       the motors saturate at this fraction of the model's torque limits
  mass_error_fraction      the controller's own model (its gravity compensation and inertias)
                           has every mass and inertia off by this fraction (+0.1: 10 % heavier)
  nan_control_at_s         at this time the motor command becomes NaN (a software fault)
  nan_state_at_s           at this time the physics state becomes NaN (a numerical fault)

With faults, the controller's model terms (gravity, inertia), its observer, its PD and the
safety supervisor all use the measured state; the metrics use the true one. The random draws of
an episode come from its own generator, seeded by `seed` alone, so an episode's faults do not
depend on the batch it runs in.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from exosim.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class FaultConfig:
    seed: int = 0
    encoder_noise_rad: float = 0.0
    velocity_noise_rad_s: float = 0.0
    encoder_resolution_rad: float = 0.0
    sensor_delay_ticks: int = 0
    dropout_probability: float = 0.0
    actuator_delay_ticks: int = 0
    torque_limit_scale: float = 1.0
    mass_error_fraction: float = 0.0
    nan_control_at_s: float | None = None
    nan_state_at_s: float | None = None

    @property
    def random(self) -> bool:
        """Whether this episode draws random numbers."""
        return self.encoder_noise_rad > 0 or self.velocity_noise_rad_s > 0 or self.dropout_probability > 0

    def validate(self) -> None:
        def number(name, lo=0.0, hi=math.inf, lo_open=False):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < lo or v > hi or (lo_open and v == lo):
                raise ConfigError(f"faults.{name} must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {v!r}")
        for name in ("encoder_noise_rad", "velocity_noise_rad_s", "encoder_resolution_rad"):
            number(name)
        number("dropout_probability", 0.0, 1.0)
        number("torque_limit_scale", 0.0, 1.0, lo_open=True)
        number("mass_error_fraction", -0.9, 10.0)
        for name in ("sensor_delay_ticks", "actuator_delay_ticks", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0 or (name != "seed" and v > 1000):
                raise ConfigError(f"faults.{name} must be an integer in [0, {1000 if name != 'seed' else 'inf'}], got {v!r}")
        for name in ("nan_control_at_s", "nan_state_at_s"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                                  or not 0 <= v <= 3600):
                raise ConfigError(f"faults.{name} must be a time in [0, 3600] s, got {v!r}")


class FaultNoise:
    """The random draws of a batch, block by block, identical for both engines.

    `block(n)` returns noise (nbatch, n, ndof, 2), standard normal (angle, speed), and dropout
    uniforms (nbatch, n); episodes without random faults get zeros (and never drop)."""

    def __init__(self, faults: Sequence[FaultConfig], ndof: int):
        self.ndof = ndof
        self.generators = [np.random.default_rng(f.seed) if f.random else None for f in faults]

    def block(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        noise = np.zeros((len(self.generators), n, self.ndof, 2))
        uniform = np.ones((len(self.generators), n))
        for i, g in enumerate(self.generators):
            if g is not None:
                noise[i] = g.standard_normal((n, self.ndof, 2))
                uniform[i] = g.random(n)
        return noise, uniform


class Sensing:
    """Measurement and actuation faults for a batch, in numpy (the reference engine's; the
    compiled kernel implements the same steps inline, in the same order)."""

    def __init__(self, faults: Sequence[FaultConfig], theta0: np.ndarray, theta_dot0: np.ndarray, dt: float):
        n, ndof = theta0.shape
        col = lambda name: np.array([[getattr(f, name)] for f in faults], dtype=float)  # noqa: E731
        self.encoder, self.velocity = col("encoder_noise_rad"), col("velocity_noise_rad_s")
        self.resolution, self.dropout = col("encoder_resolution_rad"), col("dropout_probability")[:, 0]
        self.mass_scale = 1.0 + col("mass_error_fraction")
        self.sensor_delay = np.array([f.sensor_delay_ticks for f in faults])
        self.actuator_delay = np.array([f.actuator_delay_ticks for f in faults])
        self.nan_control = np.array([-1 if f.nan_control_at_s is None else round(f.nan_control_at_s / dt) for f in faults])
        self.nan_state = np.array([-1 if f.nan_state_at_s is None else round(f.nan_state_at_s / dt) for f in faults])
        self.rows = np.arange(n)
        self.history = np.empty((n, self.sensor_delay.max() + 1, ndof, 2))
        self.history[..., 0], self.history[..., 1] = theta0[:, None], theta_dot0[:, None]
        self.last = np.stack([theta0, theta_dot0], -1)
        self.commands = np.zeros((n, self.actuator_delay.max() + 1, ndof))

    def measure(self, k: int, theta, theta_dot, noise, uniform):
        """Measured (theta, theta') at tick k from the true ones, (nbatch, ndof) each; noise
        (nbatch, ndof, 2) and uniform (nbatch,) are this tick's draws (FaultNoise)."""
        th = theta + self.encoder * noise[..., 0]
        thd = theta_dot + self.velocity * noise[..., 1]
        with np.errstate(all="ignore"):
            th = np.where(self.resolution > 0, np.floor(th / self.resolution + 0.5) * self.resolution, th)
        d = self.sensor_delay
        self.history[self.rows, k % (d + 1)] = np.stack([th, thd], -1)
        out = self.history[self.rows, np.where(d > 0, (k + 1) % (d + 1), 0)]
        out = np.where((uniform < self.dropout)[:, None, None], self.last, out)
        self.last = out
        return out[..., 0], out[..., 1]

    def actuate(self, k: int, tau):
        """The torque the motors apply at tick k for the commands so far, (nbatch, ndof)."""
        a = self.actuator_delay
        self.commands[self.rows, k % (a + 1)] = tau
        delayed = np.where((k >= a)[:, None], self.commands[self.rows, (k + 1) % (a + 1)], 0.0)
        out = np.where((a > 0)[:, None], delayed, tau)
        return np.where((self.nan_control == k)[:, None], np.nan, out)
