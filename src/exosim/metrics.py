"""The metrics of Tables 3 and 4, accumulated online so long batches keep no traces.

Per episode and joint, over every 1 ms tick of the episode:
  position_mae_deg   mean |theta - theta_d|, degrees (tracking of the desired trajectory)
  torque_mae_nm      mean |tau_hat - tau_ext|, Nm (ESO estimate against the applied human torque)
  control_mav_nm     mean |tau - tau_G|, Nm (motor torque without the gravity compensator)
and, beyond the tables: the share of ticks at a torque limit, the share of ticks at which the
Section 4.4 stability condition holds, and the share of ticks at which the safety supervisor saw
each kind of breach (range of motion, joint speed, interaction torque; exosim.safety).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class MetricAccumulator:
    """Running sums over a batch; arrays (nbatch, ndof)."""

    nbatch: int
    ndof: int

    def __post_init__(self):
        shape = (self.nbatch, self.ndof)
        self.position_abs = np.zeros(shape)
        self.torque_abs = np.zeros(shape)
        self.control_abs = np.zeros(shape)
        self.saturated = np.zeros(shape)
        self.stable = np.zeros(shape)
        self.breach = {kind: np.zeros(shape) for kind in ("range", "speed", "interaction")}
        self.count = np.zeros((self.nbatch, 1))

    def add(self, valid, theta, theta_d, tau_hat, tau_human, tau, tau_gravity, saturated, stable, breach) -> None:
        """Accumulate one tick for the episodes where `valid` (nbatch, 1) is true; `breach`
        (nbatch, ndof) holds exosim.safety.Breach codes."""
        w = valid.astype(float)
        self.position_abs += w * np.abs(theta - theta_d)
        self.torque_abs += w * np.abs(tau_hat - tau_human)
        self.control_abs += w * np.abs(tau - tau_gravity)
        self.saturated += w * saturated
        self.stable += w * stable
        for code, kind in enumerate(("range", "speed", "interaction"), start=1):
            self.breach[kind] += w * (breach == code)
        self.count += w

    def result(self) -> dict[str, np.ndarray]:
        """Per-episode, per-joint metrics, each (nbatch, ndof)."""
        return metrics_from_sums(self.count, self.position_abs, self.torque_abs, self.control_abs,
                                 self.saturated, self.stable, self.breach)


def metrics_from_sums(count, position_abs, torque_abs, control_abs, saturated, stable, breach) -> dict:
    """The metrics from running sums over `count` ticks (broadcastable to (nbatch, ndof)); `breach`
    maps a breach kind to its tick count. Shared by both engines."""
    n = np.maximum(count, 1.0)
    return {
        "position_mae_deg": np.degrees(position_abs / n),
        "torque_mae_nm": torque_abs / n,
        "control_mav_nm": control_abs / n,
        "saturation_fraction": saturated / n,
        "stability_fraction": stable / n,
        **{f"{kind}_breach_fraction": v / n for kind, v in breach.items()},
    }


def reduction_percent(baseline: np.ndarray, value: np.ndarray) -> np.ndarray:
    """The paper's percentage reduction of `value` against `baseline`: 100 (b - v) / b."""
    return 100.0 * (np.asarray(baseline) - np.asarray(value)) / np.asarray(baseline)
