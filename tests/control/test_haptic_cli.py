"""`airobots gs --haptic udp:...` against `airobots sim`, and the `airobots haptic` driver."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from airobots.codecs import Haptic, HapticDev, PacketType, decode
from airobots.control.haptic_io import handle_from_axes, run_driver
from airobots.net import bind_udp, free_port_offset

AIROBOTS = str(Path(sys.executable).parent / "airobots")


def test_handle_from_axes() -> None:
    dev = handle_from_axes([0.5, -1.0, 0.0, 0.25], [True, False, True], 0.04, 123)
    assert dev == HapticDev(0.04, 0.02, 0.01, 0b101, 123)  # stick forward = handle forward
    assert handle_from_axes([float("nan")], [], 0.04, 0) == HapticDev(0.0, 0.0, 0.0, 0, 0)


def test_driver_sends_hapticdev_and_takes_haptic_over_udp() -> None:
    gs = bind_udp(0, blocking=True)
    listen = bind_udp(0)
    gs.settimeout(10.0)
    got: list[Haptic] = []

    def ground_station() -> None:
        """Answers each HAPTICDEV with a HAPTIC, and one bad datagram."""
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dst = ("127.0.0.1", listen.getsockname()[1])
        tx.sendto(b"\x00\x01", dst)  # rejected, counted
        for k in range(5):
            packet = decode(gs.recv(100))
            assert isinstance(packet, HapticDev)
            tx.sendto(Haptic(-0.5 * k, 0.0, 0.0, 1, k).pack(), dst)
        tx.close()

    thread = threading.Thread(target=ground_station)
    thread.start()
    sent, received, rejected = run_driver(
        lambda: ([0.0, -0.5, 0.0, 0.0], [True]),
        ("127.0.0.1", gs.getsockname()[1]),
        listen,
        0.05,
        duration_s=0.3,
        on_haptic=got.append,
    )
    thread.join(10.0)
    gs.close()
    listen.close()
    assert sent == 30 and rejected.as_dict() == {"short": 1}
    assert received == len(got) >= 4 and got[1] == Haptic(-0.5, 0.0, 0.0, 1, 1)


def test_driver_without_a_joystick_is_one_line() -> None:
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    out = subprocess.run(
        [AIROBOTS, "haptic", "--udp", "127.0.0.1:9", "--duration", "0.1"],
        capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        "error: no joystick 0: SDL sees 0 device(s) (see `airobots joystick --list`)"
    ]
    bad = subprocess.run([AIROBOTS, "haptic", "--device", "joy"], capture_output=True, text=True)
    assert bad.returncode == 2 and "expected sdl or sdl:INDEX, got 'joy'" in bad.stderr


@pytest.mark.slow
def test_gs_haptic_udp_sends_one_haptic_a_period(tmp_path: Path) -> None:
    offset = str(free_port_offset())
    hand = bind_udp(0, blocking=True)
    hand.settimeout(0.5)
    port = hand.getsockname()[1]
    sim = subprocess.Popen(
        [AIROBOTS, "sim", "--lockstep", "--port-offset", offset],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    # the station's 30 s for a first telemetry starts once the simulator listens (its
    # start-up, pybullet's import, takes seconds on a loaded machine)
    assert sim.stderr is not None
    while "simulator lockstep on" not in (line := sim.stderr.readline()):
        assert line, "the simulator ended before it listened"
    received: list[Haptic] = []

    def driver() -> None:
        while True:
            try:
                packet = decode(hand.recv(100))
            except TimeoutError:
                if received:
                    return
                continue
            assert isinstance(packet, Haptic)
            received.append(packet)

    thread = threading.Thread(target=driver, daemon=True)
    thread.start()
    try:
        gs = subprocess.run(
            [AIROBOTS, "gs", "--lockstep", "--port-offset", offset, "--duration", "2",
             "--haptic", f"udp:127.0.0.1:{port}", "--stats-json", "-"],
            capture_output=True, text=True, timeout=180,
        )  # fmt: skip
    finally:
        sim.terminate()
        sim.communicate(timeout=30)
        thread.join(15.0)
        hand.close()
    assert gs.returncode == 0, gs.stderr
    lines = gs.stdout.strip().splitlines()
    assert f"HAPTIC to 127.0.0.1:{port}, HAPTICDEV on {9011 + int(offset)}" in lines[0]
    stats = json.loads(lines[-1])
    assert stats["haptic"]["sent"] == stats["steps"] == len(received) > 150
    # landed, engine off: free air, nothing to feel
    assert all(p == Haptic(0.0, 0.0, 0.0, 0, p.timestamp) for p in received)
    assert [p.timestamp for p in received] == sorted(p.timestamp for p in received)
    assert PacketType.HAPTIC.name not in stats["sent"]  # the link counts its own
