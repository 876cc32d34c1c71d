"""`--profile FILE.toml` (mjexo.profile) and `run`/`paper` agreement under the same supervisor."""

import json
import pathlib
import subprocess
import sys

import pytest

from mjexo.errors import ConfigError


def mjexo(*args):
    return subprocess.run([sys.executable, "-m", "mjexo.cli", *args], capture_output=True, text=True, timeout=300)


SHORT = ("--set", "scenario.duration_s=1.5")


def test_run_with_monitor_gives_exactly_the_papers_numbers(tmp_path):
    """The JSON of `run --safety monitor` and of `paper` agree entry by entry; `run`'s default
    (stop) says on stderr and in its JSON that it differs from the paper's supervisor."""
    paper = mjexo("paper", "--json", "--no-figures", "--out", str(tmp_path), *SHORT)
    assert paper.returncode == 0, paper.stderr
    tables = json.loads(paper.stdout)
    assert tables["safety"] == {"mode": "monitor", "paper_mode": "monitor", "differs_from_paper": False}
    for scenario, ctrls in tables["scenarios"].items():
        for name, entry in ctrls.items():
            r = mjexo("run", "--scenario", scenario, "--controller", name, "--safety", "monitor", "--json", *SHORT)
            assert r.returncode == 0, r.stderr
            assert json.loads(r.stdout)["scenarios"][scenario][name] == entry
            assert "notice: safety mode" not in r.stderr
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipcsw", "--json", *SHORT,
               "--set", "switch_impedance_target=reference")  # the reading that stops at start-up
    data = json.loads(r.stdout)
    assert data["safety"]["differs_from_paper"] is True and data["safety"]["mode"] == "stop"
    assert "notice: safety mode 'stop'" in r.stderr and "--safety monitor" in r.stderr
    assert data["scenarios"]["isotonic"]["hipcsw"]["safety_stop"] is True


def _write(tmp_path, text):
    path = tmp_path / "p.toml"
    path.write_text(text)
    return str(path)


def test_a_profile_is_the_same_as_its_settings_and_set_wins(tmp_path):
    profile = _write(tmp_path, 'name = "noisy"\n[controller]\nobserver_bandwidth_rad_s = [6.0, 7.0]\n'
                               '[faults]\nvelocity_noise_rad_s = 0.01\nseed = 3\n[safety]\nmode = "monitor"\n')
    base = ("run", "--scenario", "isotonic", "--controller", "haipc", "--json", *SHORT)
    with_profile = mjexo(*base, "--profile", profile)
    with_set = mjexo(*base, "--safety", "monitor", "--set", "observer_bandwidth_rad_s=6,7",
                      "--set", "faults.velocity_noise_rad_s=0.01", "--set", "faults.seed=3")
    plain = mjexo(*base, "--safety", "monitor")
    assert with_profile.returncode == 0, with_profile.stderr
    a, b = json.loads(with_profile.stdout), json.loads(with_set.stdout)
    assert a["scenarios"] == b["scenarios"] != json.loads(plain.stdout)["scenarios"]
    assert a["profile"]["name"] == "noisy" and a["profile"]["settings"]["faults.seed"] == 3
    assert a["safety"]["mode"] == "monitor"
    overridden = json.loads(mjexo(*base, "--profile", profile, "--set", "faults.velocity_noise_rad_s=0").stdout)
    noiseless = json.loads(mjexo(*base, "--safety", "monitor", "--set", "observer_bandwidth_rad_s=6,7").stdout)
    assert overridden["scenarios"] == noiseless["scenarios"]


