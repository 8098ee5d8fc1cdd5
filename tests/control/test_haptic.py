"""Force feedback and the handle-to-tool mapping (control/haptic.py), and the SDL outputs."""

from __future__ import annotations

import os
import subprocess
import sys
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from airobots.codecs import Haptic, HapticDev, MState
from airobots.control.ee_controller import ToolCommand, ToolReading
from airobots.control.gains import load_gains
from airobots.control.haptic import ForceFeedback, Telemanipulation, force_limit_n
from airobots.control.haptic_io import (
    LEVEL_MAX,
    RumbleOutput,
    SdlConstantForce,
    open_sdl_output,
    parse_haptic_spec,
    sdl_direction,
)
from airobots.errors import ControlError
from airobots.models.mission import load_mission
from airobots.models.vehicle import load_vehicle

GAINS = load_gains()
H = GAINS.haptic
PARAMS = load_vehicle().manipulator


def ms(fx: float, fy: float = 0.0, fz: float = 0.0) -> MState:
    return MState(0.13, 0.0, 0.0, 0.0, fx, fy, fz, 7)


def test_reaction_of_the_wall_with_gain_one() -> None:
    fb = ForceFeedback(H)
    assert H.gain == 1.0
    out = fb.update(ms(2.0, 0.1))
    assert out == Haptic(-2.0, -0.1, 0.0, 1, 7)
    assert fb.update(ms(0.0)) == Haptic(0.0, 0.0, 0.0, 0, 7)  # free air: zero, Contact 0
    assert fb.update(None, 9) == Haptic(0.0, 0.0, 0.0, 0, 9)  # no MSTATE: nothing rendered


def test_saturates_at_the_device_limit_along_the_force() -> None:
    fb = ForceFeedback(H)
    out = fb.update(ms(10.0, 0.0, -10.0))
    assert np.hypot(out.fx_n, out.fz_n) == pytest.approx(H.max_force_n, abs=2e-6)
    assert out.fx_n == pytest.approx(-out.fz_n, abs=1e-6) and out.fx_n < 0 and out.contact == 1
    strong = ForceFeedback(type(H)(**{**_fields(H), "gain": 3.0}))
    assert strong.update(ms(1.0)).fx_n == pytest.approx(-3.0)  # gain k, under the limit
    assert strong.update(ms(2.0)).fx_n == pytest.approx(-H.max_force_n)


def _fields(g: Any) -> dict[str, Any]:
    return {name: getattr(g, name) for name in g.__slots__}


def test_contact_hysteresis() -> None:
    fb = ForceFeedback(H)
    lo, hi = H.release_threshold_n, H.contact_threshold_n
    assert 0 < lo < hi
    between = 0.5 * (lo + hi)
    assert fb.update(ms(between)).contact == 0  # rising: not yet
    assert fb.update(ms(hi + 0.01)).contact == 1
    held = fb.update(ms(between))  # falling: still touching, still rendered
    assert held.contact == 1 and held.fx_n == pytest.approx(-between)
    assert fb.update(ms(lo - 0.01)) == Haptic(0.0, 0.0, 0.0, 0, 7)
    assert fb.update(ms(between)).contact == 0


def test_force_limit_is_the_missions() -> None:
    assert force_limit_n(load_mission(), H) == 2.0
    assert force_limit_n(None, H) == H.force_limit_n


def _teleop() -> Telemanipulation:
    return Telemanipulation(H, GAINS.manipulator, PARAMS, 2.0)


def test_handle_maps_scaled_to_the_tool_with_a_clutch() -> None:
    t = _teleop()
    home = np.array(PARAMS.home_base_m)
    assert not t.active
    t.take(HapticDev(0.02, -0.01, 0.005, 0, 0))
    assert t.active and np.allclose(
        t.target_base_m, home + H.scale * np.array([0.02, -0.01, 0.005])
    )
    before = t.target_base_m.copy()
    clutch = int(H.clutch_button)
    t.take(HapticDev(0.0, 0.0, 0.0, clutch, 1))  # re-centre the handle, clutch held
    assert np.allclose(t.target_base_m, before)
    t.take(HapticDev(0.01, 0.0, 0.0, 0, 2))  # released: moves on from where the tool was
    assert np.allclose(t.target_base_m, before + H.scale * np.array([0.01, 0.0, 0.0]))
    t.take(HapticDev(1.0, 1.0, 0.0, 0, 3))  # far out: clamped to the workspace
    target = t.target_base_m
    assert target[0] == PARAMS.workspace_x_max_m
    assert np.hypot(target[1], target[2]) == pytest.approx(PARAMS.workspace_radius_m)


def test_push_into_a_wall_never_exceeds_the_limit() -> None:
    t = _teleop()
    t.take(HapticDev(0.07, 0.0, 0.0, 0, 0))  # far behind the wall
    stuck = ToolReading(np.array([0.13, 0.0, 0.0]), np.array([1.9, 0.0, 0.0]), 0.0)
    own = ToolCommand(np.zeros(3), 0.001, True)
    g = np.array([0.0, 0.0, 9.81])
    pushes = [t.command(stuck, own, g, 0.01).force_base_n[0] for _ in range(500)]
    assert max(pushes) == pytest.approx(2.0)  # reached the limit, never beyond
    assert t.command(stuck, own, g, 0.01).tau_tool_nm == 0.001


def test_haptic_spec() -> None:
    assert parse_haptic_spec("udp:127.0.0.1:9050").port == 9050
    assert parse_haptic_spec("sdl").index == 0 and parse_haptic_spec("sdl:2").index == 2
    for bad in ("udp:9050", "sdl:x", "tcp:1:2", "udp:h:70000"):
        with pytest.raises(ControlError, match="--haptic"):
            parse_haptic_spec(bad)


