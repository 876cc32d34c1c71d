"""`mjexo tune`: evolutionary tuning of the PD gains (the paper's GA_PD), on the batch engine.

The paper tuned Kp and Kd with a genetic algorithm but gives no cost function. mjexo uses SciPy's
differential evolution (`scipy.optimize.differential_evolution`), an evolutionary algorithm for
bounded continuous parameters like these, rather than a GA library: it is already a dependency,
well kept, seeded through one `numpy.random.Generator`, and with `vectorized=True` it hands over a
whole generation at once, which mjexo evaluates as one batch of episodes. Selection is greedy per
member, so the best cost never rises, and the starting gains are a member of the first
generation: the result is never worse than the start.

Cost of one episode (stated here, in the docs and in the output file):

    J = sum_j position_mae_deg_j
        + control_weight    * sum_j control_mav_nm_j
        + saturation_weight * sum_j saturation_fraction_j
        + divergence_penalty * (diverged or stopped by the safety supervisor)

with the metrics of Tables 3 and 4 (mjexo.metrics). A diverged or stopped episode's metrics cover
only its ticks before the divergence or the stop, so the penalty must dominate: the default is 1000.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
import scipy.optimize

from mjexo.arm import Arm
from mjexo.controllers import SPECS, Controller, ControllerConfig, ControllerKind
from mjexo.errors import ConfigError
from mjexo.scenarios import ScenarioName, paper_scenario
from mjexo.simulate import Episode, simulate


@dataclasses.dataclass(frozen=True)
class TuneSettings:
    scenario: str = "isotonic"
    controller: str = "haipc"
    population: int = 24
    generations: int = 20
    seed: int = 0
    kp_bounds: tuple[float, float] = (50.0, 1500.0)     # Nm/rad, every joint
    kd_bounds: tuple[float, float] = (5.0, 300.0)       # Nm s/rad, every joint
    control_weight: float = 0.01                        # deg of position MAE per Nm of control MAV
    saturation_weight: float = 10.0
    divergence_penalty: float = 1000.0

    def validate(self) -> None:
        ScenarioName.parse(self.scenario)
        ControllerKind.parse(self.controller)
        for name, lo, hi in (("population", 5, 10_000), ("generations", 1, 100_000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ConfigError(f"--{name} must be an integer in [{lo}, {hi:,}], got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"--seed must be a non-negative integer, got {self.seed!r}")
        for name in ("kp_bounds", "kd_bounds"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ConfigError(f"--{name.replace('_', '-')} must be LOW,HIGH with 0 < LOW < HIGH, got {lo:g},{hi:g}")
        for name in ("control_weight", "saturation_weight", "divergence_penalty"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"--{name.replace('_', '-')} must be a non-negative number, got {v!r}")


def episode_cost(metrics: dict, diverged: np.ndarray, s: TuneSettings, stopped: np.ndarray | None = None) -> np.ndarray:
    """J per episode of a batch (see the module doc), (nbatch,); a protective stop costs what a
    divergence does (its metrics cover only the ticks before it)."""
    failed = diverged if stopped is None else (diverged | stopped)
    return (metrics["position_mae_deg"].sum(axis=1)
            + s.control_weight * metrics["control_mav_nm"].sum(axis=1)
            + s.saturation_weight * metrics["saturation_fraction"].sum(axis=1)
            + s.divergence_penalty * failed.astype(float))


def _episodes(arm: Arm, s: TuneSettings, gains: np.ndarray, base: ControllerConfig):
    ndof = arm.ndof
    scenario = paper_scenario(s.scenario, ndof)
    spec = SPECS[ControllerKind.parse(s.controller)]
    return [Episode(arm, scenario, Controller(spec, dataclasses.replace(base, kp=tuple(g[:ndof]), kd=tuple(g[ndof:]))),
                    f"{s.scenario}/{s.controller}") for g in gains]


def evaluate(arm: Arm, s: TuneSettings, gains: np.ndarray, base: ControllerConfig = ControllerConfig(),
             nthread: int | None = None):
    """Simulate one episode per gain vector (rows [kp..., kd...]) as one batch: (cost, result)."""
    result = simulate(_episodes(arm, s, gains, base), record=False, nthread=nthread)
    return episode_cost(result.metrics, result.diverged, s, result.safety_stop), result


def tune(arm: Arm, s: TuneSettings, *, start: ControllerConfig = ControllerConfig(),
         progress: Callable[[int, float], None] | None = None, backend: str = "local",
         address: str | None = None, num_cpus: int | None = None) -> dict:
    """Run the evolution. Returns the JSON/TOML-ready summary (gains, cost, settings, metrics).

    backend "ray" evaluates each generation as Ray tasks (mjexo.distributed); the result is the
    same as the local backend's, to the bit."""
    s.validate()
    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend '{backend}' (choose from local, ray)")
    if backend == "ray":
        from mjexo.distributed import ray_session
        with ray_session(address, num_cpus):
            return _tune(arm, s, start, progress, backend)
    return _tune(arm, s, start, progress, backend)


