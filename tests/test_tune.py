"""mjexo tune: reproducible, never worse than the start, clear errors; its file feeds --gains."""

import json
import subprocess
import sys

import pytest

from mjexo.errors import ConfigError
from mjexo.gains import read_gains, write_gains
from mjexo.tune import TuneSettings, tune

SMALL = TuneSettings(population=6, generations=2, seed=5)


def test_seeded_run_reproduces_itself_exactly(arm, tmp_path):
    a, b = tune(arm, SMALL), tune(arm, SMALL)
    write_gains(tmp_path / "a.toml", a)
    write_gains(tmp_path / "b.toml", b)
    assert (tmp_path / "a.toml").read_bytes() == (tmp_path / "b.toml").read_bytes()
    other = tune(arm, TuneSettings(population=6, generations=2, seed=6))
    assert other["gains"] != a["gains"]


def test_tuned_gains_are_no_worse_than_the_start(arm):
    summary = tune(arm, SMALL)
    t = summary["tuning"]
    assert t["cost"] <= t["start_cost"]
    assert t["start_kp"] == [600.0, 570.0] and t["start_kd"] == [100.0, 70.0]
    assert all(50 <= v <= 1500 for v in summary["gains"]["kp"])
    assert t["evaluations"] == 6 * 3


@pytest.mark.parametrize("settings, needle", [
    (TuneSettings(kp_bounds=(100.0, 50.0)), "--kp-bounds must be LOW,HIGH"),
    (TuneSettings(kd_bounds=(-1.0, 5.0)), "--kd-bounds"),
    (TuneSettings(population=2), "--population must be an integer in [5, 10,000]"),
    (TuneSettings(generations=0), "--generations"),
    (TuneSettings(seed=-3), "--seed"),
    (TuneSettings(control_weight=float("nan")), "--control-weight"),
    (TuneSettings(scenario="run"), "unknown scenario"),
    (TuneSettings(controller="lqr"), "unknown controller"),
])
def test_bad_settings(settings, needle):
    with pytest.raises(ConfigError, match=None) as info:
        settings.validate()
    assert needle in str(info.value)


def test_gains_file_feeds_run(arm, tmp_path):
    path = tmp_path / "g.toml"
    write_gains(path, tune(arm, SMALL))
    kp, kd = read_gains(path, 2)
    base = [sys.executable, "-m", "mjexo.cli", "run", "--scenario", "isotonic", "--controller", "hipc",
            "--json", "--set", "scenario.duration_s=0.5"]
    via_file = subprocess.run(base + ["--gains", str(path)], capture_output=True, text=True, timeout=300)
    direct = subprocess.run(base + ["--kp", ",".join(map(repr, kp)), "--kd", ",".join(map(repr, kd))],
                            capture_output=True, text=True, timeout=300)
    assert via_file.returncode == 0, via_file.stderr
    assert json.loads(via_file.stdout) == json.loads(direct.stdout)
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains]\nkp = [1.0]\nkd = [1.0, 2.0]\n")
    r = subprocess.run(base + ["--gains", str(bad)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "kp must be 2 positive numbers" in r.stderr
