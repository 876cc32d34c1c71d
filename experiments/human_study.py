"""The human in the loop: the three controllers on a coupled model (exoskeleton + human arm by
cuffs) across straps, misalignment and patients, on both exercises, as one batch.

    python experiments/human_study.py [--out results/human_study]

Conditions (the de Leva 73 kg, 1.741 m man; the controller knows the exoskeleton + the nominal arm):
  rigid          100 kN/m cuffs (a stiff brace), scripted torque (the paper's person)
  stiff cuff     9 kN/m  (twice Schiebl et al.'s 4.5 N/mm)
  cuff           4.5 kN/m (Schiebl et al. 2025)
  soft cuff      1.1 kN/m (a loose strap)
  misaligned 10  4.5 kN/m, the human shoulder 10 mm off the exoskeleton's axis (along the arm)
  misaligned 30  the same, 30 mm
  volitional     a healthy person who means to move in the windows (strength 60/50 Nm)
  weak           the same at 5 % strength (3 / 2.5 Nm: below what the intent asks for)
  spastic        the same with a stretch reflex (0.5 Nm s/rad above 0.3 rad/s, 60 ms late)
  tremor         the same with a 0.5 Nm tremor at 4-6 Hz

Writes table.csv, table.md, figure.png; the findings are in docs/human_study.md.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

from exosim.anthropometry import CuffConfig, write_coupled_model
from exosim.arm import load_arm
from exosim.controllers import ControllerConfig, ControllerKind
from exosim.humans import HumanConfig
from exosim.safety import SafetyConfig
from exosim.scenarios import ScenarioName, paper_scenario
from exosim.simulate import Episode, simulate

HEIGHT_M, MASS_KG = 1.741, 73.0
VOLITIONAL = HumanConfig(model="volitional")
CONDITIONS = {  # name -> (cuffs, person)
    "rigid": (CuffConfig(stiffness_n_per_m=100000.0, damping_n_s_per_m=300.0), HumanConfig()),
    "stiff cuff": (CuffConfig(stiffness_n_per_m=9000.0, damping_n_s_per_m=60.0), HumanConfig()),
    "cuff": (CuffConfig(), HumanConfig()),
    "soft cuff": (CuffConfig(stiffness_n_per_m=1125.0, damping_n_s_per_m=20.0), HumanConfig()),
    "misaligned 10": (CuffConfig(misalignment_mm=(10.0, 0.0, 0.0)), HumanConfig()),
    "misaligned 30": (CuffConfig(misalignment_mm=(30.0, 0.0, 0.0)), HumanConfig()),
    "volitional": (CuffConfig(), VOLITIONAL),
    "weak": (CuffConfig(), HumanConfig(model="volitional", weakness=0.05)),
    "spastic": (CuffConfig(), HumanConfig(model="volitional", spasticity_gain_nm_s_per_rad=0.5,
                                          spasticity_threshold_rad_s=0.3)),
    "tremor": (CuffConfig(), HumanConfig(model="volitional", tremor_amplitude_nm=0.5, tremor_band_hz=(4.0, 6.0))),
}
COLUMNS = ("position_mae_deg", "torque_mae_nm", "strap_torque_mae_nm", "control_mav_nm", "human_effort_rms_nm")
CUFF_COLUMNS = ("cuff_force_rms_n", "cuff_parasitic_rms_n", "cuff_force_peak_n")
LABELS = {"haipc": "HAIPC", "hipc": "HIPC", "hipcsw": "HIPC_SW"}


def episodes(folder: pathlib.Path) -> list[Episode]:
    arms: dict = {}
    out = []
    for name, (cuffs, person) in CONDITIONS.items():
        if cuffs not in arms:
            path = folder / f"arm_{len(arms)}.xml"
            write_coupled_model(path, HEIGHT_M, MASS_KG, cuffs=cuffs)
            arms[cuffs] = load_arm(path)
        for s in ScenarioName:
            for k in ControllerKind:
                out.append(Episode(arms[cuffs], paper_scenario(s), ControllerConfig(kind=k),
                                   f"{s.value}/{k.value}", SafetyConfig(mode="monitor"), human=person))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/human_study"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "models").mkdir(exist_ok=True)
    eps = episodes(args.out / "models")
    t0 = time.perf_counter()
    r = simulate(eps, record=False)
    wall = time.perf_counter() - t0
    names = list(CONDITIONS)
    per = len(ScenarioName) * len(ControllerKind)
    header = ["condition", "scenario", "controller"] + [f"{c}_{j}" for c in COLUMNS for j in r.joint_names] + \
             [f"{c}_{cuff}" for c in CUFF_COLUMNS for cuff in ("upper", "fore")] + ["diverged", "breach_fraction"]
    rows = []
    for i, ep in enumerate(eps):
        scenario, controller = ep.name.split("/")
        row = [names[i // per], scenario, controller]
        row += [f"{r.metrics[c][i][j]:.4f}" for c in COLUMNS for j in range(len(r.joint_names))]
        row += [f"{r.cuff_metrics[c][i][x]:.3f}" for c in CUFF_COLUMNS for x in range(2)]
        breach = sum(r.metrics[f"{b}_breach_fraction"][i].max() for b in ("range", "speed", "interaction"))
        row += [str(int(r.diverged[i])), f"{breach:.4f}"]
        rows.append(row)
    (args.out / "table.csv").write_text("\n".join(",".join(x) for x in [header] + rows) + "\n")
    md = ["| condition | exercise | controller | pos MAE deg (sh/el) | torque MAE Nm | strap MAE Nm | control MAV Nm "
          "| human effort Nm | cuff force RMS N (upper/fore) | parasitic RMS N | breaches |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for i, row in enumerate(rows):
        m = lambda c: "/".join(f"{v:.3f}" for v in r.metrics[c][i])  # noqa: E731
        cf = lambda c: "/".join(f"{v:.1f}" for v in r.cuff_metrics[c][i][:2])  # noqa: E731
        md.append(f"| {row[0]} | {row[1]} | {LABELS[row[2]]} | {m('position_mae_deg')} | {m('torque_mae_nm')} | "
                  f"{m('strap_torque_mae_nm')} | {m('control_mav_nm')} | {m('human_effort_rms_nm')} | "
                  f"{cf('cuff_force_rms_n')} | {cf('cuff_parasitic_rms_n')} | {row[-1]} |")
    (args.out / "table.md").write_text("\n".join(md) + "\n")
    _figure(args.out / "figure.png", r, names, per)
    print(f"{len(eps)} episodes (one batch) in {wall:.1f} s; wrote {args.out / 'table.csv'}, "
          f"{args.out / 'table.md'}, {args.out / 'figure.png'}")
    print("\n".join(md))
    return 0


def _figure(path, r, names, per):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(16, 8), sharex=True)
    x = np.arange(len(names))
    for row, scenario in enumerate(("isotonic", "active-assistive")):
        for col, (key, title, cuffwise) in enumerate((("control_mav_nm", "control MAV, Nm (shoulder)", False),
                                                      ("cuff_force_rms_n", "upper-arm cuff force RMS, N", True),
                                                      ("cuff_parasitic_rms_n", "upper-arm cuff force along the arm, N", True))):
            ax = axes[row, col]
            for n, k in enumerate(("haipc", "hipc", "hipcsw")):
                idx = [c * per + s * 3 + n for c in range(len(names))
                       for s, sn in enumerate(("isotonic", "active-assistive")) if sn == scenario]
                vals = (r.cuff_metrics[key][idx, 0] if cuffwise else r.metrics[key][idx, 0])
                ax.bar(x + (n - 1) * 0.27, vals, width=0.27, label=LABELS[k])
            ax.set_title(f"{scenario}: {title}", fontsize=9)
            ax.set_xticks(x, names, rotation=45, ha="right", fontsize=8)
            if row == 0 and col == 0:
                ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
