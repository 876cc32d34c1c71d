"""MuJoCo's instructions a step on the paper's arm, with and without its collision stage.

    python experiments/collision_instructions.py

Prints docs/fidelity.md's "Collisions" figures: valgrind's callgrind counts the instructions inside
`mj_step` over `mujoco.rollout` of 4 episodes x 2000 steps, for the arm held still at q = 0 (the
gravity torque) and for the arm replaying the HAIPC closed loop's own torques (isotonic), each with
MuJoCo's collision stage and without it (`mjDSBL_CONTACT`, which mjexo.arm sets at load where
nothing can collide). Counts, not times: they do not depend on what else the machine runs. Needs
valgrind. The counted child imports only mujoco and numpy (numba under valgrind would recompile
everything: its cache is keyed on the CPU).
"""

from __future__ import annotations

import dataclasses
import pathlib
import re
import subprocess
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
MODEL = ROOT / "exo_mjcf" / "shoulder_elbow.xml"
EPISODES, STEPS = 4, 2000


def _controls(folder: pathlib.Path) -> None:
    """held.npy (still at q = 0) and replay.npy (the closed loop's torques), (EPISODES, STEPS, nu)."""
    from mjexo import bench
    from mjexo.arm import load_arm
    from mjexo.controllers import Controller
    from mjexo.scenarios import paper_scenario
    from mjexo.simulate import Episode
    arm = load_arm(MODEL)
    scenario = dataclasses.replace(paper_scenario("isotonic", arm.ndof), duration_s=STEPS * 1e-3)
    episodes = [Episode(arm, scenario, Controller.of("haipc"), f"count/{i}") for i in range(EPISODES)]
    rest = arm.terms(arm.model.qpos0[arm.joints.qpos][None])[0][0]
    np.save(folder / "held.npy", bench._holding(arm, rest, EPISODES, STEPS))
    np.save(folder / "replay.npy", bench._replayed(arm, episodes, 1))


def _child(controls: str, collisions: str) -> None:
    """The counted run: the model as MuJoCo compiles it, its collision stage on or off."""
    import mujoco
    import mujoco.rollout
    m = mujoco.MjModel.from_xml_path(str(MODEL))
    if collisions == "off":
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    control = np.load(controls)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    with mujoco.rollout.Rollout(nthread=0) as pool:
        pool.rollout([m] * len(control), [mujoco.MjData(m)], np.tile(state, (len(control), 1)), control)


def _count(folder: pathlib.Path, controls: str, collisions: str) -> float:
    out = folder / f"{controls}.{collisions}.callgrind"
    subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=mj_step", f"--callgrind-out-file={out}",
                    sys.executable, __file__, "--child", str(folder / f"{controls}.npy"), collisions],
                   check=True, capture_output=True)
    total = re.search(r"^(?:summary|totals):\s*(\d+)", out.read_text(), re.M)
    return int(total.group(1)) / (EPISODES * STEPS)


def main() -> int:
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        _child(sys.argv[2], sys.argv[3])
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        _controls(folder)
        counts = {(c, s): _count(folder, c, s) for c in ("held", "replay") for s in ("on", "off")}
    held, replay = counts["held", "on"], counts["replay", "on"]
    print(f"MuJoCo instructions a step (mj_step, {EPISODES} x {STEPS} steps of {MODEL.name})")
    print(f"{'':34s}{'held at q = 0':>16s}{'replaying HAIPC':>18s}{'moving / still':>16s}")
    for s, what in (("on", "with the collision stage"), ("off", "without it (mjDSBL_CONTACT)")):
        h, r = counts["held", s], counts["replay", s]
        print(f"{what:34s}{h:16,.0f}{r:18,.0f}{r / h - 1:+15.1%}")
    print(f"{'saved by skipping it':34s}{1 - counts['held', 'off'] / held:16.1%}"
          f"{1 - counts['replay', 'off'] / replay:18.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
