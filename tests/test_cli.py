"""The exosim command: JSON output, and one clear error line with exit code 2 for bad input."""

import json
import subprocess
import sys

import pytest


def exosim(*args):
    return subprocess.run([sys.executable, "-m", "exosim.cli", *args], capture_output=True, text=True, timeout=300)


def test_run_json_is_the_only_stdout():
    r = exosim("run", "--scenario", "isotonic", "--controller", "haipc", "--json", "--set", "scenario.duration_s=0.3")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    entry = data["scenarios"]["isotonic"]["haipc"]
    assert entry["joints"] == ["shoulder", "elbow"]
    for key in ("position_mae_deg", "torque_mae_nm", "control_mav_nm"):
        assert len(entry[key]) == 2 and all(v >= 0 for v in entry[key])
    assert entry["diverged"] is False


def test_paper_json_has_all_six(tmp_path):
    r = exosim("paper", "--json", "--no-figures", "--out", str(tmp_path), "--set", "scenario.duration_s=0.2")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert set(data["scenarios"]) == {"isotonic", "active-assistive"}
    for ctrls in data["scenarios"].values():
        assert set(ctrls) == {"haipc", "hipc", "hipcsw"}
    assert (tmp_path / "tables.csv").read_text().startswith("scenario,controller,joint,metric,exosim,paper")
    assert not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("args, needle", [
    (["run", "--scenario", "walking", "--controller", "haipc"], "unknown scenario 'walking'"),
    (["run", "--scenario", "isotonic", "--controller", "pid"], "unknown controller 'pid'"),
    (["run", "--scenario", "isotonic", "--controller", "hipc", "--model", "/no/such.xml"], "model file not found"),
    (["run", "--scenario", "isotonic", "--controller", "hipc", "--kp", "600,abc"], "--kp must be numbers"),
    (["run", "--scenario", "isotonic", "--controller", "hipc", "--kp", "600,570,1"], "kp must have 2 values"),
    (["run", "--scenario", "isotonic", "--controller", "hipc", "--kd", "nan,70"], "--kd must be finite"),
    (["run", "--scenario", "isotonic", "--controller", "hipc", "--set", "nope=1"], "unknown controller key 'nope'"),
    (["run", "--scenario", "isotonic", "--controller", "hipc", "--set", "scenario.nope=1"], "unknown scenario key"),
    (["run", "--scenario", "isotonic", "--controller", "hipc", "--set", "rls_forgetting=1.5"], "rls_forgetting must be in (0, 1)"),
    (["run", "--scenario", "isotonic"], "required"),
    (["fly"], "invalid choice"),
])
def test_bad_input_is_one_line_and_exit_2(args, needle):
    r = exosim(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("exosim: error:"), r.stderr
    assert needle in lines[0]


def test_paper_rerun_writes_one_recording_per_episode(tmp_path):
    r = exosim("paper", "--no-figures", "--out", str(tmp_path / "p"), "--rerun", str(tmp_path / "rec"),
               "--set", "scenario.duration_s=0.2")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in (tmp_path / "rec").iterdir())
    assert names == sorted(f"{s}_{c}.rrd" for s in ("isotonic", "active-assistive") for c in ("haipc", "hipc", "hipcsw"))


def test_run_rerun_needs_rrd_suffix(tmp_path):
    r = exosim("run", "--scenario", "isotonic", "--controller", "haipc", "--rerun", str(tmp_path / "x.txt"))
    assert r.returncode == 2 and "ending in .rrd" in r.stderr
