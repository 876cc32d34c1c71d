"""The three compared controllers, composed from the compiled blocks (Eq. 10, Figures 2 and 4).

All three share the admittance (Eq. 14), the GA-PD position controller with gravity compensation
(Eq. 11) and the ESO (Section 4.2); they differ only in the impedance part (Section 4.3):

  HAIPC    series, tau = tau_pd + tau_i - tau_hat, with D_hat, K_hat adapted by RLS   (Eq. 10)
  HIPC     series, the same with fixed Ki = 200, Di = 2 * 0.7 * sqrt(Ki)             (ref. [35])
  HIPC_SW  parallel, switched in time (ref. [15], Ott et al. ICRA 2010): with period delta and
           duty n, the first n*delta of each period applies the impedance law about the
           admittance's theta_d, tau = tau_G + Ki (theta_d - theta) + Di (theta_d' - theta') - tau_hat
           (`switch_impedance_target`: "reference" pulls on theta_r instead; `switch_reset`: reset
           the admittance's state to the measured one in that phase, Ott's continuity rule); the
           rest applies the admittance law, tau = tau_pd - tau_hat (PD tracking theta_d with
           gravity compensation). The defaults follow the paper's Table 1 (docs/claims.md, claim 7).

Each is a `ControllerSpec` (controllers.spec) sharing one config type, one `pack` and one
`commit`; their steps are one inline body specialized by two compile-time flags. The modules:

  config   ControllerKind (the names) and ControllerConfig (the settings)
  gains    the paper's gains on any arm, the loop's damping margins, the delay rule
  pack     the parameter and state columns (PARAM, STATE, SIGNAL) and `pack`
  step     the compiled step and commit
  ports    the action ports (impedance, admittance)
"""

from __future__ import annotations

import functools

from mjexo.controllers.hybrid.config import OBSERVER_MODELS, ControllerConfig, ControllerKind
from mjexo.controllers.hybrid.gains import (PAPER_DAMPING, PAPER_KD, PAPER_KP, coupling_scale, damping_margin,
                                             default_gains, delay_limit, delay_tolerant, effective_inertia,
                                             inertia_ratio)
from mjexo.controllers.hybrid.pack import PARAM, SIGNAL, SIGNALS, STATE, UNBOUNDED, pack
from mjexo.controllers.hybrid.ports import ACTION_PORTS, ADMITTANCE_BOUNDS, set_admittance, set_impedance
from mjexo.controllers.hybrid.step import haipc_step, hipc_step, hipcsw_step, hybrid_commit
from mjexo.controllers.spec import ControllerSpec

SPECS = {
    kind: ControllerSpec(name=kind.value, config_type=ControllerConfig, pack=functools.partial(pack, adaptive=kind is ControllerKind.HAIPC), step=step,
                         commit=hybrid_commit, signals=SIGNALS, description=text, actions=ACTION_PORTS,
                         observations=("damping", "stiffness"))
    for kind, step, text in (
        (ControllerKind.HAIPC, haipc_step, "hybrid adaptive impedance + admittance (the paper's)"),
        (ControllerKind.HIPC, hipc_step, "hybrid fixed impedance + admittance, series"),
        (ControllerKind.HIPC_SW, hipcsw_step, "impedance and admittance switched in time, parallel"))
}

__all__ = ["ACTION_PORTS", "ADMITTANCE_BOUNDS", "OBSERVER_MODELS", "PAPER_DAMPING", "PAPER_KD", "PAPER_KP", "SIGNAL",
           "SIGNALS", "SPECS", "UNBOUNDED", "ControllerConfig", "ControllerKind", "PARAM", "STATE", "coupling_scale",
           "damping_margin", "default_gains", "delay_limit", "delay_tolerant", "effective_inertia", "haipc_step",
           "hipc_step", "hipcsw_step", "hybrid_commit", "inertia_ratio", "pack", "set_admittance", "set_impedance"]
