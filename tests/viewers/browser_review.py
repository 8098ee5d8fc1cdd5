"""Rerun's web viewer in headless Chromium: serve an .rrd, open it, seek, take a screenshot.

Playwright drives the system Chromium (`/usr/bin/chromium`, Debian's package) through
`executable_path`: no browser download. WebGL runs on SwiftShader. Everything stays on
127.0.0.1, on ports the OS picks.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

CHROMIUM = os.environ.get("AIROBOTS_CHROMIUM", "/usr/bin/chromium")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT = {"width": 1400, "height": 860}
# where the viewer draws what we look for, at VIEWPORT (x0, y0, x1, y1, px): the 3D view of
# the mission, and the time field of the time panel (typing a time there seeks)
MISSION_VIEW = (10, 95, 830, 445)
TIME_FIELD = (395, 725)
BLANK_COLOURS = 200  # a blank (or still loading) 3D view shows at most a few colours
RERUN = str(Path(sys.executable).with_name("rerun"))


def chromium_available() -> bool:
    """True when the system Chromium and the Playwright package are both there."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return False
    return Path(CHROMIUM).is_file() or shutil.which(CHROMIUM) is not None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class Shot:
    """What the screenshot shows of the mission view, and how long the steps took (s)."""

    path: Path
    distinct_colours: int  # in the mission view
    std: float  # of its grey levels
    planned_px: int  # of the planned path's colour in it
    flown_px: int  # of the flown path's
    seeked: bool  # the view moved from the loaded one after the seek
    load_s: float
    total_s: float


def region_stats(png: Path, box: tuple[int, int, int, int]) -> tuple[int, float]:
    """Distinct colours and grey-level standard deviation of a region of a PNG."""
    from PIL import Image

    with Image.open(png) as im:
        rgb = np.asarray(im.convert("RGB").crop(box))
    flat = rgb.reshape(-1, 3)
    distinct = len(np.unique(flat[:, 0].astype(np.int64) << 16 | flat[:, 1] << 8 | flat[:, 2]))
    return distinct, float(rgb.mean(axis=2).std())


# the replay's planned path (orange, 255 140 0) and flown path (blue, 40 120 255): the
# loading screen's logo, an empty grid or a view of nothing has (next to) none of either
PATH_PIXELS = 50


def path_pixels(png: Path, box: tuple[int, int, int, int]) -> tuple[int, int]:
    """Pixels of the planned path's and of the flown path's colour in a region of a PNG."""
    from PIL import Image

    with Image.open(png) as im:
        rgb = np.asarray(im.convert("RGB").crop(box)).astype(np.int64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    orange = (r > 215) & (np.abs(g - 140) < 50) & (b < 80)
    blue = (r < 90) & (g > 80) & (g < 170) & (b > 200)
    return int(orange.sum()), int(blue.sum())


POLL_S = 1.0  # between two looks at the 3D view while waiting for it to settle
# a screenshot waits for a frame: an idle viewer gives one in about 1 s even at load 15, one
# still taking in the recording in 15-50 s (a view can sit still for that long meanwhile)
IDLE_SHOT_S = 5.0
SEEK_WAIT_S = 60.0  # at most, for the view to move after a seek
SEEKS = 3  # a seek that left the view as it was (typed while the viewer was busy): again


def _settle(page: Any, probe: Path, timeout_s: float) -> bool:
    """Screenshot the page every POLL_S until the mission view shows something (not blank)
    and two looks in a row are the same, the second one quick (the data has arrived and is
    drawn, the viewer idle), or `timeout_s`
    has passed (the caller's check fails then, on a blank view). SwiftShader on a loaded
    machine is slow: the wait is a condition, not a fixed sleep. True when the view settled."""
    deadline = time.monotonic() + timeout_s
    last: tuple[int, float] | None = None
    while time.monotonic() < deadline:
        shot_s = time.monotonic()
        page.screenshot(path=str(probe), timeout=300_000)
        idle = time.monotonic() - shot_s < IDLE_SHOT_S
        now = region_stats(probe, MISSION_VIEW)
        if now[0] > BLANK_COLOURS and now == last and idle:
            return True
        last = now
        time.sleep(POLL_S)
    return False


def _moved(page: Any, probe: Path, loaded: tuple[int, float], timeout_s: float) -> bool:
    """Screenshot every POLL_S until the mission view shows the scene (not blank) and is no
    longer the `loaded` one: the seek took. The viewer plays on from a typed time, so the view
    does not settle again (waiting for it to, the whole SEEK_WAIT_S went every time); the
    slide lasts 5 s of sim time, a few frames after its middle are still in it. True when it
    moved within `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        page.screenshot(path=str(probe), timeout=300_000)
        now = region_stats(probe, MISSION_VIEW)
        if now[0] > BLANK_COLOURS and now != loaded:
            return True
        time.sleep(POLL_S)
    return False


def _type_time(page: Any, seek_s: float) -> None:
    """Type a time into the time panel's field (seconds on the shown timeline)."""
    page.mouse.click(*TIME_FIELD)
    time.sleep(1)
    page.keyboard.press("Control+A")
    page.keyboard.type(f"{seek_s:.3f}s")
    page.keyboard.press("Enter")


def review_screenshot(rrd: Path, out: Path, seek_s: float, wait_s: float = 150.0) -> Shot:
    """Serve `rrd` with `rerun --serve-web`, open it in headless Chromium, wait (at most
    `wait_s`) for the data to arrive and be drawn, seek to `seek_s` on sim_time, wait for
    the view to settle again and save a screenshot to `out`."""
    from playwright.sync_api import sync_playwright

    grpc, web = _free_port(), _free_port()
    t0 = time.monotonic()
    server = subprocess.Popen(
        [RERUN, "--serve-web", str(rrd), "--bind", "127.0.0.1", "--port", str(grpc),
         "--web-viewer-port", str(web), "--renderer", "webgl"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,  # the `rerun` script runs the viewer binary as a child
    )  # fmt: skip
    try:
        page_url = f"http://127.0.0.1:{web}/"
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(page_url, timeout=2):
                    break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise RuntimeError("rerun --serve-web did not come up") from None
                time.sleep(0.5)
        source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
            try:
                page = browser.new_page(viewport=VIEWPORT)
                page.goto(f"{page_url}?url={source}&renderer=webgl", timeout=120_000)
                out.parent.mkdir(parents=True, exist_ok=True)
                probe = out.with_name(f"{out.stem}-probe.png")
                _settle(page, probe, wait_s)
                load_s = time.monotonic() - t0
                loaded = region_stats(probe, MISSION_VIEW)
                moved = False
                for _ in range(SEEKS):
                    _type_time(page, seek_s)
                    if moved := _moved(page, probe, loaded, SEEK_WAIT_S):
                        break
                page.screenshot(path=str(out), timeout=300_000)
            finally:
                browser.close()
    finally:
        # the whole group: terminating the wrapper script alone leaves the binary serving
        with contextlib.suppress(ProcessLookupError):
            os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(server.pid, signal.SIGKILL)
    distinct, std = region_stats(out, MISSION_VIEW)
    planned, flown = path_pixels(out, MISSION_VIEW)
    return Shot(out, distinct, std, planned, flown, moved, load_s, time.monotonic() - t0)
