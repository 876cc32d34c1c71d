"""The paper's controllers' action ports: an agent's impedance (D, K) or admittance (Ma, Da, Ka)."""

from __future__ import annotations

import numpy as np

from mjexo.control.admittance import zoh_step
from mjexo.controllers.hybrid.pack import PARAM
from mjexo.controllers.spec import ActionPort, compiled_act


@compiled_act
def set_impedance(action, params, state):
    """The impedance port: D, K of the fixed impedance (HIPC's Di, Ki; HIPC_SW's impedance phase)."""
    for j in range(action.shape[0]):
        params[j, PARAM.d_fixed], params[j, PARAM.k_fixed] = action[j, 0], action[j, 1]


@compiled_act
def set_admittance(action, params, state):
    """The admittance port: Ma, Da, Ka of Eq. 14, discretized exactly (ZOH) at the loop's period."""
    for j in range(action.shape[0]):
        (params[j, PARAM.phi00], params[j, PARAM.phi01], params[j, PARAM.phi10], params[j, PARAM.phi11], params[j, PARAM.gamma0],
         params[j, PARAM.gamma1]) = zoh_step(action[j, 0], action[j, 1], action[j, 2], params[j, PARAM.dt])
        params[j, PARAM.ka] = action[j, 2]


ADMITTANCE_BOUNDS = {"mass": (0.2, 5.0), "damping": (0.5, 30.0), "stiffness": (1.0, 50.0)}
"""Ranges of the admittance port: kg m^2, Nm s/rad, Nm/rad (the paper's 1, 6.3, 10 inside)."""


def _impedance_bounds(params: np.ndarray) -> np.ndarray:
    """[0, D_max], [0, K_max] per joint: HAIPC's own bounds (the paper's Di, Ki scaled per joint)."""
    out = np.zeros((params.shape[0], 2, 2))
    out[:, 0, 1], out[:, 1, 1] = params[:, PARAM.d_max], params[:, PARAM.k_max]
    return out


def _admittance_bounds(params: np.ndarray) -> np.ndarray:
    return np.tile(np.array([ADMITTANCE_BOUNDS[x] for x in ("mass", "damping", "stiffness")]), (params.shape[0], 1, 1))


ACTION_PORTS = (
    ActionPort("impedance", ("damping_nm_s_per_rad", "stiffness_nm_per_rad"), _impedance_bounds, set_impedance,
               "the fixed impedance's D and K (an agent in place of HAIPC's RLS: run HIPC)"),
    ActionPort("admittance", ("mass_kg_m2", "damping_nm_s_per_rad", "stiffness_nm_per_rad"), _admittance_bounds,
               set_admittance, "Eq. 14's Ma, Da, Ka"),
)