@pytest.mark.parametrize("text, needle", [
    ("[grid]\nkp = [1]\n", "unknown key 'grid'"),
    ("[controller]\nkpp = 3\n", "unknown controller key 'kpp'"),
    ("[faults]\nvelocity_noise_rad_s = -1\n", "faults.velocity_noise_rad_s must be a number in"),
    ("[safety]\nmode = \"brake\"\n", "unknown safety mode 'brake'"),
    ("[controller\n", "not valid TOML"),
])
def test_bad_profiles_are_one_line_and_exit_2(tmp_path, text, needle):
    r = mjexo("run", "--scenario", "isotonic", "--controller", "haipc", "--profile", _write(tmp_path, text))
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_a_controllers_own_table_applies_to_it_alone(tmp_path):
    profile = _write(tmp_path, "[controller]\nrls_forgetting = 0.995\n[controller.hipc]\nimpedance_stiffness = 100.0\n")
    base = ("paper", "--json", "--no-figures", *SHORT)
    a = json.loads(mjexo(*base, "--out", str(tmp_path / "a"), "--profile", profile).stdout)["scenarios"]["isotonic"]
    b = json.loads(mjexo(*base, "--out", str(tmp_path / "b"), "--set", "rls_forgetting=0.995").stdout)["scenarios"]["isotonic"]
    assert a["haipc"] == b["haipc"] and a["hipcsw"] == b["hipcsw"]
    assert a["hipc"]["control_mav_nm"] != b["hipc"]["control_mav_nm"]
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipc", "--profile",
               _write(tmp_path, "[controller.hipc]\nkpp = 1\n"))
    assert r.returncode == 2 and "[controller.hipc]: unknown controller key 'kpp'" in r.stderr


def test_the_settings_layer_defects_of_issue_23(tmp_path):
    """Each defect a new user hit, now refused or fixed: a misspelt [controller.NAME] table and a
    dotted key inside [controller] are errors; --kp beside a profile's kp wins; a user controller
    in `paper` gets its own [controller.NAME] keys and none of HIPC_SW's; `paper --set` takes a key
    only a user controller has; two controller files of one spec name are refused."""
    import shutil
    root = pathlib.Path(__file__).resolve().parents[1]
    shutil.copy(root / "experiments" / "compliant_pd.py", tmp_path / "pd.py")
    typo = tmp_path / "typo.toml"
    typo.write_text('[controller.hipc_sw]\nswitch_duty = 0.3\n')
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipcsw", "--profile", str(typo), *SHORT)
    assert r.returncode == 2 and "[controller.hipc_sw] names no controller" in r.stderr, r.stderr
    dotted = tmp_path / "dotted.toml"
    dotted.write_text('[controller]\nscenario.duration_s = 0.3\n')
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipc", "--profile", str(dotted), *SHORT)
    assert r.returncode == 2 and "belongs in its own table ([scenario])" in r.stderr, r.stderr
    gains = tmp_path / "gains.toml"
    gains.write_text('[controller]\nkp = [500.0, 450.0]\n')
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipc", "--profile", str(gains), "--kp", "400,390",
               "--json", *SHORT)
    assert r.returncode == 0, r.stderr
    flag = mjexo("run", "--scenario", "isotonic", "--controller", "hipc", "--kp", "400,390", "--json", *SHORT)
    key = lambda out: json.loads(out)["scenarios"]["isotonic"]["hipc"]["control_mav_nm"]  # noqa: E731
    assert key(r.stdout) == key(flag.stdout)  # the flag wins over the profile
    mine = tmp_path / "mine.toml"
    mine.write_text('[controller.hipcsw]\n"faults.encoder_noise_rad" = 0.01\n'
                    '[controller.compliant_pd]\n"faults.velocity_noise_rad_s" = 0.02\n')
    out = tmp_path / "out"
    r = mjexo("paper", "--json", "--no-figures", "--out", str(out), "--controller", f"{tmp_path / 'pd.py'}:CompliantPD",
               "--profile", str(mine), *SHORT)
    assert r.returncode == 0, r.stderr
    with_profile = json.loads(r.stdout)["scenarios"]["isotonic"]["compliant_pd"]
    alone = mjexo("paper", "--json", "--no-figures", "--out", str(tmp_path / "o2"), "--controller",
                   f"{tmp_path / 'pd.py'}:CompliantPD", "--set", "faults.velocity_noise_rad_s=0.02", *SHORT)
    # its own fault applied, HIPC_SW's not: the same as the fault given to it alone
    assert with_profile["control_mav_nm"] == json.loads(alone.stdout)["scenarios"]["isotonic"]["compliant_pd"]["control_mav_nm"]
    r = mjexo("paper", "--json", "--no-figures", "--out", str(tmp_path / "o3"), "--controller",
               f"{tmp_path / 'pd.py'}:CompliantPD", "--set", "stiffness=[150, 80]", *SHORT)
    assert r.returncode == 0, r.stderr
    (tmp_path / "pd2.py").write_text((tmp_path / "pd.py").read_text())
    r = mjexo("paper", "--no-figures", "--out", str(tmp_path / "o4"), "--controller", f"{tmp_path / 'pd.py'}:CompliantPD",
               "--controller", f"{tmp_path / 'pd2.py'}:CompliantPD", *SHORT)
    assert r.returncode == 2 and "both name their controller 'compliant_pd'" in r.stderr, r.stderr