def test_sdl_direction_is_where_the_force_comes_from() -> None:
    # the wall pushes the hand back, towards the operator (base -x): it comes from the north
    assert sdl_direction(-2.0, 0.0, 0.0) == (0, -10_000, 0)
    assert sdl_direction(0.0, 1.0, 0.0) == (-10_000, 0, 0)  # pushes right: comes from the west


class FakeSdl:
    """pysdl2 at its boundary: the real constants and effect structures, a recorded device."""

    def __init__(self, haptics: int, features: int) -> None:
        import sdl2

        self.real = sdl2
        self.haptics = haptics
        self.features = features
        self.calls: list[tuple[str, Any]] = []
        self.levels: list[tuple[int, tuple[int, int, int]]] = []

    def __getattr__(self, name: str) -> Any:
        value = getattr(self.real, name)
        if callable(value) and name.startswith("SDL_") and not isinstance(value, type):
            raise AssertionError(f"the stand-in has no {name}")
        return value

    def SDL_Init(self, flags: int) -> int:
        self.calls.append(("init", flags))
        return 0

    def SDL_NumHaptics(self) -> int:
        return self.haptics

    def SDL_HapticOpen(self, index: int) -> Any:
        self.calls.append(("open", index))
        return SimpleNamespace(index=index)

    def SDL_HapticName(self, index: int) -> bytes:
        return b"Stand-in Falcon"

    def SDL_HapticQuery(self, device: Any) -> int:
        return self.features

    def SDL_HapticNewEffect(self, device: Any, effect: Any) -> int:
        e = effect._obj
        assert e.type == self.real.SDL_HAPTIC_CONSTANT
        assert e.constant.direction.type == self.real.SDL_HAPTIC_CARTESIAN
        assert e.constant.length == self.real.SDL_HAPTIC_INFINITY
        return 3

    def SDL_HapticRunEffect(self, device: Any, effect_id: int, iterations: int) -> int:
        self.calls.append(("run", effect_id))
        return 0

    def SDL_HapticUpdateEffect(self, device: Any, effect_id: int, effect: Any) -> int:
        c = effect._obj.constant
        self.levels.append((c.level, (c.direction.dir[0], c.direction.dir[1], c.direction.dir[2])))
        return 0

    def SDL_HapticStopEffect(self, device: Any, effect_id: int) -> int:
        self.calls.append(("stop", effect_id))
        return 0

    def SDL_HapticDestroyEffect(self, device: Any, effect_id: int) -> None:
        self.calls.append(("destroy", effect_id))

    def SDL_HapticClose(self, device: Any) -> None:
        self.calls.append(("close", device.index))

    def SDL_GetError(self) -> bytes:
        return b"stand-in error"


def test_sdl_constant_force_on_a_force_feedback_device() -> None:
    import sdl2

    fake = FakeSdl(haptics=2, features=sdl2.SDL_HAPTIC_CONSTANT | sdl2.SDL_HAPTIC_GAIN)
    out = open_sdl_output(1, H.max_force_n, sdl=fake, rumble_pad=lambda i: None)
    assert isinstance(out, SdlConstantForce) and "Stand-in Falcon" in out.description
    assert ("open", 1) in fake.calls and ("run", 3) in fake.calls
    out.render(Haptic(-2.0, 0.0, 0.0, 1, 0))
    out.render(Haptic(-40.0, 0.0, 0.0, 1, 1))  # saturates at the device's full level
    out.render(Haptic(0.0, 0.0, 0.0, 0, 2))
    assert fake.levels == [
        (round(2.0 / H.max_force_n * LEVEL_MAX), (0, -10_000, 0)),
        (LEVEL_MAX, (0, -10_000, 0)),
        (0, (0, 10_000, 0)),
    ]
    out.close()
    assert fake.calls[-3:] == [("stop", 3), ("destroy", 3), ("close", 1)]


def test_sdl_falls_back_to_rumble_then_to_one_line() -> None:
    import sdl2

    class Pad:
        def __init__(self) -> None:
            self.rumbles: list[tuple[float, float, int]] = []

        def get_name(self) -> str:
            return "Stand-in Pad"

        def rumble(self, low: float, high: float, ms_: int) -> bool:
            self.rumbles.append((low, high, ms_))
            return True

        def stop_rumble(self) -> None:
            self.rumbles.append((0.0, 0.0, 0))

    pad = Pad()
    no_constant = FakeSdl(haptics=1, features=sdl2.SDL_HAPTIC_SINE)
    out = open_sdl_output(0, 4.0, sdl=no_constant, rumble_pad=lambda i: pad)
    assert isinstance(out, RumbleOutput) and ("close", 0) in no_constant.calls
    out.render(Haptic(-2.0, 0.0, 0.0, 1, 0))
    out.render(Haptic(0.0, 0.0, 0.0, 0, 1))
    assert pad.rumbles == [(0.5, 0.5, 100), (0.0, 0.0, 0)]
    with pytest.raises(ControlError, match=r"^no force feedback on SDL device 0: SDL haptic 0 has"):
        open_sdl_output(0, 4.0, sdl=FakeSdl(1, sdl2.SDL_HAPTIC_SINE), rumble_pad=lambda i: None)


def test_no_device_is_one_line_with_real_sdl(tmp_path: Any) -> None:
    """Real pysdl2 and pygame SDL, dummy video, no joystick: one line, exit 1, no traceback."""
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    out = subprocess.run(
        [sys.executable, "-m", "airobots_cli", "gs", "--haptic", "sdl", "--duration", "0.1",
         "--port-offset", "0"],
        capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 1, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr
    assert "no force feedback on SDL device 0: SDL sees 0 haptic device(s)" in lines[0]
