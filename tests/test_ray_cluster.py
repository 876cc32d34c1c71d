"""A real two-node Ray cluster on this machine (`ray start --head`, then a second `ray start
--address`): a sweep with a user's controller file runs there exactly as on the local backend, and
SIGTERM to the driver keeps what finished (exit 143, the manifest "interrupted")."""

import json
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import time

import pytest

pytest.importorskip("ray")

ROOT = pathlib.Path(__file__).resolve().parents[1]
RAY = pathlib.Path(sys.executable).parent / "ray"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    port = _free_port()
    common = ["--num-cpus=1", "--node-ip-address=127.0.0.1", "--disable-usage-stats"]
    subprocess.run([str(RAY), "start", "--head", f"--port={port}", "--include-dashboard=false", *common],
                   check=True, capture_output=True, timeout=180)
    try:
        subprocess.run([str(RAY), "start", f"--address=127.0.0.1:{port}", *common], check=True, capture_output=True,
                       timeout=180)
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([str(RAY), "stop", "--force"], capture_output=True, timeout=180)


def _sweep(tmp_path, duration, samples):
    shutil.copy(ROOT / "experiments" / "compliant_pd.py", tmp_path / "trial_pd.py")
    path = tmp_path / "s.toml"
    path.write_text(f'seed = 2\nbatch_size = 2\nscenarios = ["isotonic"]\ncontrollers = ["hipc", "trial_pd.py:CompliantPD"]\n'
                    f'[scenario]\nduration_s = {duration}\n[random]\nsamples = {samples}\n'
                    '[random.uniform]\n"faults.encoder_noise_rad" = [0.0, 0.001]\n')
    return path


def _mjexo(*args, **kw):
    return subprocess.run([sys.executable, "-m", "mjexo.cli", *args], capture_output=True, text=True, timeout=600, **kw)


def test_a_user_controller_runs_on_a_two_node_cluster_as_locally(cluster, tmp_path):
    sweep = _sweep(tmp_path, 0.5, 3)
    local = _mjexo("sweep", str(sweep), "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    remote = _mjexo("sweep", str(sweep), "--out", str(tmp_path / "ray"), "--backend", "ray", "--address", cluster)
    assert remote.returncode == 0 and "Traceback" not in remote.stderr, remote.stderr
    assert (tmp_path / "ray" / "results.csv").read_bytes() == (tmp_path / "local" / "results.csv").read_bytes()
    assert json.loads((tmp_path / "ray" / "manifest.json").read_text())["status"] == "complete"


def test_sigterm_to_a_ray_driver_keeps_what_finished(cluster, tmp_path):
    sweep = _sweep(tmp_path, 20.0, 12)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mjexo.cli", "sweep", str(sweep), "--out", str(out), "--backend", "ray",
           "--address", cluster]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while not (out / "parts").exists() or not list((out / "parts").glob("batch-*.csv")):
        assert time.time() < deadline and proc.poll() is None, proc.stderr.read() if proc.poll() is not None else ""
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 143, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and 0 < manifest["episodes_done"] < manifest["episodes"], manifest
