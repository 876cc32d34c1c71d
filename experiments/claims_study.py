"""Claims study: the sensitivity maps that decide the paper's two headline comparisons (issue 13).

    .venv/bin/python experiments/claims_study.py [--out results/claims]

Two sweeps (mjexo.sweep, resumable; written into OUT and run there), the paper's arm, both
exercises, the supervisor monitoring (the paper had none):

  observer map   HAIPC and HIPC, paired, over observer bandwidth (the same at both joints, and
                 mjexo's default 6 w_c = 172/422 rad/s) x velocity-noise level x encoder resolution
                 (exact, 16 bits) x sensor delay (0, 1 tick). Per point: HAIPC's control-MAV
                 reduction against HIPC, the paper's Sections 5.2.1-5.2.2 headline (13.7-17 %).
  switching map  HIPC_SW over switching period x duty (impedance share) x admittance reset (on,
                 off) x the impedance phase's target (theta_r, the admittance's theta_d), beside HAIPC: HIPC_SW's control MAV and its position error (against the
                 never-reset admittance trajectory), and HAIPC's reduction against it (84-96 %).

Writes observer_map.csv, switching_map.csv, one heat-map PNG per map and exercise, and summary.json
(the numbers docs/claims.md quotes). Marked on the maps: the paper's reported value as a contour,
mjexo's defaults, and the operating point of the fitted profile (experiments/paper_fit.toml) when
it exists. Velocity and encoder noise draws use one fixed seed for every point (common random
numbers: the maps are smooth in their parameters, and the same command gives the same numbers).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import pathlib
import shutil
import sys
import tomllib

import numpy as np

from mjexo.arm import load_arm
from mjexo.controllers import ControllerConfig
from mjexo.paper import PAPER_REDUCTIONS, PAPER_TABLES
from mjexo.sweep import load_plan, run_sweep

HERE = pathlib.Path(__file__).resolve().parent
BANDWIDTHS = (3.0, 6.0, 10.0, 20.0, 50.0, 100.0, None)   # rad/s at both joints; None: mjexo's default
VELOCITY_NOISE = (0.0, 0.001, 0.003, 0.01, 0.03)          # rad/s (std)
RESOLUTIONS = (0.0, 2 * math.pi / 2**16)                  # rad: exact, a 16-bit encoder
DELAYS = (0, 1)                                           # sensor delay, ticks of 1 ms
PERIODS_MS = (1, 2, 5, 10, 20, 50, 100)                   # HIPC_SW switching period
DUTIES = (0.1, 0.25, 0.5, 0.75, 0.9)                      # HIPC_SW impedance share of a period
RESETS = (True, False)
TARGETS = ("reference", "desired")                         # HIPC_SW impedance about theta_r or theta_d
SCENARIOS = ("isotonic", "active-assistive")
NOISE_SEED = 1


def default_bandwidth(arm) -> list[float]:
    """mjexo's default observer bandwidth, 6 w_c with w_c = sqrt(Kp / M_ii(q0)), rad/s."""
    return [float(v) for v in ControllerConfig().observer_bandwidth(arm.rest_mass_matrix)]


def _toml_list(values) -> str:
    return "[" + ", ".join(json.dumps(v) if not isinstance(v, list) else _toml_list(v) for v in values) + "]"


def write_sweeps(out: pathlib.Path, arm, duration_s: float | None = None) -> tuple[pathlib.Path, pathlib.Path]:
    """The two sweep files of the study, in OUT (duration_s: shorter exercises, for a quick check)."""
    bandwidths = [[b, b] if b is not None else default_bandwidth(arm) for b in BANDWIDTHS]
    scenario = "" if duration_s is None else f"[scenario]\nduration_s = {duration_s}\n"
    observer = out / "observer.toml"
    observer.write_text(
        "# written by experiments/claims_study.py: HAIPC against HIPC over the sensing the paper leaves open\n"
        'name = "claims-observer"\n'
        f"scenarios = {_toml_list(list(SCENARIOS))}\n"
        'controllers = ["haipc", "hipc"]\nbatch_size = 128\n'
        '[safety]\nmode = "monitor"\n'
        f"[faults]\nseed = {NOISE_SEED}\n" + scenario +
        "[grid]\n"
        f"observer_bandwidth_rad_s = {_toml_list(bandwidths)}\n"
        f'"faults.velocity_noise_rad_s" = {_toml_list(list(VELOCITY_NOISE))}\n'
        f'"faults.encoder_resolution_rad" = {_toml_list(list(RESOLUTIONS))}\n'
        f'"faults.sensor_delay_ticks" = {_toml_list(list(DELAYS))}\n')
    switching = out / "switching.toml"
    switching.write_text(
        "# written by experiments/claims_study.py: HIPC_SW over the switching the paper leaves open\n"
        'name = "claims-switching"\n'
        f"scenarios = {_toml_list(list(SCENARIOS))}\n"
        'controllers = ["hipcsw"]\nbatch_size = 128\n'
        '[safety]\nmode = "monitor"\n' + scenario +
        "[grid]\n"
        f"switch_period_s = {_toml_list([p / 1000 for p in PERIODS_MS])}\n"
        f"switch_duty = {_toml_list(list(DUTIES))}\n"
        f"switch_reset = {_toml_list(list(RESETS)).lower()}\n"
        f"switch_impedance_target = {_toml_list(list(TARGETS))}\n")
    return observer, switching


