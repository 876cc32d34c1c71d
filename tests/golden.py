"""Golden outputs: digests of what mjexo writes, to hold a refactoring to "behaviour unchanged".

`digests(tmp)` runs a fixed set of jobs and returns name -> sha256 of their outputs, bit for bit:
`mjexo paper --json` and its files, a sweep's results.csv (grid, seeded draws, faults), the traces
a recording streams (window by window, every signal) of episodes that exercise every stage of the
loop (the paper's three controllers, a user's controller file, sensing and actuation faults, a
protective stop, a divergence, a coupled person with impairments, a 3-DOF arm), and mjexo.env
rollouts in each action mode with restarts.

Bit for bit holds on one machine with one set of libraries, not across them: MuJoCo, numpy and
libm choose code paths by CPU, so the same tree writes other last bits on another kind of
processor (tests/golden/digests.json, recorded on the development machine of 2026-12-15, differs in
every digest on the AMD EPYC of 2026-12-20 for the same commit). So the reference is a commit, run
on this machine: `reference_digests` runs the golden jobs of the last commit that changed
tests/golden/digests.json (in a git worktree, that commit's own tests/golden.py and src/) and
caches the result in .golden-cache/ under the commit and this machine's key (`platform_key`;
tests/golden/platform holds the key of the machine that recorded digests.json).
A change of behaviour is declared by re-recording digests.json in its commit (`python
tests/golden.py --write`, only when intended and said in the commit message): the commits after
it are compared with it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import os
import pathlib
import platform
import shutil
import subprocess
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
DIGESTS = pathlib.Path(__file__).with_name("golden") / "digests.json"
PLATFORM = DIGESTS.with_name("platform")
CACHE = ROOT / ".golden-cache"

SWEEP = """
name = "golden"
seed = 11
batch_size = 5
scenarios = ["isotonic", "active-assistive"]
controllers = ["haipc", "hipc", "hipcsw"]
[scenario]
duration_s = 0.6
[faults]
encoder_noise_rad = 1e-4
seed = 4
[grid]
kp = [[600, 570], [400, 380]]
[random]
samples = 2
[random.uniform]
impedance_stiffness = [100, 300]
"""


def _sha(data) -> str:
    if isinstance(data, np.ndarray):
        data = np.ascontiguousarray(data).tobytes()
    elif isinstance(data, str):
        data = data.encode()
    return hashlib.sha256(data).hexdigest()


def _cli(*argv) -> str:
    from mjexo.cli import main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(list(argv))
    assert rc in (0, None), f"mjexo {' '.join(argv)} exited {rc}"
    return out.getvalue()


def _episodes(tmp: pathlib.Path):
    from mjexo.anthropometry import CuffConfig, write_coupled_model, write_model
    from mjexo.arm import PAPER_MODEL, load_arm
    from mjexo.controllers import Controller, ControllerKind, load_file
    from mjexo.faults import FaultConfig
    from mjexo.humans import HumanConfig
    from mjexo.safety import SafetyConfig
    from mjexo.scenarios import paper_scenario
    from mjexo.simulate import Episode

    paper = load_arm(PAPER_MODEL)
    write_coupled_model(tmp / "coupled.xml", 1.741, 73.0, cuffs=CuffConfig(misalignment_mm=(10.0, 0.0, 0.0)))
    coupled = load_arm(tmp / "coupled.xml")
    write_model(tmp / "three.xml", 1.8, 80.0, dof=3)
    three = load_arm(tmp / "three.xml")
    mine = load_file(f"{ROOT}/experiments/compliant_pd.py", "CompliantPD")
    iso = dataclasses.replace(paper_scenario("isotonic", 2), duration_s=1.5)
    aa = dataclasses.replace(paper_scenario("active-assistive", 2), duration_s=1.5)
    noisy = FaultConfig(seed=3, encoder_noise_rad=2e-4, velocity_noise_rad_s=1e-3, sensor_delay_ticks=2,
                        actuator_delay_ticks=1, dropout_probability=0.01, encoder_resolution_rad=1e-4)
    kinds = [Controller.of(k.value) for k in ControllerKind]
    # the names as the digests were recorded with them ("isotonic/ControllerKind.HAIPC")
    eps = [Episode(paper, sc, c, f"{sc.name}/{ControllerKind(c.name)}") for sc in (iso, aa) for c in kinds]
    eps += [Episode(paper, iso, Controller.of(mine), "iso/mine"),
            Episode(paper, aa, kinds[0], "aa/noisy", faults=noisy),
            Episode(paper, aa, kinds[1], "aa/mass", faults=FaultConfig(mass_error_fraction=0.2, torque_limit_scale=0.3)),
            Episode(paper, iso, kinds[0], "iso/stop", safety=SafetyConfig(interaction_limit_nm=0.5)),
            Episode(paper, iso, kinds[0], "iso/nan", faults=FaultConfig(nan_state_at_s=0.7)),
            Episode(paper, iso, kinds[0], "iso/nanctl", faults=FaultConfig(nan_control_at_s=0.4))]
    person = HumanConfig(model="volitional", weakness=0.6, spasticity_reflex_stiffness_nm_per_rad=2.0,
                         tremor_amplitude_nm=0.3, rigidity_torque_nm=0.2)
    spring = HumanConfig(model="spring", intent_rad=(-0.3, 0.5), contracture_range_deg=(-80.0, 40.0, 20.0, 100.0))
    ceps = [Episode(coupled, aa, kinds[0], "coupled/volitional", human=person),
            Episode(coupled, iso, kinds[2], "coupled/spring", human=spring, faults=noisy)]
    three_sc = dataclasses.replace(paper_scenario("isotonic", 3), duration_s=1.5)
    teps = [Episode(three, three_sc, kinds[0], "three/haipc"), Episode(three, three_sc, kinds[2], "three/hipcsw")]
    return [eps, ceps, teps]


def _stream_digests(batches) -> dict:
    from mjexo.simulate import Batch
    out = {}
    for n, episodes in enumerate(batches):
        h = hashlib.sha256()

        def consume(window, k0, k1, h=h):
            for arr in (window.traces, window.cuffs, window.qpos):
                h.update(np.ascontiguousarray(arr).tobytes())
        with Batch(episodes, record=True, nthread=2, trace_window=400) as batch:
            batch.stream(consume)
            r = batch.result()
        h.update(json.dumps(batch.signal_names).encode())
        out[f"stream_{n}_traces"] = h.hexdigest()
        summary = {k: v.tolist() for k, v in sorted(r.metrics.items())}
        summary.update({k: v.tolist() for k, v in sorted(r.cuff_metrics.items())})
        summary.update(diverged=r.diverged.tolist(), when=r.diverged_time_s.tolist(), why=list(r.diverged_reason),
                       stop=r.safety_stop_time_s.tolist(), stop_reason=list(r.safety_stop_reason),
                       until=r.metrics_until_s.tolist())
        out[f"stream_{n}_results"] = _sha(json.dumps(summary))
    return out


def _env_digests() -> dict:
    from mjexo.env.core import EnvConfig, ExoBatch
    out = {}
    for action in ("impedance", "torque", "admittance"):
        cfg = EnvConfig(scenario="active-assistive", action=action, settings={"scenario.duration_s": 0.5,
                                                                             "faults.encoder_noise_rad": 1e-4})
        env = ExoBatch(4, cfg, nthread=2)
        rng = np.random.default_rng(7)
        h = hashlib.sha256()
        obs = env.reset([0, 1, 2, 3])
        h.update(obs.tobytes())
        for step in range(60):
            a = rng.uniform(-1.2, 1.2, (4, env.naction))
            obs, reward, term, trunc, info = env.step(a)
            for x in (obs, reward, term, trunc, info["clipped"], info["time_s"], *info["reward_terms"].values()):
                h.update(np.asarray(x).tobytes())
            done = np.flatnonzero(term | trunc)
            if step == 20:
                done = np.array([1])
            if done.size:
                env.reset_rows(done, [100 + step] * done.size, wait=step % 2 == 0)
        env.close()
        out[f"env_{action}"] = h.hexdigest()
    return out


def digests(tmp: pathlib.Path) -> dict:
    tmp = pathlib.Path(tmp)
    out = {}
    text = _cli("paper", "--no-figures", "--out", str(tmp / "paper"), "--json")
    out["paper_json"] = _sha(text)
    for name in ("metrics.json", "tables.csv", "paper_comparison.csv"):
        out[f"paper_{name}"] = _sha((tmp / "paper" / name).read_bytes())
    (tmp / "sweep.toml").write_text(SWEEP)
    _cli("sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "sweep"))
    out["sweep_results.csv"] = _sha((tmp / "sweep" / "results.csv").read_bytes())
    out.update(_stream_digests(_episodes(tmp)))
    out.update(_env_digests())
    return out


def platform_key() -> str:
    """What decides the last bits of the outputs besides the tree: the processor (model and
    instruction-set flags), Python and the numeric libraries' versions (a short hash)."""
    from importlib import metadata
    cpu = ""
    with contextlib.suppress(OSError):
        info = pathlib.Path("/proc/cpuinfo").read_text().splitlines()
        cpu = "|".join(sorted({ln.split(":", 1)[1].strip() for ln in info
                                if ln.startswith(("model name", "flags"))}))
    versions = [f"{p}={metadata.version(p)}" for p in ("mujoco", "numpy", "numba", "llvmlite", "scipy")]
    text = "\n".join([platform.machine(), platform.python_version(), cpu or platform.processor(), *versions])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _git(*args) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True).stdout.strip()


