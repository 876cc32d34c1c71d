"""The Ray backend: a local head on 127.0.0.1 with 2 CPUs; results equal the local backend's."""

import json

import pytest

ray = pytest.importorskip("ray")

from mjexo.arm import load_arm  # noqa: E402
from mjexo.sweep import load_plan, run_sweep  # noqa: E402
from mjexo.tune import TuneSettings, tune  # noqa: E402

SWEEP = """
seed = 1
batch_size = 3
controllers = ["haipc", "hipc", "hipcsw"]
scenarios = ["isotonic"]
[scenario]
duration_s = 0.5
[random]
samples = 3
[random.uniform]
impedance_stiffness = [100, 300]
"""


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, _node_ip_address="127.0.0.1", include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_sweep_equals_local(local_ray, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    plan = load_plan(path)
    run_sweep(plan, tmp_path / "local")
    run_sweep(plan, tmp_path / "ray", backend="ray")
    for name in ("results.csv", "manifest.json"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()
    assert sorted(p.name for p in (tmp_path / "ray" / "parts").iterdir()) == [f"batch-00000{i}.csv" for i in range(3)]


def test_ray_sweep_resumes_after_interrupt(local_ray, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    plan = load_plan(path)
    run_sweep(plan, tmp_path / "local")

    def stop_after_first_batch(n):
        if n > 0:  # the first call reports the batches already done (none)
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_sweep(plan, tmp_path / "ray", backend="ray", progress=stop_after_first_batch)
    manifest = json.loads((tmp_path / "ray" / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and manifest["batches_done"] == 1
    run_sweep(plan, tmp_path / "ray", backend="ray")
    assert (tmp_path / "ray" / "results.csv").read_bytes() == (tmp_path / "local" / "results.csv").read_bytes()


def test_ray_tune_equals_local(local_ray):
    arm = load_arm()
    s = TuneSettings(population=6, generations=1, seed=3)
    assert tune(arm, s, backend="ray") == tune(arm, s)
