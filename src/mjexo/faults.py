"""Device faults, injected between the simulated arm and the controller, seeded.

The controller only sees measured joint states and only commands motors; a fault changes one of
the two, never the physics:

  encoder_noise_rad        Gaussian noise (std) on each measured angle
  velocity_noise_rad_s     Gaussian noise (std) on each measured joint speed
  encoder_resolution_rad   quantization of the measured angle (0: none)
  velocity_from_encoder    the measured speed is the backward difference of consecutive measured
                           angles (after their noise and quantization), as a device with only an
                           encoder computes it, instead of the simulator's joint speed
  velocity_filter_hz       a first-order low-pass on that difference, Hz (0: none; at most 500,
                           the 1 kHz loop's Nyquist frequency)
  sensor_delay_ticks       the controller sees the measurement of that many 1 ms ticks ago
  dropout_probability      per tick, the measurement is lost and the last one delivered is reused
  actuator_delay_ticks     the motors apply the command of that many ticks ago (0 Nm before)
  torque_limit_scale       the motors saturate at this fraction of the model's torque limits
  mass_error_fraction      the controller's own model (its gravity compensation and inertias)
                           has every mass and inertia off by this fraction (+0.1: 10 % heavier):
                           a controller model (`--controller-model`) made from the plant's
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

import numba
import numpy as np

from mjexo.bounds import bounded, check_fields
from mjexo.errors import ConfigError
from mjexo.layout import fields


@dataclasses.dataclass(frozen=True)
class FaultConfig:
    seed: int = bounded(0, low=0, integer=True)
    encoder_noise_rad: float = bounded(0.0, unit="rad", low=0)
    velocity_noise_rad_s: float = bounded(0.0, unit="rad/s", low=0)
    encoder_resolution_rad: float = bounded(0.0, unit="rad", low=0)
    velocity_from_encoder: bool = False
    velocity_filter_hz: float = bounded(0.0, unit="Hz", low=0, high=500)  # 500: the loop's Nyquist frequency
    sensor_delay_ticks: int = bounded(0, unit="ticks", low=0, high=1000, integer=True)
    dropout_probability: float = bounded(0.0, low=0, high=1)
    actuator_delay_ticks: int = bounded(0, unit="ticks", low=0, high=1000, integer=True)
    torque_limit_scale: float = bounded(1.0, low=0, high=1, low_open=True)
    mass_error_fraction: float = bounded(0.0, low=-0.9, high=10)
    nan_control_at_s: float | None = bounded(None, unit="s", low=0, high=3600)
    nan_state_at_s: float | None = bounded(None, unit="s", low=0, high=3600)

    @property
    def exact_measurement(self) -> bool:
        """Whether the controller measures the true state (no noise, quantization, delay, dropout)."""
        return (self.encoder_noise_rad == 0 and self.velocity_noise_rad_s == 0 and self.encoder_resolution_rad == 0
                and self.sensor_delay_ticks == 0 and self.dropout_probability == 0 and not self.velocity_from_encoder)

    def velocity_filter_alpha(self, dt: float) -> float:
        """The discrete low-pass's coefficient: 1 - exp(-2 pi f dt), 1 without a filter."""
        return 1.0 - math.exp(-2.0 * math.pi * self.velocity_filter_hz * dt) if self.velocity_filter_hz > 0 else 1.0

    @property
    def random(self) -> bool:
        """Whether this episode draws random numbers."""
        return self.encoder_noise_rad > 0 or self.velocity_noise_rad_s > 0 or self.dropout_probability > 0

    def validate(self) -> None:
        """Raise ConfigError naming the first bad key (its range: the field's metadata)."""
        check_fields(self, "faults.")
        if self.velocity_filter_hz > 0 and not self.velocity_from_encoder:
            raise ConfigError("faults.velocity_filter_hz filters the encoder's differentiated angle: it needs "
                              "faults.velocity_from_encoder = true")


