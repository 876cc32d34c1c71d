"""The two exercises of Section 5: the reference theta_r(t) and the human's torque tau_ext(t).

Case I, isotonic (Section 5.2.1, Eq. 47): a step of the reference at t = 0 to 0.55 rad (shoulder)
and 0.75 rad (elbow) from the horizontal rest pose; the human applies 3 Nm on [7, 9) s and
2.25 Nm on [14, 16) s, the same torque at every joint, 20 s in all.

Case II, active-assistive (Section 5.2.2): a sinusoidal reference, the human applying 2 Nm and
1.5 Nm. The paper gives neither the sinusoid's amplitude nor its period, and its text ("returned to
the passive mode at 10 s") and figures (shaded 6-8 s and 14-16 s) disagree on the first window.
exosim's choices (docs/fidelity.md): theta_r = A (1 - cos(2 pi t / T)) / 2 with the amplitudes of
Case I, so that the arm swings up from rest and back within the paper's 0-60 degree range, T = 8 s,
and torque windows [6, 8) s and [14, 16) s as the figures shade them. All are overridable.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Sequence

import numpy as np

from exosim.errors import ConfigError


MAX_DURATION_S = 3600.0
"""An hour of exercise: longer episodes are refused as a likely mistake."""

DISTAL_REFERENCE_RAD = 0.30
"""Case I step / Case II amplitude of joints past the elbow (exosim's choice)."""


class ScenarioName(enum.Enum):
    ISOTONIC = "isotonic"
    ACTIVE_ASSISTIVE = "active-assistive"

    @classmethod
    def parse(cls, name: str) -> "ScenarioName":
        for s in cls:
            if s.value == str(name).lower():
                return s
        raise ConfigError(f"unknown scenario '{name}' (choose from {', '.join(s.value for s in cls)})")


@dataclasses.dataclass(frozen=True)
class TorqueWindow:
    """The human applies `torque_nm` (one value for every joint, or one per joint) on [start, end)."""

    start_s: float
    end_s: float
    torque_nm: float | tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """An exercise: theta_r(t) = step + sine_amplitude (1 - cos(2 pi t / T)) / 2, and torque windows.

    Per-joint fields take one value per joint. Angles are from the horizontal (Eq. 4).
    """

    name: str
    duration_s: float = 20.0
    step_rad: tuple[float, ...] = (0.0, 0.0)            # reference step applied at t = 0
    sine_amplitude_rad: tuple[float, ...] = (0.0, 0.0)  # peak-to-peak swing of the sinusoid
    sine_period_s: float = 8.0
    human_torque: tuple[TorqueWindow, ...] = ()
    initial_angle_rad: tuple[float, ...] = (0.0, 0.0)
    human_torque_scale: float = 1.0                     # multiplies every window's torque

    @property
    def ndof(self) -> int:
        return len(self.step_rad)

    def validate(self, ndof: int) -> None:
        for field in ("step_rad", "sine_amplitude_rad", "initial_angle_rad"):
            v = np.asarray(getattr(self, field), dtype=float)
            if v.shape != (ndof,):
                raise ConfigError(f"scenario.{field} must have {ndof} values (one per joint), got {v.size}")
            if not np.all(np.isfinite(v)):
                raise ConfigError(f"scenario.{field} must be finite, got {v.tolist()}")
        if not (math.isfinite(self.duration_s) and 0 < self.duration_s <= MAX_DURATION_S):
            raise ConfigError(f"scenario.duration_s must be in (0, {MAX_DURATION_S:g}] s, got {self.duration_s!r}")
        if not math.isfinite(self.human_torque_scale):
            raise ConfigError(f"scenario.human_torque_scale must be finite, got {self.human_torque_scale!r}")
        if not (math.isfinite(self.sine_period_s) and self.sine_period_s > 0):
            raise ConfigError(f"scenario.sine_period_s must be a positive number, got {self.sine_period_s!r}")
        for w in self.human_torque:
            tq = np.atleast_1d(np.asarray(w.torque_nm, dtype=float))
            if tq.size not in (1, ndof) or not np.all(np.isfinite(tq)):
                raise ConfigError(f"scenario.human_torque: torque must be 1 or {ndof} finite values, got {tq.tolist()}")
            if not (math.isfinite(w.start_s) and math.isfinite(w.end_s) and w.start_s < w.end_s):
                raise ConfigError(f"scenario.human_torque: window [{w.start_s}, {w.end_s}) is empty or not finite")


def paper_scenario(name: ScenarioName | str, ndof: int = 2) -> Scenario:
    """Case I or Case II with the paper's values (and exosim's choices where the paper is silent).

    For an arm with more joints than the paper's two, the joints past the elbow (a wrist) get a
    reference of 0.30 rad (17 degrees of wrist flexion, inside a first-stage rehabilitation range);
    an arm with one joint gets the shoulder's. See docs/fidelity.md.
    """
    name = ScenarioName.parse(name) if isinstance(name, str) else name
    pad = lambda v: (tuple(v) + (DISTAL_REFERENCE_RAD,) * max(0, ndof - len(v)))[:ndof]  # noqa: E731
    zeros = (0.0,) * ndof
    if name is ScenarioName.ISOTONIC:
        return Scenario(name=name.value, step_rad=pad((0.55, 0.75)), sine_amplitude_rad=zeros,
                        human_torque=(TorqueWindow(7.0, 9.0, 3.0), TorqueWindow(14.0, 16.0, 2.25)),
                        initial_angle_rad=zeros)
    return Scenario(name=name.value, step_rad=zeros, sine_amplitude_rad=pad((0.55, 0.75)), sine_period_s=8.0,
                    human_torque=(TorqueWindow(6.0, 8.0, 2.0), TorqueWindow(14.0, 16.0, 1.5)),
                    initial_angle_rad=zeros)


class ScenarioBatch:
    """Per-episode scenario parameters as arrays, evaluated at a tick for the whole batch."""

    def __init__(self, scenarios: Sequence[Scenario], ndof: int, dt: float):
        for s in scenarios:
            s.validate(ndof)
        self.dt = dt
        self.step = np.array([s.step_rad for s in scenarios], dtype=float)
        self.amplitude = np.array([s.sine_amplitude_rad for s in scenarios], dtype=float)
        self.omega = np.array([[2 * math.pi / s.sine_period_s] for s in scenarios])
        self.initial = np.array([s.initial_angle_rad for s in scenarios], dtype=float)
        nwin = max((len(s.human_torque) for s in scenarios), default=0)
        n = len(scenarios)
        # windows as integer tick ranges [start, end), so membership is exact at 1 kHz
        self.win_start = np.zeros((n, nwin), dtype=np.int64)
        self.win_end = np.zeros((n, nwin), dtype=np.int64)
        self.win_torque = np.zeros((n, nwin, ndof))
        for i, s in enumerate(scenarios):
            for w, win in enumerate(s.human_torque):
                self.win_start[i, w] = round(win.start_s / dt)
                self.win_end[i, w] = round(win.end_s / dt)
                self.win_torque[i, w] = s.human_torque_scale * np.broadcast_to(
                    np.asarray(win.torque_nm, dtype=float), (ndof,))
        self.nstep = np.array([round(s.duration_s / dt) for s in scenarios])

    def reference(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """theta_r and theta_r' at tick k, each (nbatch, ndof)."""
        phase = self.omega * (k * self.dt)
        half = 0.5 * self.amplitude
        return self.step + half * (1.0 - np.cos(phase)), half * self.omega * np.sin(phase)

    def human_torque(self, k: int) -> np.ndarray:
        """tau_ext at tick k, (nbatch, ndof) Nm."""
        active = (self.win_start <= k) & (k < self.win_end)
        return np.einsum("nw,nwj->nj", active.astype(float), self.win_torque)
