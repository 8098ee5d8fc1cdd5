"""Which PyBullet renderer draws the camera images: TinyRenderer or the EGL plugin.

TinyRenderer (CPU, one thread) runs everywhere. PyBullet's EGL plugin renders
with OpenGL where the machine has a GPU; it must be loaded into a client
before any body is created, or those bodies stay invisible to it. `auto`
takes EGL only when its OpenGL renderer is hardware: Mesa's software
rasterisers (llvmpipe, softpipe) measured slower than TinyRenderer on the
default scene (bench/cameras.py) and spread over every core, which the
control loop needs.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import importlib.util
import os
import re
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass

import pybullet as pb

from airobots.errors import SimError
from airobots.sim.quiet_bullet import quiet_connect

RENDERER_CHOICES = ("auto", "tiny", "egl")
SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast", "swiftshader")


@dataclass(frozen=True, slots=True)
class Backend:
    """The renderer in use: `name` (tiny | egl), PyBullet's flag, and a line saying why."""

    name: str
    flag: int
    detail: str


TINY = Backend("tiny", pb.ER_TINY_RENDERER, "TinyRenderer (CPU)")


def _egl_plugin_path() -> str | None:
    spec = importlib.util.find_spec("eglRenderer")
    return spec.origin if spec is not None and spec.origin else None


@contextlib.contextmanager
def _c_output_captured() -> Iterator[list[str]]:
    """Capture what C code prints on stdout and stderr (the EGL plugin prints its GL strings
    and teardown notes there); the list receives the text on exit."""
    libc = ctypes.CDLL(None)
    out: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = (os.dup(1), os.dup(2))
        libc.fflush(None)
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield out
        finally:
            libc.fflush(None)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            sink.seek(0)
            out.append(sink.read().decode(errors="replace"))


def _load_plugin(client_id: int, path: str) -> int:
    return int(pb.loadPlugin(path, "_eglRendererPlugin", physicsClientId=client_id))


@functools.cache
def probe_egl() -> str | None:
    """The OpenGL renderer string the EGL plugin gets here, or None if it does not load.

    Probed once per process in a throw-away client: unloading the plugin leaves
    a client that TinyRenderer no longer draws.
    """
    path = _egl_plugin_path()
    if path is None:
        return None
    with _c_output_captured() as printed:
        client = quiet_connect(pb.DIRECT)
        try:
            plugin = _load_plugin(client, path)
        finally:
            pb.disconnect(physicsClientId=client)
    if plugin < 0:
        return None
    found = re.search(r"GL_RENDERER=(.*)", "".join(printed))
    return found.group(1).strip() if found else "unknown OpenGL renderer"


def resolve_renderer(choice: str = "auto") -> tuple[str, str]:
    """What `choice` (auto | tiny | egl) becomes on this machine: (`tiny` or `egl`, the line
    saying why). `egl` where it does not load is a SimError."""
    if choice not in RENDERER_CHOICES:
        raise SimError(f"renderer must be one of {', '.join(RENDERER_CHOICES)}, got {choice!r}")
    if choice == "tiny":
        return "tiny", TINY.detail
    gl = probe_egl()
    if gl is None:
        if choice == "egl":
            raise SimError("PyBullet's EGL renderer does not load on this machine")
        return "tiny", "TinyRenderer (CPU): no EGL renderer here"
    if choice == "auto" and any(s in gl.lower() for s in SOFTWARE_GL):
        return (
            "tiny",
            f"TinyRenderer (CPU): EGL has only the software rasteriser {gl.split(' (')[0]}",
        )
    return "egl", f"EGL ({gl})"


def select_backend(client_id: int, choice: str = "auto") -> Backend:
    """Pick and set up the renderer of `client_id` (call before creating bodies).

    `choice`: `tiny`; `egl` (a SimError if the plugin does not load); `auto`
    (EGL on hardware OpenGL, else TinyRenderer). The returned `detail` is the
    one line to print.
    """
    name, detail = resolve_renderer(choice)
    if name == "tiny":
        return Backend(TINY.name, TINY.flag, detail)
    path = _egl_plugin_path()
    assert path is not None  # the probe found it
    with _c_output_captured():
        plugin = _load_plugin(client_id, path)
    if plugin < 0:
        raise SimError("PyBullet's EGL renderer loaded in a probe but not in this client")
    return Backend("egl", pb.ER_BULLET_HARDWARE_OPENGL, detail)
