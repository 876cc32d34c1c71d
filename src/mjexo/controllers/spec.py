"""What a controller plug-in is: a typed config, a `pack`, one compiled `step` and `commit`.

The compiled loop (mjexo.loop) calls, at every 1 ms tick and for every episode, the `step` of the
episode's controller, then (after the platform's safety supervisor and torque saturation) its
`commit` with the torque the motors were told to apply. Both are numba functions compiled for the
exact signatures below, so the loop holds the controllers of a batch as first-class functions and
one batch can mix them. What the platform hands a controller at a tick is one record, `inputs` (a
`ControllerInputs`, read by name: an input added to it changes no controller's code; it arrives
by its address, one word, mjexo.record_pointer, so its fields are read by name, never unpacked):

  step(k, inputs, params, state, out, signals)
    k         int, the tick (time k * inputs.dt)
    inputs    ControllerInputs:
      dt        the control period, s
      meas      (ndof, len(MEAS)) measured [theta, theta'] (after the sensing faults), rad, rad/s, and
                the torque a compliant drive's transmission passes, its deflection times its stiffness
                (plus its damping), Nm: a joint torque sensor (mjexo.drive; NaN without one): MEAS
      ref       (ndof, 2) the exercise's [theta_r, theta_r'], rad, rad/s: REF
      gravity   (ndof,) tau_G(theta) of the controller's model at the measured angles, Nm
      mass      (ndof, ndof) M(theta), kg m^2; mass_inv: (ndof, ndof) M^-1 at those joints; each
                computed only if `Packed.needs` names it (NaN otherwise: mjexo.terms)
    params    (ndof, nparam) what `pack` made; state: (ndof, nstate), updated in place
    out       (ndof, len(OUT)) write every column: the command (before saturation), the human
              torque estimate, the desired trajectory the position error is measured against,
              and whether a stability condition holds (1.0 / 0.0; -1.0 where no impedance acts)
    signals   (ndof, len(spec.signals)) the controller's own trace signals, in its order
  commit(tau, inputs, params, state)
    tau       (ndof,) the saturated torque the motors are commanded (the protective stop's hold
              torque during a stop), Nm: what an observer should take as its input
  act(action, params, state)   (an `ActionPort`'s, optional)
    action    (ndof, len(port.columns)) an agent's action in the port's units, written into the
              controller's own parameters (or state) before the next tick the loop runs

Columns are named: `params[j, PARAM.kp]` with `PARAM = fields("kp", "kd")`, never bare integers.
A controller reads joint states and model terms and never calls the simulator (style rule 4).
"""

from __future__ import annotations

import collections
import dataclasses
import inspect
import pathlib
import warnings
from typing import Any, Callable

import numba
import numpy as np
from numba import types

from mjexo.errors import ConfigError
from mjexo.layout import fields
from mjexo.record_pointer import RecordPointer

warnings.filterwarnings("ignore", category=numba.NumbaExperimentalFeatureWarning)

_V = types.float64[::1]
_M = types.float64[:, ::1]
ControllerInputs = collections.namedtuple("ControllerInputs", "dt meas ref gravity mass mass_inv")
"""What the platform hands a controller at every tick (the module doc)."""
INPUTS_TYPE = types.NamedTuple((types.float64, _M, _M, _V, _M, _M), ControllerInputs)
STEP_SIGNATURE = types.void(types.int64, RecordPointer(INPUTS_TYPE), _M, _M, _M, _M)
COMMIT_SIGNATURE = types.void(_V, RecordPointer(INPUTS_TYPE), _M, _M)
ACT_SIGNATURE = types.void(_M, _M, _M)
OPTIONAL_TERMS = ("mass", "mass_inv")
"""The model terms a controller reads only if its `Packed.needs` names them (each costs MuJoCo
work every tick: reading M out of MuJoCo's sparse rows, `mj_solveM`); tau_G is always computed (the platform uses it)."""


