"""Figures of the kinds of the paper's Figures 5-16, one PNG per kind and exercise.

  angles            theta_r, theta_d and theta per controller        (Figures 5, 11)
  position_errors   theta_d - theta                                   (Figures 6, 12)
  human_torque      applied tau_ext and the ESO estimates             (Figures 7, 13)
  torque_errors     tau_hat - tau_ext                                 (Figures 8, 14)
  control_torques   tau - tau_G, the motor torque without gravity     (Figures 9, 15)
  adaptive_gains    HAIPC's D_hat and K_hat                            (Figures 10, 16)

Active-mode windows (human torque on) are shaded, with a legend entry. HAIPC is drawn on top,
solid, the others dashed and dotted (HAIPC and HIPC often coincide). The control torques get a
second column zoomed on the steady state after the first second, where the paper's headline
difference lives (the start-up transient of tens of Nm would set the scale otherwise).
"""

from __future__ import annotations

import pathlib

import numpy as np

from mjexo.simulate import BatchResult

COLORS = {"haipc": "tab:blue", "hipc": "tab:orange", "hipcsw": "tab:green"}
STYLES = {"haipc": ("-", 3), "hipc": ("--", 2), "hipcsw": (":", 1)}  # linestyle, z-order
LABELS = {"haipc": "HAIPC", "hipc": "HIPC", "hipcsw": "HIPC_SW"}


def _shade(ax, t, tau_human):
    """Shade the ticks where the human applies torque (active mode), labelled once."""
    active = np.any(tau_human != 0, axis=-1).astype(int)
    change = np.flatnonzero(np.diff(np.concatenate([[0], active, [0]])))
    for n, (a, b) in enumerate(zip(change[::2], change[1::2])):
        ax.axvspan(t[a], t[b - 1], color="0.9", zorder=0, label="human torque on" if n == 0 else None)


def _save_atomic(fig, path: pathlib.Path) -> None:
    tmp = path.with_name(path.name + ".partial")
    fig.savefig(tmp, dpi=110, format="png")
    tmp.replace(path)


def write_figures(result: BatchResult, out_dir: pathlib.Path) -> list[pathlib.Path]:
    """Write all figures for every scenario of a recorded comparison batch; returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if result.traces is None:
        raise ValueError("figures need a batch run with record=True")
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tr = result.traces
    t = result.time_s
    joints = result.joint_names
    by_scenario: dict[str, dict[str, int]] = {}
    for i, name in enumerate(result.names):
        scenario, controller = name.split("/")
        by_scenario.setdefault(scenario, {})[controller] = i

    def signal(kind, i):
        if kind == "angles":
            return np.degrees(tr["q"][i]), "angle (deg)"
        if kind == "position_errors":
            return np.degrees(tr["q_desired"][i] - tr["q"][i]), "theta_d - theta (deg)"
        if kind == "human_torque":
            return tr["tau_hat"][i], "interaction torque (Nm)"
        if kind == "torque_errors":
            return tr["tau_hat"][i] - tr["tau_human"][i], "tau_hat - tau_ext (Nm)"
        if kind == "control_torques":
            return tr["tau"][i] - tr["tau_gravity"][i], "tau - tau_G (Nm)"
        raise KeyError(kind)

    written = []
    for scenario, ctrls in by_scenario.items():
        first = next(iter(ctrls.values()))
        for kind in ("angles", "position_errors", "human_torque", "torque_errors", "control_torques"):
            zoom = kind == "control_torques"
            ncol = 2 if zoom else 1
            fig, axes = plt.subplots(len(joints), ncol, figsize=(9 * ncol, 2.6 * len(joints)), sharex="col", squeeze=False)
            for jj in range(len(joints)):
                for col in range(ncol):
                    ax = axes[jj, col]
                    _shade(ax, t, tr["tau_human"][first])
                    if kind == "angles":
                        ax.plot(t, np.degrees(tr["q_reference"][first][:, jj]), "k--", lw=1, label="reference theta_r")
                    if kind == "human_torque":
                        ax.plot(t, tr["tau_human"][first][:, jj], "k--", lw=1, label="applied tau_ext")
                    steady = []
                    for ctrl, i in ctrls.items():
                        y, ylabel = signal(kind, i)
                        style, z = STYLES.get(ctrl, ("-.", 1))
                        lw = (0.6 if zoom else 1.2) * (1.6 if ctrl == "haipc" else 1.0)
                        ax.plot(t, y[:, jj], style, color=COLORS.get(ctrl), lw=lw, zorder=z, label=LABELS.get(ctrl, ctrl))
                        steady.append(y[t >= 1.0, jj])
                    if col == 1:  # the steady state after the start-up transient
                        v = np.concatenate(steady)
                        v = v[np.isfinite(v)]
                        if v.size:
                            lo, hi = np.percentile(v, [0.5, 99.5])
                            pad = 0.1 * max(hi - lo, 1e-3)
                            ax.set_ylim(lo - pad, hi + pad)
                            ax.set_xlim(1.0, t[-1])
                        ax.set_title(f"{joints[jj]}, zoomed after 1 s", fontsize=10)
                    else:
                        ax.set_title(f"{joints[jj]}", fontsize=10)
                    ax.set_ylabel(ylabel)
                    ax.grid(alpha=0.3)
            axes[0, 0].legend(fontsize=8, ncol=5, loc="best")
            for col in range(ncol):
                axes[-1, col].set_xlabel("time (s)")
            fig.suptitle(f"{scenario}: {kind.replace('_', ' ')}")
            fig.tight_layout()
            path = out_dir / f"{scenario}_{kind}.png"
            _save_atomic(fig, path)
            plt.close(fig)
            written.append(path)
        if "haipc" in ctrls:
            i = ctrls["haipc"]
            fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
            for ax, key, label in ((axes[0], "damping", "D_hat (Nm s/rad)"), (axes[1], "stiffness", "K_hat (Nm/rad)")):
                _shade(ax, t, tr["tau_human"][i])
                for jj, joint in enumerate(joints):
                    ax.plot(t, tr[key][i][:, jj], label=joint)
                ax.set_ylabel(label)
                ax.grid(alpha=0.3)
                ax.legend(fontsize=8)
            axes[-1].set_xlabel("time (s)")
            fig.suptitle(f"{scenario}: HAIPC adaptive impedance parameters")
            fig.tight_layout()
            path = out_dir / f"{scenario}_adaptive_gains.png"
            _save_atomic(fig, path)
            plt.close(fig)
            written.append(path)
    return written