def _slices(rows: np.ndarray) -> list[np.ndarray]:
    """A generation split into one slice per CPU of the Ray cluster."""
    import ray
    n = max(1, int(ray.cluster_resources().get("CPU", 1)))
    return [p for p in np.array_split(rows, min(n, len(rows))) if len(p)]


def _evaluate_slice(arm, s, gains, base):
    """One Ray task: the costs of a slice of a generation, single-threaded."""
    return evaluate(arm, s, gains, base, nthread=1)[0]


def evolve(batch_cost: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray, x0: np.ndarray,
           population: int, generations: int, seed: int,
           progress: Callable[[int, float], None] | None = None) -> np.ndarray:
    """Minimize a batched cost over the box [lo, hi] by differential evolution (module doc).

    batch_cost maps a generation (S, nparam) to its costs (S,), evaluated as one batch; x0 is a
    member of the first generation (so the result is never worse than it); the other members are
    drawn uniformly from `seed`. Returns the best parameter vector."""
    rng = np.random.default_rng(seed)
    init = lo + rng.random((population, len(lo))) * (hi - lo)
    init[0] = np.clip(x0, lo, hi)
    generation = [0]

    def callback(intermediate_result):  # scipy passes the OptimizeResult by this parameter name
        generation[0] += 1
        if progress:
            progress(generation[0], float(intermediate_result.fun))

    res = scipy.optimize.differential_evolution(
        lambda x: batch_cost(np.ascontiguousarray(x.T)), list(zip(lo, hi)), maxiter=generations, popsize=1,
        init=init, rng=rng, polish=False, tol=0.0, atol=0.0, vectorized=True, updating="deferred", callback=callback)
    return res.x


def _tune(arm, s, start, progress, backend):
    ndof = arm.ndof
    x0 = np.concatenate([start.per_joint("kp", arm.rest_mass_matrix), start.per_joint("kd", arm.rest_mass_matrix)])
    lo = np.array([s.kp_bounds[0]] * ndof + [s.kd_bounds[0]] * ndof)
    hi = np.array([s.kp_bounds[1]] * ndof + [s.kd_bounds[1]] * ndof)
    x0 = np.clip(x0, lo, hi)
    evaluations = []

    def batch_cost(rows):  # rows: (S, nparam), one generation
        if backend == "ray":
            from mjexo.distributed import map_on_ray
            parts = map_on_ray(_evaluate_slice, [(arm, s, p, start) for p in _slices(rows)])
            cost = np.concatenate(parts)
        else:
            cost, _ = evaluate(arm, s, rows, start)
        evaluations.append(len(cost))
        return cost

    best = evolve(batch_cost, lo, hi, x0, s.population, s.generations, s.seed, progress)
    (start_cost, best_cost), result = evaluate(arm, s, np.stack([x0, best]), start)
    joints = list(arm.joint_names)

    def metrics_of(i):
        return {k: [float(v) for v in result.metrics[k][i]] for k in ("position_mae_deg", "torque_mae_nm",
                                                                     "control_mav_nm", "saturation_fraction")}
    return {
        "gains": {"joints": joints, "kp": [float(v) for v in best[:ndof]], "kd": [float(v) for v in best[ndof:]]},
        "tuning": {
            "cost": float(best_cost), "start_cost": float(start_cost),
            "start_kp": [float(v) for v in x0[:ndof]], "start_kd": [float(v) for v in x0[ndof:]],
            "cost_function": ("sum_j position_mae_deg + control_weight * sum_j control_mav_nm + "
                              "saturation_weight * sum_j saturation_fraction + divergence_penalty * diverged"),
            "optimizer": "scipy.optimize.differential_evolution (best1bin, vectorized, polish off)",
            "seed": s.seed, "scenario": s.scenario, "controller": s.controller, "model": str(arm.path),
            "population": s.population, "generations": s.generations, "evaluations": int(sum(evaluations)),
            "kp_bounds": list(s.kp_bounds), "kd_bounds": list(s.kd_bounds),
            "control_weight": s.control_weight, "saturation_weight": s.saturation_weight,
            "divergence_penalty": s.divergence_penalty,
        },
        "metrics": {"tuned": metrics_of(1), "start": metrics_of(0)},
        "stopped": {"tuned": bool(result.safety_stop[1] or result.diverged[1]),
                    "start": bool(result.safety_stop[0] or result.diverged[0])},
    }
