"""Look at recordings as a researcher would: Rerun's own web viewer in a headless Chromium.

    python experiments/view_check.py [--out results/view_check] [--rrd FILE.rrd ...]

Without --rrd it records two episodes (HAIPC on Case II on the paper's arm, and on a coupled model
from `mjexo model --human`), serves each with `rerun FILE.rrd --web-viewer` on 127.0.0.1, opens it
in Debian's chromium through Playwright (software rendering: --use-angle=swiftshader
--enable-unsafe-swiftshader; the WebAssembly viewer gets 40 s to start), and writes screenshots of
the default layout, of the 3D view at three times, and of each panel tab, for a person to look at.
Not part of `make test`: it needs `apt-get install chromium` and `pip install playwright` (no
browser download: Debian's chromium is used).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
RERUN = pathlib.Path(sys.executable).parent / "rerun"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def record_examples(folder: pathlib.Path) -> list[pathlib.Path]:
    from mjexo.anthropometry import CuffConfig, write_coupled_model
    from mjexo.arm import load_arm
    from mjexo.controllers import Controller
    from mjexo.recording import write_recording
    from mjexo.scenarios import paper_scenario
    from mjexo.simulate import Episode, simulate

    folder.mkdir(parents=True, exist_ok=True)
    write_coupled_model(folder / "coupled.xml", 1.741, 73.0, cuffs=CuffConfig(misalignment_mm=(10.0, 0.0, 0.0)))
    paths = []
    for name, arm in (("paper", load_arm()), ("coupled", load_arm(folder / "coupled.xml"))):
        ep = Episode(arm, paper_scenario("active-assistive"), Controller.of("haipc"), "active-assistive/haipc")
        paths.append(write_recording(simulate([ep], record=True), 0, ep, folder / f"{name}.rrd"))
    return paths


@contextlib.contextmanager
def served(rrd: pathlib.Path):
    """`rerun FILE --web-viewer` on free local ports; yields the viewer's URL."""
    web, grpc = _free_port(), _free_port()
    proc = subprocess.Popen([str(RERUN), str(rrd), "--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
                             "--port", str(grpc), "--hide-welcome-screen"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            env={"BROWSER": "true", "PATH": "/usr/bin:/bin"})
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", web)) == 0:
                    break
            time.sleep(0.2)
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        yield url
    finally:  # the viewer and whatever it started: its whole process group (it outlives a SIGTERM)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


def screenshots(url: str, out: pathlib.Path, stem: str, coupled: bool, wait_s: float) -> list[pathlib.Path]:
    from playwright.sync_api import sync_playwright

    shots = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True,
                                    args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                                          "--ignore-gpu-blocklist", "--enable-webgl"])
        page = browser.new_page(viewport={"width": 1800, "height": 1050})
        page.goto(url)
        page.wait_for_timeout(wait_s * 1000)
        path = out / f"{stem}_layout.png"
        page.screenshot(path=str(path))
        shots.append(path)
        # the 3D view at three times: the time panel's play head, moved by keyboard (arrows step
        # through time in Rerun's viewer); the layout screenshot is the first
        for i, presses in enumerate((0, 60, 120)):
            page.mouse.click(900, 1030)
            for _ in range(presses):
                page.keyboard.press("ArrowRight")
            page.wait_for_timeout(1500)
            path = out / f"{stem}_time_{i}.png"
            page.screenshot(path=str(path))
            shots.append(path)
        if coupled:  # the second tab of the signals, the person and the straps (the viewer is a canvas:
            page.mouse.click(970, 50)  # its tab is clicked where the default layout puts it)
            page.wait_for_timeout(2000)
            path = out / f"{stem}_person_tab.png"
            page.screenshot(path=str(path))
            shots.append(path)
        page.mouse.click(710, 707)  # the documents' "parameters" tab
        page.wait_for_timeout(1000)
        path = out / f"{stem}_parameters.png"
        page.screenshot(path=str(path))
        shots.append(path)
        browser.close()
    return shots


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/view_check"))
    parser.add_argument("--rrd", type=pathlib.Path, action="append", default=[])
    parser.add_argument("--wait", type=float, default=40.0, help="seconds for the web viewer to start (default 40)")
    args = parser.parse_args(argv)
    if shutil.which("chromium") is None:
        print("view_check: needs Debian's chromium (apt-get install chromium)", file=sys.stderr)
        return 2
    try:
        import playwright  # noqa: F401
    except ImportError:
        print("view_check: needs Playwright (pip install playwright)", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    rrds = args.rrd or record_examples(args.out / "recordings")
    for rrd in rrds:
        with served(rrd) as url:
            for shot in screenshots(url, args.out, rrd.stem, "coupled" in rrd.stem, args.wait):
                print(f"wrote {shot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