def _run(sweep_file: pathlib.Path, folder: pathlib.Path) -> list[dict]:
    plan = load_plan(sweep_file)
    manifest = folder / "manifest.json"
    if manifest.exists() and json.loads(manifest.read_text()).get("config_sha256") != plan.sha256:
        shutil.rmtree(folder)  # this script's own sweep, from an older version of the study
    print(f"{sweep_file.name}: {len(plan.episodes)} episodes", file=sys.stderr)
    run_sweep(plan, folder)
    with open(folder / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def _fit_point() -> dict:
    """The fitted profile's values (experiments/paper_fit.toml), or {} before the fit exists."""
    path = HERE / "paper_fit.toml"
    if not path.exists():
        return {}
    raw = tomllib.loads(path.read_text())
    return {**raw.get("controller", {}), **{f"faults.{k}": v for k, v in raw.get("faults", {}).items()}}


def observer_table(rows, joints) -> list[dict]:
    """One record per exercise and grid point: both controllers' MAV and torque MAE, HAIPC's reduction."""
    by = {}
    for r in rows:
        key = (r["scenario"], r[f"observer_bandwidth_rad_s_{joints[0]}"], r["faults.velocity_noise_rad_s"],
               r["faults.encoder_resolution_rad"], r["faults.sensor_delay_ticks"])
        by.setdefault(key, {})[r["controller"]] = r
    out = []
    for (scenario, bw, noise, res, delay), pair in by.items():
        rec = {"scenario": scenario, "bandwidth_rad_s": float(bw), "velocity_noise_rad_s": float(noise),
               "encoder_resolution_rad": float(res), "sensor_delay_ticks": int(float(delay))}
        for j in joints:
            h, i = float(pair["haipc"][f"control_mav_nm_{j}"]), float(pair["hipc"][f"control_mav_nm_{j}"])
            rec[f"mav_haipc_{j}"], rec[f"mav_hipc_{j}"] = h, i
            rec[f"reduction_percent_{j}"] = 100.0 * (i - h) / i
            rec[f"torque_mae_haipc_{j}"] = float(pair["haipc"][f"torque_mae_nm_{j}"])
            rec[f"position_mae_haipc_{j}"] = float(pair["haipc"][f"position_mae_deg_{j}"])
        rec["diverged"] = int(pair["haipc"]["diverged"]) | int(pair["hipc"]["diverged"])
        out.append(rec)
    return out


def switching_table(rows, joints, haipc_mav) -> list[dict]:
    out = []
    for r in rows:
        rec = {"scenario": r["scenario"], "period_ms": round(float(r["switch_period_s"]) * 1000),
               "duty": float(r["switch_duty"]), "reset": json.loads(r["switch_reset"]),
               "target": json.loads(r["switch_impedance_target"])}
        for j in joints:
            mav = float(r[f"control_mav_nm_{j}"])
            rec[f"mav_{j}"] = mav
            rec[f"position_mae_{j}"] = float(r[f"position_mae_deg_{j}"])
            rec[f"position_mae_reference_{j}"] = float(r[f"position_mae_reference_deg_{j}"])
            rec[f"haipc_reduction_percent_{j}"] = 100.0 * (mav - haipc_mav[r["scenario"]][j]) / mav
        rec["diverged"] = int(r["diverged"])
        out.append(rec)
    return out


def _write_csv(path, records):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(records[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(records)


def _heat(ax, grid, xlabels, ylabels, title, contour=None, cmap="RdBu_r", center=None, fmt="{:.0f}", log=False):
    import matplotlib.colors as mcolors
    if log:
        norm = mcolors.LogNorm(vmin=max(np.nanmin(grid), 1e-3), vmax=np.nanmax(grid))
    elif center is not None:
        span = max(np.nanmax(np.abs(grid - center)), 1e-9)
        norm = mcolors.TwoSlopeNorm(vcenter=center, vmin=center - span, vmax=center + span)
    else:
        norm = None
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap, norm=norm)
    for (yi, xi), v in np.ndenumerate(grid):
        ax.text(xi, yi, fmt.format(v), ha="center", va="center", fontsize=6)
    if contour is not None and np.nanmin(grid) < contour < np.nanmax(grid):
        cs = ax.contour(np.arange(grid.shape[1]), np.arange(grid.shape[0]), grid, levels=[contour],
                        colors="k", linewidths=1.5)
        ax.clabel(cs, fmt=lambda v: f"paper {v:g}", fontsize=6)
    ax.set_xticks(range(len(xlabels)), xlabels, fontsize=7)
    ax.set_yticks(range(len(ylabels)), ylabels, fontsize=7)
    ax.set_title(title, fontsize=8)
    return im


def _mark(ax, x, y, label, color):
    from matplotlib.patches import Rectangle
    ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, edgecolor=color, linewidth=2.2))
    ax.text(x, y + 0.32, label, ha="center", va="center", fontsize=6, color=color, fontweight="bold")


