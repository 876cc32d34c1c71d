"""The exoskeleton worn with its motors off: zero motor torque, whatever the person does.

    mjexo run --model FILE.xml --scenario isotonic --controller experiments/unpowered.py:Unpowered

A baseline for what a controller costs the person (experiments/muscle_study.py) and the check that a
muscle-driven person in an unpowered device stays in range (tests/test_muscles.py). It reports
no interaction estimate (tau_hat = 0) and its desired trajectory is the reference.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjexo.controllers import OUT, ControllerSpec, Packed, compiled_commit, compiled_step


@dataclasses.dataclass(frozen=True)
class UnpoweredConfig:
    """No parameters: the motors are off."""


def pack(config: UnpoweredConfig, ctx) -> Packed:
    return Packed(params=np.zeros((ctx.ndof, 1)), state=np.zeros((ctx.ndof, 1)), hold_damping=np.zeros(ctx.ndof), needs=())


@compiled_step
def step(k, inputs, params, state, out, signals):
    for j in range(out.shape[0]):
        out[j, OUT.command] = 0.0
        out[j, OUT.tau_hat] = 0.0
        out[j, OUT.q_desired], out[j, OUT.q_desired_dot] = inputs.ref[j, 0], inputs.ref[j, 1]
        out[j, OUT.stable] = 1.0


@compiled_commit
def commit(tau, inputs, params, state):
    pass


Unpowered = ControllerSpec(name="unpowered", config_type=UnpoweredConfig, pack=pack, step=step, commit=commit,
                           description="the motors off: zero torque")
