"""Property-based: mutated sweep files and models give a clean error or a clean run, never a
traceback (an exception other than mjexo's) and never a hang."""

import dataclasses
import math
import re
import tempfile
import pathlib

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mjexo.arm import PAPER_MODEL, load_arm
from mjexo.config import all_keys
from mjexo.controllers import Controller
from mjexo.errors import MjexoError
from mjexo.safety import SafetyConfig
from mjexo.scenarios import paper_scenario
from mjexo.simulate import Episode, simulate
from mjexo.sweep import load_plan, run_sweep

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.integers(-10**6, 10**6))
values = st.one_of(numbers, st.booleans(), st.text(max_size=5),
                   st.lists(numbers, max_size=4), st.lists(st.lists(numbers, max_size=3), max_size=3))
keys = st.one_of(st.sampled_from(all_keys()), st.text(alphabet="abcdefgh_.", min_size=1, max_size=12))


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(section=st.sampled_from(["controller", "scenario", "grid", "faults", "safety", "top"]),
       entries=st.dictionaries(keys, values, min_size=1, max_size=3))
def test_mutated_sweep_files(section, entries):
    lines = ['batch_size = 4', 'controllers = ["haipc", "hipcsw"]', 'scenarios = ["isotonic"]']
    body = [f'"{k}" = {_toml_value(v if section != "grid" else [v])}' for k, v in entries.items()]
    if section == "top":
        lines += body
        body = []
    text = "\n".join(lines) + "\n[scenario]\nduration_s = 0.05\n"
    if section == "scenario":
        text = "\n".join(lines) + "\n[scenario]\n" + "\n".join(body + ["duration_s = 0.05"] if not any(
            '"duration_s"' in b for b in body) else body) + "\n"
    elif section != "top":
        text += f"[{section}]\n" + "\n".join(body) + "\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "s.toml"
        path.write_text(text)
        try:
            plan = load_plan(path)
        except MjexoError as exc:
            assert str(exc) and "\n" not in str(exc)
            return
        # keep the run short whatever the file asked for
        plan = dataclasses.replace(plan, episodes=plan.episodes[:4])
        try:
            run_sweep(plan, pathlib.Path(tmp) / "out")
        except MjexoError as exc:
            assert str(exc) and "\n" not in str(exc)


NUMBER = re.compile(r'(?<=")-?\d+(\.\d+)?(?=[ "])')


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_models(data):
    text = (PAPER_MODEL).read_text()
    spots = [m.span() for m in NUMBER.finditer(text)]
    picks = data.draw(st.lists(st.sampled_from(spots), min_size=1, max_size=3, unique=True))
    for start, end in sorted(picks, reverse=True):
        value = data.draw(st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e12", "1e-12", "3"]))
        text = text[:start] + value + text[end:]
    if data.draw(st.booleans()):
        text = text.replace('type="hinge"', data.draw(st.sampled_from(['type="slide"', 'type="ball"', 'type="hinge"'])))
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        (folder / "common").mkdir()
        (folder / "common" / "visual.xml").write_text((PAPER_MODEL.parent / "common" / "visual.xml").read_text())
        (folder / "m.xml").write_text(text)
        try:
            arm = load_arm(folder / "m.xml", notify=lambda msg: None)
        except MjexoError as exc:
            assert str(exc) and "\n" not in str(exc)
            return
        scen = dataclasses.replace(paper_scenario("isotonic", arm.ndof), duration_s=0.05)
        try:
            r = simulate([Episode(arm, scen, Controller.of("haipc"), "x", SafetyConfig())], record=False)
        except MjexoError as exc:
            assert str(exc) and "\n" not in str(exc)
            return
        assert len(r.diverged) == 1  # a clean run: finite, or diverged and said so


def test_every_bounded_key_refuses_values_outside_its_metadata():
    """#23: a key's range is its field's metadata (mjexo.bounds), the one place it is checked:
    for every bounded field of every settings dataclass, NaN and a value just past each finite end
    are refused naming the key, and its default is accepted."""
    import dataclasses
    import math

    from mjexo.bounds import check_fields
    from mjexo.controllers import ControllerConfig
    from mjexo.errors import ConfigError
    from mjexo.faults import FaultConfig
    from mjexo.humans import HumanConfig
    from mjexo.safety import SafetyConfig
    from mjexo.scenarios import Scenario
    checked = 0
    for cls, prefix, base in ((ControllerConfig, "", ControllerConfig()), (FaultConfig, "faults.", FaultConfig()),
                              (HumanConfig, "human.", HumanConfig()), (SafetyConfig, "safety.", SafetyConfig()),
                              (Scenario, "scenario.", Scenario("t"))):
        check_fields(base, prefix)
        for f in dataclasses.fields(cls):
            meta = f.metadata
            if "low" not in meta:
                continue
            per_joint = isinstance(getattr(base, f.name), tuple) or "tuple" in str(f.type)
            bad = [math.nan]
            for end, sign in ((meta["low"], -1), (meta["high"], 1)):
                if math.isfinite(end):
                    bad.append(end + sign * max(1e-9, abs(end) * 1e-9) if not meta["integer"] else end + sign)
            for value in bad:
                v = (value, value) if per_joint else (int(value) if meta["integer"] and math.isfinite(value) else value)
                with pytest.raises(ConfigError, match=f"^{prefix}{f.name} must be"):
                    check_fields(dataclasses.replace(base, **{f.name: v}), prefix)
                checked += 1
    assert checked > 60