MEAS = fields("theta", "theta_dot", "tau_transmission")
REF = fields("theta", "theta_dot")
OUT = fields("command", "tau_hat", "q_desired", "q_desired_dot", "stable")


def _check_arguments(fn, what: str, expected: str) -> None:
    """TypeError naming the expected arguments if `fn` takes another number of them (a controller
    written for the earlier 11-argument step, say)."""
    names = list(inspect.signature(fn).parameters)
    want = [x.strip() for x in expected.split(",")]
    if len(names) != len(want):
        raise TypeError(f"{what} {fn.__name__}({', '.join(names)}) must take ({expected}): the model terms, "
                        f"measurement, reference and dt are fields of `inputs` (inputs.meas, inputs.gravity, ...)")


def compiled_step(fn):
    """A controller's step for the loop (numba, cached, no GIL), compiled for `STEP_SIGNATURE` when a
    batch first uses it (plugins.addresses): only what a batch runs is compiled."""
    _check_arguments(fn, "step", "k, inputs, params, state, out, signals")
    return _for_signature(fn, STEP_SIGNATURE)


def compiled_commit(fn):
    """A controller's commit for the loop (numba, cached, no GIL), compiled for `COMMIT_SIGNATURE`
    when a batch first uses it."""
    _check_arguments(fn, "commit", "tau, inputs, params, state")
    return _for_signature(fn, COMMIT_SIGNATURE)


def compiled_act(fn):
    """An action port's `apply` for the loop (numba, cached, no GIL), compiled for `ACT_SIGNATURE`
    when a batch first uses it."""
    return _for_signature(fn, ACT_SIGNATURE)


def _for_signature(fn, signature):
    """A numba dispatcher of `fn` for the loop, marked with the signature it is compiled for
    (plugins.addresses compiles it then: only what a batch runs is compiled)."""
    dispatcher = numba.njit(cache=True, nogil=True)(fn)
    dispatcher.loop_signature = signature
    return dispatcher


@compiled_act
def no_action(action, params, state):
    """The `act` of an episode no agent acts on."""


@dataclasses.dataclass(frozen=True, eq=False)
class ActionPort:
    """A way for an agent to act on a controller: per-joint columns the loop hands to `apply`.

    Attributes:
      name: how an environment names it (e.g. "impedance").
      columns: per-joint action components, with their units (e.g. "damping_nm_s_per_rad").
      bounds: params (ndof, nparam) -> (ndof, len(columns), 2) each component's [low, high] for this
        episode's packed controller (an agent's [-1, 1] maps linearly onto it).
      apply: compiled with `compiled_act`: writes an action into the controller's parameters.
      description: one line.
    """

    name: str
    columns: tuple[str, ...]
    bounds: Callable[[np.ndarray], np.ndarray]
    apply: Any
    description: str = ""


@dataclasses.dataclass(frozen=True)
class PackContext:
    """What `pack` may use about the arm and the episode.

    Attributes:
      joint_names: the controller's joints; ndof = len(joint_names).
      rest_mass_matrix: (ndof, ndof) M of the controller's model at its rest pose, kg m^2.
      torque_limits: (ndof, 2) the motors' limits (after faults), Nm.
      theta0, theta_dot0: (ndof,) the first measurement, rad, rad/s.
      dt: the control period, s.
    """

    joint_names: tuple[str, ...]
    rest_mass_matrix: np.ndarray
    torque_limits: np.ndarray
    theta0: np.ndarray
    theta_dot0: np.ndarray
    dt: float

    @property
    def ndof(self) -> int:
        return len(self.joint_names)


