"""The claims study and the fit of Tables 3-4 run as the README says (issue 13); quick versions."""

import csv
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from mjexo.profile import load_profile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _script(name, *args):
    r = subprocess.run([sys.executable, str(ROOT / "experiments" / name), *args], capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    return r


def test_claims_study_maps_the_reduction_and_the_switching(tmp_path):
    _script("claims_study.py", "--out", str(tmp_path), "--quick")
    for name in ("observer_map.csv", "switching_map.csv", "summary.json", "observer_map_isotonic.png",
                 "switching_map_active-assistive.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    rows = list(csv.DictReader(open(tmp_path / "observer_map.csv")))
    assert len(rows) == 2 * 7 * 5 * 2 * 2
    clean = [r for r in rows if float(r["velocity_noise_rad_s"]) == 0 and r["sensor_delay_ticks"] == "0"
             and float(r["encoder_resolution_rad"]) == 0]
    noisy = [r for r in rows if float(r["velocity_noise_rad_s"]) == 0.03 and r["sensor_delay_ticks"] == "0"]
    # clean sensing: HAIPC and HIPC use the same torque; velocity noise costs HIPC's fixed damping
    assert max(abs(float(r["reduction_percent_elbow"])) for r in clean) < 0.5
    assert min(float(r["reduction_percent_elbow"]) for r in noisy) > 5.0
    sw = list(csv.DictReader(open(tmp_path / "switching_map.csv")))
    assert len(sw) == 2 * 7 * 5 * 2 * 2   # scenario x period x duty x reset x target
    mav = np.array([float(r["mav_elbow"]) for r in sw])
    assert mav.max() > 5 * mav.min()  # HIPC_SW's cost depends on its unstated switching
    about_desired = np.array([float(r["mav_elbow"]) for r in sw if r["target"] == "desired"])
    assert about_desired.max() < 0.2 * mav.max()  # the chattering costs are those about theta_r
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["observer"]) == {"isotonic", "active-assistive"}


def test_the_fit_writes_a_runnable_profile_no_worse_than_its_start(tmp_path):
    profile = tmp_path / "fit.toml"
    r = _script("fit_paper.py", "--out", str(tmp_path / "fit"), "--profile", str(profile),
                "--population", "5", "--generations", "1")
    fit = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert fit["cost"] <= fit["start_cost"] + 1e-12 < fit["clean_cost"]
    residuals = list(csv.DictReader(open(tmp_path / "fit" / "residuals.csv")))
    assert len(residuals) == 36
    loaded = load_profile(profile)
    assert loaded.settings.values["observer_bandwidth_rad_s"] == fit["settings"]["observer_bandwidth_rad_s"]
    assert "cost" in r.stdout
    # the profile reproduces the fit's cells through the CLI
    paper = subprocess.run([sys.executable, "-m", "mjexo.cli", "paper", "--json", "--no-figures", "--out",
                            str(tmp_path / "p"), "--profile", str(profile)], capture_output=True, text=True, timeout=300)
    assert paper.returncode == 0, paper.stderr
    cell = json.loads(paper.stdout)["scenarios"]["isotonic"]["haipc"]["control_mav_nm"][0]
    row = next(x for x in residuals if x["cell"] == "isotonic/haipc/control_mav_nm/shoulder")
    assert abs(cell - float(row["fit"])) <= 1e-5 * cell


def test_the_committed_fit_still_has_the_cost_it_states():
    """experiments/paper_fit.toml (quoted in docs/claims.md) reproduces the cost in its header: a
    change to the controllers that moves it means the fit and the page must be re-run."""
    import re
    sys.path.insert(0, str(ROOT / "experiments"))
    import fit_paper
    from mjexo.arm import load_arm
    from mjexo.simulate import simulate

    path = ROOT / "experiments" / "paper_fit.toml"
    stated = float(re.search(r"# Cost \(mean squared log ratio over the 36 cells\): ([0-9.]+)", path.read_text()).group(1))
    result = simulate(fit_paper.episodes(load_arm(), load_profile(path).settings.values), record=False)
    assert round(fit_paper.cost_of(fit_paper.cells(result)), 4) == stated


@pytest.mark.parametrize("profile", [None, "experiments/paper_fit.toml"])
def test_paper_json_has_the_distance_to_the_tables(tmp_path, profile):
    """`mjexo paper --json` carries paper_comparison: each of the 36 cells' ratio mjexo / paper,
    recomputed here from the JSON's own metrics and the tables, and the summary from those cells."""
    import json
    import math
    import pathlib
    import subprocess
    import sys

    from mjexo.paper import PAPER_TABLES

    root = pathlib.Path(__file__).resolve().parents[1]
    args = [sys.executable, "-m", "mjexo.cli", "paper", "--json", "--no-figures", "--out", str(tmp_path)]
    if profile:
        args += ["--profile", str(root / profile)]
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    c = data["paper_comparison"]
    assert c["ncells"] == 36 and len(c["cells"]) == 36
    logs = []
    for cell in c["cells"]:
        entry = data["scenarios"][cell["scenario"]][cell["controller"]]
        j = entry["joints"].index(cell["joint"])
        ref = PAPER_TABLES[cell["scenario"]][cell["controller"]][cell["metric"]][j]
        assert cell["mjexo"] == entry[cell["metric"]][j] and cell["paper"] == ref
        logs.append(abs(math.log(entry[cell["metric"]][j] / ref)))
    assert c["mean_abs_log_ratio"] == pytest.approx(sum(logs) / 36, rel=1e-12)
    assert c["max_abs_log_ratio"] == pytest.approx(max(logs), rel=1e-12)
    assert c["within_2x"] == sum(v <= math.log(2) for v in logs)
    assert c["within_1_5x"] == sum(v <= math.log(1.5) for v in logs)
    assert (tmp_path / "paper_comparison.csv").read_text().count("\n") == 37
    assert json.loads((tmp_path / "metrics.json").read_text())["paper_comparison"] == c
