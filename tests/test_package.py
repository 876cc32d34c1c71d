"""mjexo as a package people install (issue 32): the wheel alone runs from any folder, its metadata,
the docs site builds strictly, the old name is gone, the README's commands run as written."""

from __future__ import annotations

import os
import pathlib
import re
import shlex
import subprocess
import sys
import tomllib
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _run(argv, cwd, env=None, timeout=1200):
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> pathlib.Path:
    out = tmp_path_factory.mktemp("wheel")
    r = _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(out), str(ROOT)],
             cwd=out)
    assert r.returncode == 0, r.stderr[-2000:]
    (path,) = out.glob("mjexo-*.whl")
    return path


def test_the_wheel_carries_the_models_the_drives_and_the_licence(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"mjexo/exo_mjcf/{p.relative_to(ROOT / 'exo_mjcf').as_posix()}"
               for p in (ROOT / "exo_mjcf").rglob("*") if p.suffix in (".xml", ".toml")}
    assert shipped and shipped <= names, sorted(shipped - names)
    assert "mjexo/py.typed" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(wheel).read(meta).decode()
    assert "License-Expression: Apache-2.0" in text
    assert re.search(r"^Requires-Dist: mujoco<5,>=4", text, re.M), "dependencies are ranges, not pins"
    assert not re.search(r"^Requires-Dist: [\w-]+==", text, re.M), "no exact pins in the wheel's metadata"


def test_the_wheel_installed_alone_runs_from_another_folder(wheel, tmp_path):
    """Installed into a target of its own, with the checkout off the path and an empty compile
    cache, the console script runs `paper` and `model --drive ideal` from an unrelated folder; the
    first run announces the compile and its CPU is measured (bench.cold_start_cpu_s' way)."""
    from mjexo.bench import cold_start_cpu_s
    target = tmp_path / "site"
    r = _run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    where = _run([sys.executable, "-c", "import mjexo, mjexo.resources as r; print(mjexo.__file__); print(r.models_dir())"],
                 cwd=elsewhere, env=env)
    assert where.returncode == 0, where.stderr
    module, models = where.stdout.split()
    assert pathlib.Path(module).is_relative_to(target) and pathlib.Path(models).is_relative_to(target)
    script = [str(target / "bin" / "mjexo")]
    version = _run(script + ["--version"], cwd=elsewhere, env=env)
    assert version.returncode == 0 and version.stdout.strip() == f"mjexo {_version()}"
    drive = _run(script + ["model", "--drive", "ideal", "-o", "ideal.xml"], cwd=elsewhere, env=env)
    assert drive.returncode == 0, drive.stderr
    assert (elsewhere / "ideal.xml").is_file()
    cpu = cold_start_cpu_s(argv=["paper", "--no-figures", "--out", str(elsewhere / "paper"),
                                 "--set", "scenario.duration_s=0.5"], env={"PYTHONPATH": str(target)}, cwd=elsewhere)
    assert (elsewhere / "paper" / "tables.csv").is_file() and (elsewhere / "paper" / "metrics.json").is_file()
    assert cpu > 0
    print(f"cold start of the installed wheel's `paper`: {cpu:.1f} s of CPU")


def _version() -> str:
    text = (ROOT / "src" / "mjexo" / "__init__.py").read_text()
    return re.search(r'__version__ = "([^"]+)"', text).group(1)


def test_the_packages_listed_in_pyproject_are_the_folders_on_disk():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = {".".join(p.parent.relative_to(ROOT / "src").parts) for p in (ROOT / "src").rglob("__init__.py")}
    assert listed == on_disk | {"mjexo.exo_mjcf"}


def test_citation_licence_and_changelog_are_there():
    cff = (ROOT / "CITATION.cff").read_text()
    assert "cff-version: 1.2.0" in cff and "10.3390/jsan13020024" in cff and _version() in cff
    assert "Apache License" in (ROOT / "LICENSE").read_text()
    assert _version() in (ROOT / "CHANGELOG.md").read_text()


def test_the_docs_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    r = _run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
             env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    assert (tmp_path / "site" / "reference" / "api" / "index.html").is_file()


def test_the_old_name_is_gone():
    allowed = "This package was called `exosim` until version 0.2.0"
    hits = []
    for folder in ("src", "tests", "docs", "experiments"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".md", ".toml", ".txt", ".csv", ".cff", ".yml") and path.is_file() \
                    and path != pathlib.Path(__file__):
                hits += [f"{path}:{n}" for n, line in enumerate(path.read_text().splitlines(), 1)
                         if "exosim" in line.lower()]
    readme = (ROOT / "README.md").read_text().replace(allowed, "")
    assert "exosim" not in readme.lower()
    assert not hits, hits[:10]


def test_the_readme_is_short_and_names_only_files_that_exist():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for link in re.findall(r"\]\(([^)#]+)\)", text):
        assert (ROOT / link).exists(), link


def readme_commands() -> list[str]:
    """The README's shell commands that run mjexo (continuation lines joined)."""
    text = (ROOT / "README.md").read_text()
    out = []
    for block in re.findall(r"```sh\n(.*?)```", text, re.S):
        for cmd in block.replace("\\\n", " ").splitlines():
            cmd = cmd.split("  #")[0].strip()
            if cmd.startswith(".venv/bin/mjexo "):
                out.append(cmd)
    return out


@pytest.mark.parametrize("command", readme_commands())
def test_every_readme_command_runs_as_written(command, tmp_path):
    """Each command, in a folder beside the checkout's experiments/ (outputs under results/ there),
    with episodes shortened where the command takes --set."""
    argv = shlex.split(command)[1:]
    if argv[0] in ("run", "paper"):
        argv += ["--set", "scenario.duration_s=1"]
    if "--backend" in argv and argv[argv.index("--backend") + 1] == "ray":
        pytest.importorskip("ray")
    if "myoelbow" in argv or "results/myo.xml" in argv:
        pytest.importorskip("myo_sim")
    (tmp_path / "experiments").symlink_to(ROOT / "experiments")
    if "results/myo.xml" in argv or "results/coupled.xml" in argv:  # the recipe's model first
        model = "myoelbow" if "results/myo.xml" in argv else None
        prep = ["model", "--human", model, "-o", "results/myo.xml"] if model else \
            ["model", "--height", "1.741", "--mass", "73", "--human", "-o", "results/coupled.xml"]
        assert _run([sys.executable, "-m", "mjexo.cli", *prep], cwd=tmp_path).returncode == 0
    r = _run([sys.executable, "-m", "mjexo.cli", *argv], cwd=tmp_path)
    assert r.returncode == 0, f"{command}\n{r.stderr[-2000:]}"