@dataclasses.dataclass(frozen=True)
class Packed:
    """One episode's controller as arrays.

    Attributes:
      params: (ndof, nparam) float64, read-only for the step.
      state: (ndof, nstate) float64, the initial state.
      hold_damping: (ndof,) Nm s/rad, the damping of the protective stop's hold (mjexo.safety).
      hold_stiffness: (ndof,) Nm/rad, its stiffness about the pose where the stop latched (None:
        hold_damping^2 / (4 M_ii), a critically damped hold).
      needs: which of OPTIONAL_TERMS this episode's step and commit read (the others are not
        computed, and read as NaN).
    """

    params: np.ndarray
    state: np.ndarray
    hold_damping: np.ndarray
    hold_stiffness: np.ndarray | None = None
    needs: tuple[str, ...] = OPTIONAL_TERMS


@dataclasses.dataclass(frozen=True, eq=False)
class ControllerSpec:
    """A controller plug-in.

    Attributes:
      name: how results and the CLI name it (e.g. "haipc").
      config_type: its frozen dataclass of parameters; every field is a `--set` / sweep key.
      pack: (config, PackContext) -> Packed.
      step, commit: compiled with `compiled_step` / `compiled_commit`.
      signals: names of its own per-joint trace signals (the columns of `signals`).
      description: one line for listings.
      actions: the action ports it accepts (an agent's way in; the platform's additive torque
        needs none: mjexo.loop.columns.PLATFORM_ACTION).
      observations: those of its signals it offers an agent as observations (their last tick).
    """

    name: str
    config_type: type
    pack: Callable[[Any, PackContext], Packed]
    step: Any
    commit: Any
    signals: tuple[str, ...] = ()
    description: str = ""
    actions: tuple[ActionPort, ...] = ()
    observations: tuple[str, ...] = ()

    def __reduce_ex__(self, protocol):
        """A user's spec travels (to a Ray worker, say) as its file's path, attribute and source:
        the receiving process loads it by path, or from the shipped source where the file is not
        there (mjexo.controllers.load_shipped). The paper's specs travel by reference."""
        shipped = SOURCES.get(id(self))
        if shipped is None:
            return object.__reduce_ex__(self, protocol)
        from mjexo.controllers import load_shipped
        _, resolved, attr = shipped
        return load_shipped, (resolved, attr, pathlib.Path(resolved).read_text())

    def check(self) -> None:
        """Raise TypeError naming what does not fit the loop."""
        for what, fn, sig in (("step", self.step, STEP_SIGNATURE), ("commit", self.commit, COMMIT_SIGNATURE)):
            if getattr(fn, "loop_signature", None) is not sig:
                raise TypeError(f"controller '{self.name}': {what} must be compiled with "
                                f"mjexo.controllers.compiled_{what} (signature {sig})")
        if not dataclasses.is_dataclass(self.config_type):
            raise TypeError(f"controller '{self.name}': config_type must be a dataclass")
        for port in self.actions:
            if not isinstance(port, ActionPort) or getattr(port.apply, "loop_signature", None) is not ACT_SIGNATURE:
                raise TypeError(f"controller '{self.name}': actions must be ActionPorts whose apply is compiled "
                                f"with mjexo.controllers.compiled_act (signature {ACT_SIGNATURE})")
        unknown = [x for x in self.observations if x not in self.signals]
        if unknown:
            raise TypeError(f"controller '{self.name}': observation '{unknown[0]}' is not one of its signals")

    def action_port(self, name: str) -> ActionPort:
        """The port called `name`; ConfigError naming the ones it has otherwise."""
        for port in self.actions:
            if port.name == name:
                return port
        known = ", ".join(p.name for p in self.actions) or "none"
        raise ConfigError(f"controller '{self.name}' has no action port '{name}' (its ports: {known})")

    def pack_checked(self, config, ctx: PackContext) -> Packed:
        """`pack`, with the shapes the loop relies on checked; a user's pack (or the config's
        validate it calls) that raises is reported in one line naming its file."""
        try:
            p = self.pack(config, ctx)
        except ConfigError:
            raise
        except Exception as exc:
            where = SOURCES.get(id(self), ("",))[0]
            raise ConfigError(f"{where + ': ' if where else ''}controller '{self.name}': pack raised "
                              f"{type(exc).__name__}: {exc}") from None
        params = np.ascontiguousarray(p.params, dtype=float)
        state = np.ascontiguousarray(p.state, dtype=float)
        hold = np.asarray(p.hold_damping, dtype=float)
        for what, arr in (("params", params), ("state", state)):
            if arr.ndim != 2 or arr.shape[0] != ctx.ndof:
                raise ConfigError(f"controller '{self.name}': pack's {what} must be (ndof={ctx.ndof}, n), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"controller '{self.name}': pack's {what} has a NaN or infinite value")
        if hold.shape != (ctx.ndof,) or not np.all(np.isfinite(hold)) or np.any(hold < 0):
            raise ConfigError(f"controller '{self.name}': pack's hold_damping must be {ctx.ndof} non-negative numbers")
        stiff = (hold**2 / (4 * np.diagonal(ctx.rest_mass_matrix)) if p.hold_stiffness is None
                 else np.asarray(p.hold_stiffness, dtype=float))
        if stiff.shape != (ctx.ndof,) or not np.all(np.isfinite(stiff)) or np.any(stiff < 0):
            raise ConfigError(f"controller '{self.name}': pack's hold_stiffness must be {ctx.ndof} non-negative numbers")
        unknown = [x for x in p.needs if x not in OPTIONAL_TERMS]
        if isinstance(p.needs, str) or unknown:
            raise ConfigError(f"controller '{self.name}': pack's needs must name some of {', '.join(OPTIONAL_TERMS)}, "
                              f"got {p.needs!r}")
        return Packed(params, state, hold, stiff, tuple(p.needs))


SOURCES: dict[int, tuple[str, str, str]] = {}
"""id(spec) -> (the file as the user named it, its resolved path, the attribute) of a user's spec
(mjexo.controllers.load_file)."""


@dataclasses.dataclass(frozen=True)
class Controller:
    """An episode's controller: which plug-in runs (`spec`) and how it is set (`config`, an instance of
    `spec.config_type`). The paper's three share one config type; the spec alone chooses among them.

    `Controller.of("hipc", kp=(400.0, 390.0))` is a controller (a name for mjexo.controllers.resolve:
    a built-in or FILE.py:NAME, or a spec) at its default config with some fields replaced.
    """

    spec: ControllerSpec
    config: Any

    def __post_init__(self):
        if not isinstance(self.spec, ControllerSpec):
            raise ConfigError(f"Controller(spec, config): spec must be a ControllerSpec, got {type(self.spec).__name__}")
        if type(self.config) is not self.spec.config_type:
            raise ConfigError(f"Controller(spec, config): controller '{self.spec.name}' takes a "
                              f"{self.spec.config_type.__name__}, got {type(self.config).__name__}")

    @classmethod
    def of(cls, name: "str | ControllerSpec", **fields) -> "Controller":
        from mjexo.controllers import resolve
        spec = name if isinstance(name, ControllerSpec) else resolve(name)
        return cls(spec, spec.config_type()).replace(**fields)

    @property
    def name(self) -> str:
        return self.spec.name

    def replace(self, **fields) -> "Controller":
        """The same controller with some config fields replaced (ConfigError naming an unknown one)."""
        known = [f.name for f in dataclasses.fields(self.config)]
        unknown = [k for k in fields if k not in known]
        if unknown:
            raise ConfigError(f"controller '{self.spec.name}' has no setting '{unknown[0]}' (its settings: "
                              f"{', '.join(known)})")
        return Controller(self.spec, dataclasses.replace(self.config, **fields))

    def as_dict(self) -> dict:
        """What results and recordings write of it: {"kind": the spec's name, **the config's fields}."""
        return {"kind": self.spec.name, **dataclasses.asdict(self.config)}
