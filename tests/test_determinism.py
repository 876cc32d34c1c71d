"""Same command twice, same outputs, byte for byte: run, paper and sweep."""

import subprocess
import sys


def _mjexo(*args):
    r = subprocess.run([sys.executable, "-m", "mjexo.cli", *args], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_run_twice_identical():
    args = ("run", "--scenario", "active-assistive", "--controller", "hipcsw", "--json", "--set", "scenario.duration_s=3")
    assert _mjexo(*args) == _mjexo(*args)


def test_paper_twice_identical(tmp_path):
    outs = []
    for name in ("a", "b"):
        _mjexo("paper", "--no-figures", "--out", str(tmp_path / name), "--set", "scenario.duration_s=2")
        outs.append({p.name: p.read_bytes() for p in sorted((tmp_path / name).iterdir())})
    assert outs[0] == outs[1] and set(outs[0]) == {"tables.csv", "metrics.json", "paper_comparison.csv"}


def test_sweep_twice_identical(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text('seed = 9\nbatch_size = 4\ncontrollers = ["haipc", "hipcsw"]\n[scenario]\nduration_s = 1.0\n'
                     '[random]\nsamples = 3\n[random.uniform]\nkp = [[300, 300], [900, 900]]\n')
    for name in ("a", "b"):
        _mjexo("sweep", str(sweep), "--out", str(tmp_path / name))
    for f in ("results.csv", "manifest.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