def reference_commit() -> str:
    """The last commit that changed tests/golden/digests.json: the behaviour this tree must equal."""
    return _git("log", "-1", "--format=%H", "--", str(DIGESTS.relative_to(ROOT)))


def reference_digests(commit: str, tmp: pathlib.Path) -> dict:
    """The golden digests of `commit` on this machine: its own tests/golden.py over its own src/, in
    a git worktree (cached in .golden-cache/). Compiling that commit's loop takes minutes once."""
    cached = CACHE / f"{commit[:12]}-{platform_key()}.json"
    if cached.is_file():
        return json.loads(cached.read_text())
    tree = pathlib.Path(tmp) / "reference"
    _git("worktree", "prune")  # a worktree left by a killed run would otherwise stay registered
    _git("worktree", "add", "--detach", str(tree), commit)
    try:
        env = dict(os.environ, PYTHONPATH=str(tree / "src"))
        run = subprocess.run([sys.executable, str(tree / "tests" / "golden.py"), "--write"], cwd=tree, env=env,
                             capture_output=True, text=True)
        if run.returncode != 0:
            tail = (run.stderr.strip().splitlines() or ["no output"])[-1]
            raise RuntimeError(f"the golden jobs of the reference commit {commit[:12]} failed: {tail}")
        result = json.loads((tree / "tests" / "golden" / "digests.json").read_text())
    finally:
        _git("worktree", "remove", "--force", str(tree))
        shutil.rmtree(tree, ignore_errors=True)
    CACHE.mkdir(exist_ok=True)
    cached.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    return result


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        result = digests(pathlib.Path(tmp))
    if "--write" in sys.argv:
        DIGESTS.parent.mkdir(exist_ok=True)
        DIGESTS.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
        PLATFORM.write_text(platform_key() + "\n")
    print(json.dumps(result, indent=1, sort_keys=True))
