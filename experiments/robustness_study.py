"""Robustness study: the three controllers under the faults a real device has.

    .venv/bin/python experiments/robustness_study.py [--out results/robustness]

Both exercises, HAIPC, HIPC and HIPC_SW, on the paper's arm, each under one fault at a time
(mjexo.faults), the supervisor monitoring (so that what the controllers do is seen, not cut
short). One batch. Writes table.md / table.csv (per-joint metrics, breaches, divergence) and
robustness.png (control MAV and position MAE per fault). Fault seeds are fixed: the same command
gives the same numbers.
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import sys

import numpy as np

from mjexo.arm import load_arm
from mjexo.controllers import Controller
from mjexo.controllers.hybrid import ControllerKind
from mjexo.faults import FaultConfig
from mjexo.safety import SafetyConfig
from mjexo.scenarios import ScenarioName, paper_scenario
from mjexo.simulate import Episode, simulate

CASES = {  # label -> faults
    "none": FaultConfig(),
    "encoder noise 0.2 mrad": FaultConfig(seed=1, encoder_noise_rad=2e-4, velocity_noise_rad_s=0.01),
    "encoder noise 1 mrad": FaultConfig(seed=1, encoder_noise_rad=1e-3, velocity_noise_rad_s=0.05),
    "12-bit encoder": FaultConfig(encoder_resolution_rad=2 * np.pi / 4096),
    "sensor delay 2 ms": FaultConfig(sensor_delay_ticks=2),
    "sensor delay 5 ms": FaultConfig(sensor_delay_ticks=5),
    "dropout 5 %": FaultConfig(seed=2, dropout_probability=0.05),
    "dropout 20 %": FaultConfig(seed=2, dropout_probability=0.20),
    "actuator delay 2 ms": FaultConfig(actuator_delay_ticks=2),
    "actuator delay 5 ms": FaultConfig(actuator_delay_ticks=5),
    "torque limits 50 %": FaultConfig(torque_limit_scale=0.5),
    "masses +20 %": FaultConfig(mass_error_fraction=0.2),
    "masses -20 %": FaultConfig(mass_error_fraction=-0.2),
}
METRICS = ("position_mae_deg", "torque_mae_nm", "control_mav_nm", "saturation_fraction",
           "interaction_breach_fraction", "speed_breach_fraction")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/robustness"))
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    arm = load_arm()
    episodes = [Episode(arm, paper_scenario(s), Controller.of(k.value), f"{s.value}/{k.value}",
                        SafetyConfig(mode="monitor"), fault)
                for s in ScenarioName for label, fault in CASES.items() for k in ControllerKind]
    labels = [label for s in ScenarioName for label in CASES for _ in ControllerKind]
    result = simulate(episodes, record=False)
    joints = result.joint_names
    header = ["scenario", "controller", "fault"] + [f"{m}_{j}" for m in METRICS for j in joints] + ["diverged"]
    rows = []
    for i, (ep, label) in enumerate(zip(episodes, labels)):
        scenario, controller = ep.name.split("/")
        rows.append([scenario, controller, label] + [float(result.metrics[m][i][jj]) for m in METRICS
                                                     for jj in range(len(joints))] + [bool(result.diverged[i])])
    with open(out / "table.csv", "w", newline="") as f:
        csv.writer(f).writerows([header] + rows)
    md = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    md += ["| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r) + " |" for r in rows]
    (out / "table.md").write_text("\n".join(md) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(14, 8), sharey="row")
    x = np.arange(len(CASES))
    for col, scenario in enumerate(s.value for s in ScenarioName):
        for r_, (metric, title) in enumerate((("control_mav_nm", "control MAV, sum over joints (Nm)"),
                                              ("position_mae_deg", "position MAE, sum over joints (deg)"))):
            ax = axes[r_, col]
            for n, k in enumerate(ControllerKind):
                vals = [sum(row[3 + METRICS.index(metric) * len(joints) + jj] for jj in range(len(joints)))
                        for row in rows if row[0] == scenario and row[1] == k.value]
                ax.bar(x + (n - 1) * 0.27, vals, width=0.27, label=k.value)
            ax.set_yscale("log")
            ax.set_title(f"{scenario}: {title}", fontsize=10)
            ax.set_xticks(x, list(CASES), rotation=60, ha="right", fontsize=8)
            ax.grid(alpha=0.3, axis="y")
    axes[0, 0].legend()
    fig.tight_layout()
    fig.savefig(out / "robustness.png", dpi=100)
    print(f"wrote {out / 'table.md'}, {out / 'table.csv'}, {out / 'robustness.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