def test_one_reader_for_sweep_files_and_profiles(tmp_path):
    """#23: sweep files and profiles share mjexo.settings: the same tables, the same errors, the
    same [controller.NAME] rule; safety.* keys are keys like the others."""
    from mjexo.profile import load_profile
    from mjexo.sweep import load_plan
    head = 'scenarios = ["isotonic"]\ncontrollers = ["hipc", "haipc"]\n'
    for body, needle in (('[controller]\n"scenario.duration_s" = 1.0\n', "is not a controller key (put it in [scenario]"),
                         ('[controller]\nscenario.duration_s = 1.0\n', "scenario.duration_s belongs in its own table ([scenario])"),
                         ('[controller.hipc_sw]\nkp = [1, 2]\n', "[controller.hipc_sw] names no controller"),
                         ('[controller.hipc]\nkpp = 3\n', "[controller.hipc]: unknown controller key 'kpp'"),
                         ('[scenario]\nduration_s = { a = 1 }\n', "must be a value, not a table"),
                         ('[bogus]\nx = 1\n', "unknown key 'bogus'")):
        sweep, profile = tmp_path / "s.toml", tmp_path / "p.toml"
        sweep.write_text(head + body)
        profile.write_text(body)
        with pytest.raises(ConfigError) as a:
            load_plan(sweep)
        assert needle in str(a.value), (body, str(a.value))
        if "kpp" not in body and "hipc_sw" not in body:  # a profile's tables are checked when applied
            with pytest.raises(ConfigError) as b:
                load_profile(profile)
            assert needle in str(b.value), (body, str(b.value))


def test_a_sweeps_controller_tables_and_safety_keys(tmp_path):
    from mjexo.sweep import load_plan
    from mjexo.sweep import _episode  # the episode of one row, as the sweep runs it
    text = ('scenarios = ["isotonic"]\ncontrollers = ["hipc", "haipc"]\n[controller]\nkp = [500, 450]\n'
            '[controller.hipc]\nkp = [300, 250]\n[safety]\nmode = "monitor"\n'
            '[grid]\n"safety.interaction_limit_nm" = [4.0, 6.0]\n')
    (tmp_path / "s.toml").write_text(text)
    plan = load_plan(tmp_path / "s.toml")
    eps = [_episode(plan, spec, 2) for spec in plan.episodes]
    kp = {(e.name, e.safety.interaction_limit_nm): e.controller.config.kp for e in eps}
    assert kp == {("isotonic/hipc", 4.0): (300.0, 250.0), ("isotonic/hipc", 6.0): (300.0, 250.0),
                  ("isotonic/haipc", 4.0): (500.0, 450.0), ("isotonic/haipc", 6.0): (500.0, 450.0)}
    assert {e.safety.mode for e in eps} == {"monitor"}


def test_set_takes_safety_keys_and_wins_over_the_safety_flag(tmp_path):
    """One precedence for every key, --set last (issue 34, item 8: it was --safety's before)."""
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipc", "--set", "safety.mode=off",
               "--set", "safety.interaction_limit_nm=5", *SHORT, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["safety"]["mode"] == "off"
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipc", "--set", "safety.mode=off", "--safety",
               "monitor", *SHORT, "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["safety"]["mode"] == "off", r.stderr
    r = mjexo("run", "--scenario", "isotonic", "--controller", "hipc", "--set", "safety.brake=1", *SHORT)
    assert r.returncode == 2 and "unknown safety key 'safety.brake'" in r.stderr


def test_the_python_api_exports_what_its_doc_names():
    """mjexo.api in one import, its apply_settings as its module doc shows it."""
    import mjexo.api as api
    for name in api.__all__:
        assert hasattr(api, name), name
    e = api.Episode(api.load_arm(), api.paper_scenario("isotonic"), api.Controller.of("hipc"), "x")
    e = api.apply_settings(e, {"kp": [500, 450], "faults.seed": 3, "safety.mode": "monitor"}, "mine")
    assert (e.controller.config.kp, e.faults.seed, e.safety.mode) == ((500.0, 450.0), 3, "monitor")
    assert e.controller.name == "hipc"
