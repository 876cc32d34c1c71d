"""mjexo: MuJoCo simulation of hybrid adaptive impedance/admittance control of exoskeletons.

Layout (one module per concept; the loop's stages and each kind of plug-in have their own):
  arm            the loaded MJCF model: validation, the motorized joints mapped by name
  terms          the controller's model terms from MuJoCo (gravity, M, M^-1), compiled
  control/       the compiled blocks of Section 4: pd, admittance, eso, rls, impedance
  controllers/   controller plug-ins: spec (what a controller is), hybrid (HAIPC, HIPC, HIPC_SW)
  references     reference plug-ins: the paper's profiles, CSV tables
  humans         human plug-ins: torque windows, a spring toward an intended pose, CSV tables
  scenarios      Case I (isotonic) and Case II (active-assistive); CSV profile files
  faults         sensing and actuation faults (a loop stage)
  safety         the supervisor and the protective stop (a loop stage)
  metrics        MAE/MAV metrics of Tables 3 and 4 (a loop stage)
  loop           the one compiled 1 kHz loop on MuJoCo's split step
  simulate       packing a batch of episodes into the loop and collecting the results
  paper          the paper's comparison: Tables 3 and 4 beside mjexo's
  figures, recording   matplotlib figures, Rerun recordings
  sweep, tune, distributed, gains, bench, anthropometry, cli

The Python API is `mjexo.api` (README, "Python API"):

    from mjexo.api import Controller, Episode, load_arm, paper_scenario, simulate
    arm = load_arm()
    result = simulate([Episode(arm, paper_scenario("isotonic"), Controller.of("haipc"), "isotonic/haipc")])
    result.metrics["control_mav_nm"]      # (nbatch, ndof)
    result.traces["tau_hat"]              # (nbatch, nstep, ndof)
"""

__version__ = "0.3.0"


def _numba_cache_dir() -> None:
    """Numba's on-disk cache, in a folder named by the hash of mjexo's sources.

    Numba keys a cached function on its own file only: a compiled function that inlines code of
    another module (the loop inlines the metrics, the controllers inline control/) would otherwise
    keep running the old code after that module changed. A folder per source hash makes every edit
    recompile; folders of other versions unused for a day are removed. `NUMBA_CACHE_DIR` set by
    the user wins.
    """
    import hashlib
    import os
    import pathlib
    import shutil
    import sys
    import time

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = pathlib.Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    base = pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache") / "mjexo" / "numba"
    folder = base / digest.hexdigest()[:16]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)
        for old in base.iterdir():
            if old != folder and old.is_dir() and time.time() - old.stat().st_mtime > 86400:
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        return  # an unwritable home: numba's default (beside the sources)
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba" in sys.modules:  # imported before mjexo: its config was read already
        sys.modules["numba"].config.CACHE_DIR = str(folder)


_numba_cache_dir()
