"""mjexo's Python API in one import: build episodes, run a batch, read metrics and traces.

    from mjexo.api import Controller, Episode, load_arm, paper_scenario, simulate

    arm = load_arm()                                   # the paper's arm (or load_arm("my.xml"))
    episodes = [Episode(arm, paper_scenario(s), Controller.of(k), f"{s}/{k}")
                for s in ("isotonic", "active-assistive") for k in ("haipc", "hipc", "hipcsw")]
    result = simulate(episodes)                        # one batch through the compiled loop
    result.metrics["control_mav_nm"]                   # (nbatch, ndof) per episode and joint
    result.traces["tau_hat"]                           # (nbatch, nstep, ndof) per tick

An episode's controller is a `Controller(spec, config)`: which plug-in runs and how it is set.
`Controller.of("hipc", kp=(500.0, 450.0))` is a named one (a built-in, "my_controller.py:Name"
or a spec) at its default config with some fields replaced; `resolve_controller(name)` gives the spec alone;
`controller.replace(field=...)` changes its config; `apply_settings(episode, {"kp": [500, 450],
"faults.seed": 3, "safety.mode": "monitor"}, "mine")` takes the `--set` keys. The paper's three share
one config type, `ControllerConfig`. The person: `Episode(..., human=HumanConfig(...))`.
"""

from mjexo.arm import PAPER_MODEL, Arm, load_arm
from mjexo.config import apply_settings
from mjexo.controllers import Controller, ControllerConfig, ControllerKind, ControllerSpec
from mjexo.controllers import resolve as resolve_controller
from mjexo.faults import FaultConfig
from mjexo.humans import HumanConfig
from mjexo.paper import comparison_episodes, result_json
from mjexo.safety import SafetyConfig
from mjexo.scenarios import Scenario, TorqueWindow, paper_scenario
from mjexo.simulate import BatchResult, Episode, simulate

__all__ = ["Arm", "BatchResult", "Controller", "ControllerConfig", "ControllerKind", "ControllerSpec", "Episode",
           "FaultConfig", "HumanConfig", "PAPER_MODEL", "SafetyConfig", "Scenario", "TorqueWindow", "apply_settings",
           "comparison_episodes", "load_arm", "paper_scenario", "resolve_controller", "result_json", "simulate"]