class FaultNoise:
    """The random draws of a batch, block by block.

    `block(n)` returns noise (nbatch, n, ndof, 2), standard normal (angle, speed), and dropout
    uniforms (nbatch, n); episodes without random faults get zeros (and never drop)."""

    def __init__(self, faults: Sequence[FaultConfig], ndof: int):
        self.ndof = ndof
        self.generators = [np.random.default_rng(f.seed) if f.random else None for f in faults]
        self._random = None  # the (episode, generator) pairs that draw, listed once per reseed

    def reseed(self, i: int, faults: FaultConfig) -> None:
        """Episode i starts afresh with these faults' generator (an environment's reset)."""
        self.generators[i] = np.random.default_rng(faults.seed) if faults.random else None
        self._quiet = self._random = None

    def block(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        if self._random is None:
            self._random = [(i, g) for i, g in enumerate(self.generators) if g is not None]
        random = self._random
        if not random:  # nothing drawn: the same zeros every block (read-only in the loop)
            cached = getattr(self, "_quiet", None)
            if cached is None or cached[0].shape[1] != n:
                cached = self._quiet = (np.zeros((len(self.generators), n, self.ndof, 2)),
                                        np.ones((len(self.generators), n)))
            return cached
        noise = np.zeros((len(self.generators), n, self.ndof, 2))
        uniform = np.ones((len(self.generators), n))
        for i, g in random:
            noise[i] = g.standard_normal((n, self.ndof, 2))
            uniform[i] = g.random(n)
        return noise, uniform


SENSOR = fields("theta", "theta_dot", "raw_theta", "speed")
"""Columns of the last delivered measurement (the delay line has the first two): the angle and
speed delivered, the last angle read (before the delay: what the encoder differentiator holds)
and the differentiator's filtered speed."""
SENSING = ("encoder_noise", "velocity_noise", "resolution", "velocity_from_angle", "velocity_alpha")
"""The per-joint sensing parameters, consecutive columns of the loop's per-joint floats (loop.JF)."""
SENSING_COLUMN = fields(*SENSING)


@numba.njit(cache=True, nogil=True, inline="always")
def sense(k, n, theta, theta_dot, params, base, dt, noise, dropped, delay, history, last, meas):
    """The measurement the controller receives at tick k (noise, quantization, a differentiated
    encoder, delay, dropout).

    Args:
      theta, theta_dot: (ndof,) the true joint state.
      params: (ndof, ncol) per-joint floats whose columns base + SENSING_COLUMN.* are the fault sizes (`SENSING`).
      noise: (nblock, ndof, 2) this block's standard normal draws, n: this tick's row;
        dropped: the measurement is lost.
      delay: the sensor delay in ticks; history: (delay + 1, ndof, 2) delay line; last:
        (ndof, len(SENSOR)) the last measurement delivered and the differentiator (updated).
      meas: (ndof, len(MEAS)) output: its [theta, theta'] columns (controllers.spec.MEAS).
    """
    write, read = (k % (delay + 1), (k + 1) % (delay + 1)) if delay > 0 else (0, 0)  # no modulo without a delay
    for j in range(theta.shape[0]):
        th = theta[j] + params[j, base + SENSING_COLUMN.encoder_noise] * noise[n, j, 0]
        resolution = params[j, base + SENSING_COLUMN.resolution]
        if resolution > 0.0:
            th = math.floor(th / resolution + 0.5) * resolution
        if params[j, base + SENSING_COLUMN.velocity_from_angle] != 0.0:  # the encoder's backward difference, filtered
            speed = last[j, SENSOR.speed] + params[j, base + SENSING_COLUMN.velocity_alpha] * (
                (th - last[j, SENSOR.raw_theta]) / dt - last[j, SENSOR.speed])
            last[j, SENSOR.speed], last[j, SENSOR.raw_theta] = speed, th
        else:
            speed = theta_dot[j]
        thd = speed + params[j, base + SENSING_COLUMN.velocity_noise] * noise[n, j, 1]
        history[write, j, SENSOR.theta], history[write, j, SENSOR.theta_dot] = th, thd
        if not dropped:
            last[j, SENSOR.theta] = history[read, j, SENSOR.theta]
            last[j, SENSOR.theta_dot] = history[read, j, SENSOR.theta_dot]
        meas[j, 0], meas[j, 1] = last[j, SENSOR.theta], last[j, SENSOR.theta_dot]


@numba.njit(cache=True, nogil=True, inline="always")
def actuate(k, tau, delay, history, nan_at, out):
    """The torque the motors apply at tick k: the command of `delay` ticks ago (0 Nm before), or
    NaN at the injected software fault's tick. tau, out: (ndof,); history: (delay + 1, ndof)."""
    slot = k % (delay + 1) if delay > 0 else 0
    for j in range(tau.shape[0]):
        history[slot, j] = tau[j]
        if delay == 0:
            out[j] = tau[j]
        elif k >= delay:
            out[j] = history[(k + 1) % (delay + 1), j]
        else:
            out[j] = 0.0
        if k == nan_at:
            out[j] = np.nan
