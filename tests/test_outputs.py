"""Outputs people expect (issue 32): progress without a terminal, the run summary's metrics, the
sweep's and tune's figures, OpenSim Storage files that follow the format's header rules."""

from __future__ import annotations

import io
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from mjexo.cli import summary_lines
from mjexo.opensim import storage_text
from mjexo.progress import Progress

ROOT = pathlib.Path(__file__).resolve().parent.parent
MJEXO = [sys.executable, "-m", "mjexo.cli"]


def test_progress_off_a_terminal_prints_plain_lines_and_a_last_one():
    stream = io.StringIO()  # not a TTY
    bar = Progress(100, "job", "ticks", every_s=0.0, stream=stream)
    for done in (10, 50, 100):
        bar.update(done)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("mjexo: job: 10/100 ticks (10 %)")
    assert lines[-1].startswith("mjexo: job: 100/100 ticks (100 %)")
    assert "\r" not in stream.getvalue()


def test_the_run_summary_lists_the_cuff_drive_and_muscle_metrics_an_episode_has():
    entry = {"joints": ["shoulder", "elbow"], "cuffs": ["upper", "fore"], "position_mae_deg": [0.1, 0.2],
             "motor_current_rms_a": [1.5, 0.5], "cuff_force_rms_n": [3.0, 4.0], "muscle_effort": 0.06,
             "diverged": False, "metrics_until_s": 20.0}
    text = "\n".join(summary_lines(entry))
    assert "position_mae_deg" in text.splitlines()[0]
    assert "motor_current_rms_a    shoulder 1.5000, elbow 0.5000" in text
    assert "cuff_force_rms_n       upper 3.0000, fore 4.0000" in text
    assert "muscle_effort          0.0600" in text
    assert "diverged" not in text and "metrics_until_s" not in text


def _read_storage(text: str):
    """A reader that follows OpenSim's Storage rules as STOFileAdapter does: header lines up to
    `endheader`, version=1, nRows/nColumns matching, tab-separated labels starting with time,
    strictly increasing times, every cell a number."""
    lines = text.splitlines()
    end = lines.index("endheader")
    header = dict(line.split("=", 1) for line in lines[1:end])
    assert header["version"] == "1" and header["inDegrees"] in ("yes", "no")
    labels = lines[end + 1].split("\t")
    assert labels[0] == "time" and len(set(labels)) == len(labels)
    rows = np.array([[float(x) for x in line.split("\t")] for line in lines[end + 2:]])
    assert rows.shape == (int(header["nRows"]), int(header["nColumns"])) == (rows.shape[0], len(labels))
    assert np.all(np.diff(rows[:, 0]) > 0)
    return header, labels, rows


def test_a_storage_file_follows_the_format_and_refuses_what_opensim_would_not_read():
    header, labels, rows = _read_storage(storage_text("k", ["shoulder", "elbow"], np.array([0.0, 0.001]),
                                                      np.array([[1.0, 2.0], [3.0, 4.0]]), True))
    assert labels == ["time", "shoulder", "elbow"] and header["inDegrees"] == "yes"
    assert rows[1].tolist() == [0.001, 3.0, 4.0]
    with pytest.raises(ValueError, match="increase"):
        storage_text("k", ["a"], np.array([0.0, 0.0]), np.zeros((2, 1)), False)
    with pytest.raises(ValueError, match="labels"):
        storage_text("k", ["time"], np.array([0.0]), np.zeros((1, 1)), False)


def test_run_exports_opensim_storage_files(tmp_path):
    r = subprocess.run(MJEXO + ["run", "--scenario", "isotonic", "--controller", "haipc", "--set", "scenario.duration_s=0.2",
                                "--export-sto", str(tmp_path / "sto")], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    header, labels, rows = _read_storage((tmp_path / "sto" / "isotonic_haipc_kinematics.mot").read_text())
    assert labels == ["time", "shoulder", "elbow"] and header["inDegrees"] == "yes" and rows.shape[0] == 200
    bad = subprocess.run(MJEXO + ["run", "--scenario", "isotonic", "--controller", "haipc", "--export-sto", "x",
                                  "--rerun", "x.rrd"], capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_a_sweep_draws_a_figure_of_each_metric_over_its_grid(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "s"\nscenarios = ["isotonic"]\ncontrollers = ["haipc", "hipc"]\nbatch_size = 8\n'
                     '[scenario]\nduration_s = 0.3\n[grid]\nkp = [[600, 570], [300, 285]]\n'
                     '"scenario.human_torque_scale" = [0.5, 1.0]\n')
    r = subprocess.run(MJEXO + ["sweep", str(sweep), "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    figures = sorted(p.name for p in (tmp_path / "out" / "figures").glob("*.png"))
    assert "position_mae_deg.png" in figures and "control_mav_nm.png" in figures
    assert all((tmp_path / "out" / "figures" / f).stat().st_size > 5000 for f in figures)


def test_tune_draws_its_convergence(tmp_path):
    r = subprocess.run(MJEXO + ["tune", "--population", "5", "--generations", "2", "--seed", "1", "--out",
                                str(tmp_path / "g.toml")], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    plot = tmp_path / "g.convergence.png"
    assert plot.is_file() and plot.stat().st_size > 5000
