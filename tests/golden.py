"""Golden outputs: digests of what exosim writes, to hold a refactoring to "behaviour unchanged".

`digests(tmp)` runs a fixed set of jobs and returns name -> sha256 of their outputs, bit for bit:
`exosim paper --json` and its files, a sweep's results.csv (grid, seeded draws, faults), the traces
a recording streams (window by window, every signal) of episodes that exercise every stage of the
loop (the paper's three controllers, a user's controller file, sensing and actuation faults, a
protective stop, a divergence, a coupled person with impairments, a 3-DOF arm), and exosim.env
rollouts in each action mode with restarts. tests/golden/digests.json holds the digests of the
commit the refactoring started from; `python tests/golden.py --write` records new ones (only when
a change of behaviour is intended and said in its commit).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
DIGESTS = pathlib.Path(__file__).with_name("golden") / "digests.json"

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
    from exosim.cli import main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(list(argv))
    assert rc in (0, None), f"exosim {' '.join(argv)} exited {rc}"
    return out.getvalue()


def _episodes(tmp: pathlib.Path):
    from exosim.anthropometry import CuffConfig, write_coupled_model, write_model
    from exosim.arm import PAPER_MODEL, load_arm
    from exosim.controllers import Controller, ControllerKind, load_file
    from exosim.faults import FaultConfig
    from exosim.humans import HumanConfig
    from exosim.safety import SafetyConfig
    from exosim.scenarios import paper_scenario
    from exosim.simulate import Episode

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
    from exosim.simulate import Batch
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
    from exosim.env.core import EnvConfig, ExoBatch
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


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        result = digests(pathlib.Path(tmp))
    if "--write" in sys.argv:
        DIGESTS.parent.mkdir(exist_ok=True)
        DIGESTS.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    print(json.dumps(result, indent=1, sort_keys=True))
