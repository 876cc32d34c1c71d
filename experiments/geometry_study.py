"""Geometry study: the three controllers across a cohort of adult arms, as one sweep.

    .venv/bin/python experiments/geometry_study.py [--out results/geometry] [--dof 2]

Generates one arm per cohort member with `mjexo model` (de Leva 1996 segments + exoskeleton links),
runs both exercises with HAIPC, HIPC and HIPC_SW on every arm as one sweep (default gains: the
paper's, scaled by each joint's effective inertia), with the impedance scaled the same way
(`impedance_scaling = "inertia"`, the default) and as the paper writes it for every joint
(`"none"`), then writes a table (table.md, table.csv) and a
plot (metrics_vs_stature.png) of how each metric moves with arm size.

The cohort: women and men near the 5th, 50th and 95th percentiles of adult stature, each with a
body mass near the median for that stature (round values close to the US adult anthropometric
reference data, CDC NHANES 2015-2018; replace them with your own cohort's). They only set the arm's
size; nothing here is fitted.
"""

from __future__ import annotations

import argparse
import csv
import json
import pathlib
import shutil
import sys

import numpy as np

from mjexo.anthropometry import write_model
from mjexo.sweep import load_plan, run_sweep

COHORT = [  # (label, sex, stature m, body mass kg)
    ("F05", "female", 1.52, 52.0), ("F50", "female", 1.62, 66.0), ("F95", "female", 1.73, 85.0),
    ("M05", "male", 1.64, 62.0), ("M50", "male", 1.76, 82.0), ("M95", "male", 1.88, 105.0),
]
METRICS = ("position_mae_deg", "torque_mae_nm", "control_mav_nm")


TITLES = {"position_mae_deg": "position MAE (deg)", "torque_mae_nm": "torque MAE (Nm)",
          "control_mav_nm": "control MAV (Nm)"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/geometry"))
    parser.add_argument("--dof", type=int, default=2, choices=(2, 3))
    args = parser.parse_args(argv)
    out = args.out.resolve()
    models = out / "models"
    for label, sex, height, mass in COHORT:
        write_model(models / f"{label}.xml", height, mass, sex, args.dof)
    sweep_file = out / "geometry.toml"
    sweep_file.write_text(
        "# written by experiments/geometry_study.py\n"
        'name = "geometry-study"\n'
        f"models = [{', '.join(repr('models/' + c[0] + '.xml') for c in COHORT)}]\n"
        'scenarios = ["isotonic", "active-assistive"]\ncontrollers = ["haipc", "hipc", "hipcsw"]\n'
        '[safety]\nmode = "monitor"\n'  # see what the controllers do; stops are counted as breaches
        '[grid]\nimpedance_scaling = ["inertia", "none"]\n')
    plan = load_plan(sweep_file)
    manifest = out / "sweep" / "manifest.json"
    if manifest.exists() and json.loads(manifest.read_text()).get("config_sha256") != plan.sha256:
        shutil.rmtree(out / "sweep")  # this script's own sweep, from an older version of the study
    run_sweep(plan, out / "sweep")  # resumes if interrupted
    with open(out / "sweep" / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    joints = [c[len("control_mav_nm_"):] for c in rows[0] if c.startswith("control_mav_nm_")]
    by_label = {c[0]: c for c in COHORT}

    table = [["arm", "stature_m", "mass_kg", "scenario", "controller", "impedance_scaling"]
             + [f"{m}_{j}" for m in METRICS for j in joints] + ["diverged", "speed_breach_elbow"]]
    for r in rows:
        label = pathlib.Path(r["model"]).stem
        _, _, height, mass = by_label[label]
        table.append([label, height, mass, r["scenario"], r["controller"], json.loads(r["impedance_scaling"])]
                     + [float(r[f"{m}_{j}"]) for m in METRICS for j in joints]
                     + [r["diverged"], float(r[f"speed_breach_fraction_{joints[-1]}"])])
    with open(out / "table.csv", "w", newline="") as f:
        csv.writer(f).writerows(table)
    lines = ["| " + " | ".join(map(str, table[0])) + " |", "|" + " --- |" * len(table[0])]
    for row in table[1:]:
        lines.append("| " + " | ".join(f"{v:.4f}" if isinstance(v, float) and v < 50 else str(v) for v in row) + " |")
    (out / "table.md").write_text("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(METRICS), len(joints), figsize=(5 * len(joints), 3.2 * len(METRICS)), squeeze=False)
    colors = {"haipc": "tab:blue", "hipc": "tab:orange", "hipcsw": "tab:green"}
    for mi, metric in enumerate(METRICS):
        for ji, joint in enumerate(joints):
            ax = axes[mi, ji]
            for ctrl, color in colors.items():
                for scaling, style in (("inertia", "-"), ("none", ":")):
                    for sex, marker in (("female", "o"), ("male", "s")):
                        pts = sorted((by_label[pathlib.Path(r["model"]).stem][2], float(r[f"{metric}_{joint}"]))
                                     for r in rows if r["controller"] == ctrl and r["scenario"] == "isotonic"
                                     and json.loads(r["impedance_scaling"]) == scaling
                                     and by_label[pathlib.Path(r["model"]).stem][1] == sex)
                        x, y = np.array(pts).T
                        ax.plot(x, y, style, marker=marker, color=color)
            ax.set_title(f"{TITLES.get(metric, metric)}, {joint}, Case I", fontsize=9)
            ax.set_xlabel("stature (m)")
            ax.set_yscale("log")
            ax.grid(alpha=0.3)
    # one legend for the three encodings: colour = controller, line = impedance, marker = sex
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], color=c, label={"haipc": "HAIPC", "hipc": "HIPC", "hipcsw": "HIPC_SW"}[k])
               for k, c in colors.items()]
    handles += [Line2D([], [], color="0.3", linestyle="-", label="impedance scaled (default)"),
                Line2D([], [], color="0.3", linestyle=":", label="impedance: the paper's values"),
                Line2D([], [], color="0.3", marker="o", linestyle="", label="female"),
                Line2D([], [], color="0.3", marker="s", linestyle="", label="male")]
    axes[0, 0].legend(handles=handles, fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "metrics_vs_stature.png", dpi=110)
    print(f"wrote {out / 'table.md'}, {out / 'table.csv'}, {out / 'metrics_vs_stature.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