def plot_observer(records, joints, scenario, fit, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    bw_labels = [f"{b:g}" if b is not None else "6ω_c" for b in BANDWIDTHS]
    noise_labels = [f"{n:g}" for n in VELOCITY_NOISE]
    combos = [(r, d) for r in RESOLUTIONS for d in DELAYS]
    fig, axes = plt.subplots(len(joints), len(combos), figsize=(4.2 * len(combos), 3.6 * len(joints)), squeeze=False)
    recs = [r for r in records if r["scenario"] == scenario]
    bws = sorted({r["bandwidth_rad_s"] for r in recs if r["bandwidth_rad_s"] in
                  [b for b in BANDWIDTHS if b is not None]})
    paper = dict(zip(joints, PAPER_REDUCTIONS[scenario]["hipc"]))
    for ji, joint in enumerate(joints):
        for ci, (res, delay) in enumerate(combos):
            grid = np.full((len(BANDWIDTHS), len(VELOCITY_NOISE)), np.nan)
            for r in recs:
                if r["encoder_resolution_rad"] != res or r["sensor_delay_ticks"] != delay:
                    continue
                yi = bws.index(r["bandwidth_rad_s"]) if r["bandwidth_rad_s"] in bws else len(BANDWIDTHS) - 1
                grid[yi, VELOCITY_NOISE.index(r["velocity_noise_rad_s"])] = r[f"reduction_percent_{joint}"]
            ax = axes[ji, ci]
            im = _heat(ax, grid, noise_labels, bw_labels,
                       f"{joint}: {'16-bit encoder' if res else 'exact encoder'}, sensor delay {delay} ms",
                       contour=paper[joint], center=0.0)
            ax.set_xlabel("velocity noise σ (rad/s)", fontsize=7)
            ax.set_ylabel("observer bandwidth (rad/s)", fontsize=7)
            if res == 0 and delay == 0:
                _mark(ax, 0, len(BANDWIDTHS) - 1, "mjexo", "tab:purple")
            if fit and _fit_cell(fit, res, delay):
                yi = int(np.argmin([abs(math.log(b) - math.log(fit["bw"])) for b in bws]))
                xi = int(np.argmin([abs(n - fit["noise"]) for n in VELOCITY_NOISE]))
                _mark(ax, xi, yi, "fit", "tab:green")
            fig.colorbar(im, ax=ax, shrink=0.8, label="HAIPC MAV reduction vs HIPC (%)")
    fig.suptitle(f"{scenario}: HAIPC's control-MAV reduction against HIPC (paper: "
                 f"{', '.join(f'{v:g} %' for v in PAPER_REDUCTIONS[scenario]['hipc'])}; black contour)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=85)
    plt.close(fig)


def _fit_cell(fit, res, delay) -> bool:
    """Whether the fitted profile's encoder (exact or not) and sensor delay are this panel's."""
    return (fit.get("res", 0.0) > 0) == (res > 0) and fit.get("delay", 0) == delay


def plot_switching(records, joints, scenario, haipc_mav, fit, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    recs = [r for r in records if r["scenario"] == scenario]
    panels = [(f"mav_{j}", f"HIPC_SW control MAV, {j} (Nm)", PAPER_TABLES[scenario]["hipcsw"]["control_mav_nm"][i])
              for i, j in enumerate(joints)]
    panels += [(f"position_mae_{j}", f"HIPC_SW position MAE, {j} (deg, never-reset θd)",
                PAPER_TABLES[scenario]["hipcsw"]["position_mae_deg"][i]) for i, j in enumerate(joints)]
    rows = [(target, reset) for target in TARGETS for reset in RESETS]
    fig, axes = plt.subplots(len(rows), len(panels), figsize=(4.2 * len(panels), 3.6 * len(rows)), squeeze=False)
    for ri, (target, reset) in enumerate(rows):
        for pi, (key, title, paper) in enumerate(panels):
            grid = np.full((len(DUTIES), len(PERIODS_MS)), np.nan)
            for r in recs:
                if r["reset"] == reset and r["target"] == target:
                    grid[DUTIES.index(r["duty"]), PERIODS_MS.index(r["period_ms"])] = r[key]
            ax = axes[ri, pi]
            im = _heat(ax, grid, [str(p) for p in PERIODS_MS], [f"{d:g}" for d in DUTIES],
                       f"{title}\nimpedance about {'θr' if target == 'reference' else 'θd'}, reset "
                       f"{'on' if reset else 'off'}", contour=paper, cmap="viridis", fmt="{:.2g}", log=True)
            ax.set_xlabel("switching period δ (ms)", fontsize=7)
            ax.set_ylabel("duty n (impedance share)", fontsize=7)
            if not reset and target == "desired":  # mjexo's defaults
                _mark(ax, PERIODS_MS.index(10), DUTIES.index(0.5), "mjexo", "tab:purple")
            if fit and fit.get("reset", True) == reset and fit.get("target", "reference") == target:
                xi = int(np.argmin([abs(math.log(p) - math.log(fit["period_ms"])) for p in PERIODS_MS]))
                yi = int(np.argmin([abs(d - fit["duty"]) for d in DUTIES]))
                _mark(ax, xi, yi, "fit", "tab:red")
            fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"{scenario}: HIPC_SW over its switching (HAIPC's MAV: "
                 f"{', '.join(f'{v:.2f}' for v in haipc_mav)} Nm; black contour: the paper's HIPC_SW value)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=85)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/claims"))
    parser.add_argument("--quick", action="store_true",
                        help="2 s exercises instead of 20 s (a check that the study runs, not its result)")
    args = parser.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    arm = load_arm()
    joints = list(arm.joint_names)
    observer_file, switching_file = write_sweeps(out, arm, 2.0 if args.quick else None)
    observer = observer_table(_run(observer_file, out / "observer"), joints)
    rows = _run(switching_file, out / "switching")
    haipc = {s: [r[f"mav_haipc_{j}"] for j in joints] for r in observer
             for s in [r["scenario"]] if r["bandwidth_rad_s"] > 150 and r["velocity_noise_rad_s"] == 0
             and r["encoder_resolution_rad"] == 0 and r["sensor_delay_ticks"] == 0}
    switching = switching_table(rows, joints, {s: dict(zip(joints, v)) for s, v in haipc.items()})
    _write_csv(out / "observer_map.csv", observer)
    _write_csv(out / "switching_map.csv", switching)

    raw = _fit_point()
    fit = {}
    if raw:
        bw = raw.get("observer_bandwidth_rad_s")
        fit = {"bw": float(np.exp(np.mean(np.log(bw)))) if bw else 200.0,
               "noise": raw.get("faults.velocity_noise_rad_s", 0.0), "res": raw.get("faults.encoder_resolution_rad", 0.0),
               "delay": raw.get("faults.sensor_delay_ticks", 0), "period_ms": 1000 * raw.get("switch_period_s", 0.01),
               "duty": raw.get("switch_duty", 0.5), "reset": raw.get("switch_reset", False),
               "target": raw.get("switch_impedance_target", "desired")}
    pngs = []
    for scenario in SCENARIOS:
        p = out / f"observer_map_{scenario}.png"
        plot_observer(observer, joints, scenario, fit, p)
        q = out / f"switching_map_{scenario}.png"
        plot_switching(switching, joints, scenario, haipc[scenario], fit, q)
        pngs += [p, q]

    summary = {"joints": joints, "haipc_mav_clean": haipc, "observer": {}, "switching": {}}
    for scenario in SCENARIOS:
        recs = [r for r in observer if r["scenario"] == scenario]
        red = {j: [r[f"reduction_percent_{j}"] for r in recs] for j in joints}
        clean = [r for r in recs if r["velocity_noise_rad_s"] == 0 and r["sensor_delay_ticks"] == 0
                 and r["encoder_resolution_rad"] == 0]
        noisy = [r for r in recs if r["velocity_noise_rad_s"] > 0 and r["sensor_delay_ticks"] == 0]
        delayed = [r for r in recs if r["sensor_delay_ticks"] > 0]

        def span(group):
            return {j: [min(r[f"reduction_percent_{j}"] for r in group), max(r[f"reduction_percent_{j}"] for r in group)]
                    for j in joints}
        summary["observer"][scenario] = {
            "reduction_range_percent": {j: [min(v), max(v)] for j, v in red.items()},
            "clean_sensing_reduction_range_percent": span(clean),
            "noisy_reduction_range_percent": span(noisy),
            "delayed_reduction_range_percent": span(delayed),
            "points": len(recs), "diverged": sum(r["diverged"] for r in recs)}
        def switching_summary(srecs):
            return {
                "mav_range_nm": {j: [min(r[f"mav_{j}"] for r in srecs), max(r[f"mav_{j}"] for r in srecs)] for j in joints},
                "position_mae_range_deg": {j: [min(r[f"position_mae_{j}"] for r in srecs),
                                               max(r[f"position_mae_{j}"] for r in srecs)] for j in joints},
                "haipc_reduction_range_percent": {j: [min(r[f"haipc_reduction_percent_{j}"] for r in srecs),
                                                      max(r[f"haipc_reduction_percent_{j}"] for r in srecs)]
                                                  for j in joints},
                "points": len(srecs), "diverged": sum(r["diverged"] for r in srecs)}
        srecs = [r for r in switching if r["scenario"] == scenario]
        summary["switching"][scenario] = switching_summary(srecs)
        for target in TARGETS:
            for reset in RESETS:
                summary["switching"][scenario][f"{target}_reset_{'on' if reset else 'off'}"] = switching_summary(
                    [r for r in srecs if r["target"] == target and r["reset"] == reset])
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for scenario in SCENARIOS:
        o, s = summary["observer"][scenario], summary["switching"][scenario]
        print(f"{scenario}: HAIPC vs HIPC MAV reduction, clean sensing "
              + ", ".join(f"{j} {a:+.1f}..{b:+.1f} %" for j, (a, b) in o["clean_sensing_reduction_range_percent"].items())
              + "; with velocity noise "
              + ", ".join(f"{j} {a:+.1f}..{b:+.1f} %" for j, (a, b) in o["noisy_reduction_range_percent"].items())
              + "; with one tick of sensor delay "
              + ", ".join(f"{j} {a:+.1f}..{b:+.1f} %" for j, (a, b) in o["delayed_reduction_range_percent"].items()))
        print(f"{scenario}: HIPC_SW MAV " + ", ".join(f"{j} {a:.2f}..{b:.2f} Nm" for j, (a, b) in s["mav_range_nm"].items())
              + "; HAIPC's reduction against it "
              + ", ".join(f"{j} {a:+.0f}..{b:+.0f} %" for j, (a, b) in s["haipc_reduction_range_percent"].items()))
        for target in TARGETS:
            for reset in ("on", "off"):
                t = s[f"{target}_reset_{reset}"]
                print(f"   impedance about {target}, reset {reset}: HIPC_SW MAV "
                      + ", ".join(f"{j} {a:.2f}..{b:.2f} Nm" for j, (a, b) in t["mav_range_nm"].items())
                      + "; HAIPC's reduction " + ", ".join(f"{j} {a:+.0f}..{b:+.0f} %"
                                                           for j, (a, b) in t["haipc_reduction_range_percent"].items()))
    print(f"wrote {out / 'observer_map.csv'}, {out / 'switching_map.csv'}, {out / 'summary.json'} and "
          f"{len(pngs)} maps in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
