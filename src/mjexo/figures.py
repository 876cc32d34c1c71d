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


def _pyplot():
    """matplotlib's pyplot on the Agg backend (files only, no display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save_atomic(fig, path: pathlib.Path) -> None:
    tmp = path.with_name(path.name + ".partial")
    fig.savefig(tmp, dpi=110, format="png")
    tmp.replace(path)


def write_figures(result: BatchResult, out_dir: pathlib.Path) -> list[pathlib.Path]:
    """Write all figures for every scenario of a recorded comparison batch; returns the paths."""
    plt = _pyplot()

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


def sweep_figures(results_csv: pathlib.Path, grid_keys: list[str], out: pathlib.Path) -> list[pathlib.Path]:
    """A figure of each per-joint metric of a sweep over its grid, written into `out/figures/`.

    One grid key: the metric against the key's values, a line per scenario x controller, a panel
    per joint. Two or more: a heat map over the first two keys per scenario x controller (rows) and
    joint (columns). Each point is the mean over the episodes that share it (random draws, seeds,
    the other grid keys); a vector value (kp = [600, 570]) is one category, shown as written.
    Returns the PNGs written (none for a sweep without a grid).
    """
    import csv

    plt = _pyplot()

    if not grid_keys:
        return []
    with open(results_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return []
    header = list(rows[0])
    joints = [c[len("position_mae_deg_"):] for c in header if c.startswith("position_mae_deg_")]
    metrics = [c[:-len(joints[0]) - 1] for c in header if joints and c.endswith("_" + joints[0])
               and all(c[:-len(joints[0])] + j in header for j in joints)]

    def value(row, key):
        cols = [key] if key in row else [f"{key}_{j}" for j in joints if f"{key}_{j}" in row]
        return ", ".join(row[c] for c in cols)
    axes_values = {k: list(dict.fromkeys(value(r, k) for r in rows)) for k in grid_keys[:2]}
    groups = list(dict.fromkeys((r["scenario"], r["controller"]) for r in rows))
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for metric in metrics:
        cells: dict = {}
        for r in rows:
            coord = tuple(value(r, k) for k in grid_keys[:2])
            for j in joints:
                text = r.get(f"{metric}_{j}", "")
                try:
                    v = float(text)
                except ValueError:
                    continue
                cells.setdefault((r["scenario"], r["controller"], j, coord), []).append(v)
        if not cells:
            continue
        mean = {k: float(np.nanmean(v)) if np.isfinite(v).any() else np.nan for k, v in cells.items()}
        if len(grid_keys) == 1:
            fig, axs = plt.subplots(1, len(joints), figsize=(5 * len(joints), 3.6), squeeze=False)
            xs = axes_values[grid_keys[0]]
            for a, j in zip(axs[0], joints):
                for scenario, ctrl in groups:
                    ys = [mean.get((scenario, ctrl, j, (x,)), np.nan) for x in xs]
                    a.plot(range(len(xs)), ys, marker="o", label=f"{scenario} / {LABELS.get(ctrl, ctrl)}",
                           color=COLORS.get(ctrl))
                a.set_xticks(range(len(xs)), xs, rotation=20)
                a.set_xlabel(grid_keys[0])
                a.set_ylabel(metric)
                a.set_title(j)
                a.grid(alpha=0.3)
            axs[0][-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        else:
            xs, ys = axes_values[grid_keys[0]], axes_values[grid_keys[1]]
            fig, axs = plt.subplots(len(groups), len(joints), figsize=(4.2 * len(joints), 3.2 * len(groups)),
                                    squeeze=False)
            for gi, (scenario, ctrl) in enumerate(groups):
                for ji, j in enumerate(joints):
                    a = axs[gi][ji]
                    img = np.array([[mean.get((scenario, ctrl, j, (x, y)), np.nan) for x in xs] for y in ys])
                    im = a.imshow(img, origin="lower", aspect="auto", cmap="viridis")
                    a.set_xticks(range(len(xs)), xs, rotation=20, fontsize=7)
                    a.set_yticks(range(len(ys)), ys, fontsize=7)
                    a.set_xlabel(grid_keys[0])
                    a.set_ylabel(grid_keys[1])
                    a.set_title(f"{scenario} / {LABELS.get(ctrl, ctrl)}, {j}", fontsize=9)
                    fig.colorbar(im, ax=a, label=metric)
            if len(grid_keys) > 2:
                fig.text(0.01, 0.005, f"mean over {', '.join(grid_keys[2:])} and draws", fontsize=8)
        fig.suptitle(f"{metric} over the sweep's grid")
        fig.tight_layout()
        path = folder / f"{metric}.png"
        _save_atomic(fig, path)
        plt.close(fig)
        written.append(path)
    return written


def tune_convergence(history: list[tuple[int, float]], start_cost: float, path: pathlib.Path) -> pathlib.Path:
    """The tuning's best cost per generation (and the starting gains' cost) as a PNG."""
    plt = _pyplot()

    fig, ax = plt.subplots(figsize=(6, 3.6))
    gens = [g for g, _ in history]
    ax.plot(gens, [c for _, c in history], marker="o", label="best so far")
    ax.axhline(start_cost, color="0.5", ls="--", label="starting gains")
    ax.set_xlabel("generation")
    ax.set_ylabel("cost J")
    ax.set_yscale("log" if min(c for _, c in history) > 0 else "linear")
    ax.set_title("mjexo tune: convergence")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save_atomic(fig, path)
    plt.close(fig)
    return path
