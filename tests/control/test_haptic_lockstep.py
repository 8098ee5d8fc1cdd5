"""Haptics in lockstep against the real simulator over real UDP on 127.0.0.1.

- The inspection mission flown with a HAPTIC output: one HAPTIC a step, the
  wall's reaction (about -2 N along the tool axis) while sliding at 2 N, zero
  with Contact 0 in free air.
- Telemanipulation: HAPTICDEV positions from a script drive the tool in free
  flight; it follows the scaled handle within 2 mm in free air, stays put
  while the clutch is held, and pushed far into a wall it presses no harder
  than the mission's force.
"""

from __future__ import annotations

import itertools
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from airobots.codecs import DEFAULT_PORTS, Haptic, HapticDev, Joystick, decode
from airobots.control.gains import load_gains
from airobots.control.haptic_io import HapticLink, UdpHapticOutput
from airobots.control.pilot import MissionPilot
from airobots.control.station import ReceivedTelemetry, StationConfig, StationCore, StationStep
from airobots.control.udp import GroundStation, GroundStationOptions
from airobots.models.mission import load_mission
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import bind_udp, free_port_offset
from airobots.sim.server import ServerOptions, SimServer
from airobots.sim.simulator import Simulator

pytestmark = pytest.mark.slow
S = 1_000_000_000


@dataclass
class Row:
    """One period: what the station saw, decided and sent to the hand."""

    t_s: float
    phase: str
    mode: str
    mstate_pos_m: np.ndarray
    mstate_force_n: np.ndarray
    target_m: np.ndarray | None
    haptic: list[Haptic] = field(default_factory=list)


Hook = Callable[[float, "Rig"], None]


@dataclass
class Rig:
    """The flight's sockets and state, for a hook to drive."""

    core: StationCore
    gs: GroundStation
    link: HapticLink
    tx: socket.socket
    rows: list[Row]

    def joystick(self, buttons: int) -> None:
        joy = Joystick(512, 512, 512, 512, buttons, 0)
        self.tx.sendto(joy.pack(), ("127.0.0.1", self.gs.options.ports.joystick))

    def handle(self, dev: HapticDev) -> None:
        self.tx.sendto(dev.pack(), ("127.0.0.1", self.gs.options.ports.hapticdev))


def fly_with_haptics(
    duration_s: float,
    hook: Hook | None = None,
    autopilot: bool = False,
    scene: Path | None = None,
    gains_file: Path | None = None,
) -> Rig:
    vehicle = load_vehicle()
    gains = load_gains(gains_file)
    mission = load_mission()
    core = StationCore(vehicle, gains, mission, StationConfig.for_mission(mission))
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    sim = Simulator(vehicle, load_scene(scene))
    server = SimServer(sim, ServerOptions(ports=ports, lockstep=True))
    hand = bind_udp(0)  # the haptic device driver's port
    link = HapticLink(core, UdpHapticOutput("127.0.0.1", hand.getsockname()[1]), ports.hapticdev)
    rows: list[Row] = []
    box: list[Rig] = []

    def on_step(step: StationStep, tel: ReceivedTelemetry) -> None:
        m = tel.mstate
        assert m is not None
        target = link.teleop.target_base_m.copy() if link.teleop.active else None
        link.on_step(step, tel)
        row = Row(
            step.time_ns / S,
            step.phase,
            step.mode.value,
            np.array([m.px_m, m.py_m, m.pz_m]),
            np.array([m.fx_n, m.fy_n, m.fz_n]),
            target,
        )
        while True:  # this period's HAPTIC, straight off the loopback
            try:
                packet = decode(hand.recv(100))
            except BlockingIOError:
                break
            assert isinstance(packet, Haptic)
            row.haptic.append(packet)
        rows.append(row)
        if hook is not None:
            hook(row.t_s - rows[0].t_s, box[0])

    gs = GroundStation(
        core,
        GroundStationOptions(ports=ports, duration_ns=int(duration_s * S)),
        pilot=MissionPilot(land=mission.land) if autopilot else None,
        on_step=on_step,
    )
    rig = Rig(core, gs, link, socket.socket(socket.AF_INET, socket.SOCK_DGRAM), rows)
    box.append(rig)
    thread = server.start()
    try:
        gs.kick()
        gs.run(lockstep=True)
    finally:
        server.stop()
        thread.join(5.0)
        server.close()
        gs.close()
        link.close()
        sim.close()
        hand.close()
        rig.tx.close()
    return rig


def test_inspection_mission_sends_the_walls_reaction_every_step() -> None:
    rig = fly_with_haptics(90.0, autopilot=True)
    rows = rig.rows
    assert rig.gs.pilot is not None and rig.gs.pilot.done
    assert all(len(r.haptic) == 1 for r in rows)  # one HAPTIC a step, none lost
    assert rig.link.sent == rig.gs.steps == len(rows) > 3000
    sliding = [r for r in rows if r.phase == "slide"]
    assert len(sliding) > 400
    fx = np.array([r.haptic[0].fx_n for r in sliding])
    assert all(r.haptic[0].contact == 1 for r in sliding)
    assert fx.mean() == pytest.approx(-2.0, rel=0.1)  # gain 1: the reaction of a 2 N push
    assert np.allclose(fx, [-r.mstate_force_n[0] for r in sliding], atol=2e-6)
    lateral = np.array([[r.haptic[0].fy_n, r.haptic[0].fz_n] for r in sliding])
    assert np.abs(lateral).max() < 0.5 * np.abs(fx).min()
    # free air: before the approach and after the retract, exactly zero and Contact 0
    free = [r for r in rows if np.linalg.norm(r.mstate_force_n) < 0.05]
    assert len(free) > 2000
    assert all(r.haptic[0] == Haptic(0.0, 0.0, 0.0, 0, r.haptic[0].timestamp) for r in free)
    ticks = [r.haptic[0].timestamp for r in rows]
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)  # stamped by the step


WALL_FACE_M = 0.40  # north of the start: the tool tip at rest is 0.335 m ahead of the CoM
SCALE = 0.5
TAKE_OFF = [(0.05, 8), (0.1, 0), (0.2, 160), (4.5, 0)]


def _buttons(t: float) -> int:
    value = 0
    for start, buttons in TAKE_OFF:
        if t >= start:
            value = buttons
    return value


CLUTCH = (16.0, 17.0)  # held: the handle moves 3 cm, the tool stays
RECENTRED_M = 0.03


def _handle_m(t: float) -> tuple[float, float, float]:
    """The operator's hand: still, a slow circle in free air, the clutch, a push into the wall."""
    if t < 6.0:
        return (0.0, 0.0, 0.0)
    if t < CLUTCH[0]:
        w = 2 * np.pi * 0.1 * (t - 6.0)
        return (0.025 * np.sin(w), 0.04 * (1 - np.cos(w)) / 2, -0.02 * np.sin(w))
    if t < CLUTCH[1]:
        return (RECENTRED_M * (t - CLUTCH[0]), 0.0, 0.0)
    if t < CLUTCH[1] + 3.0:  # far past the wall (scaled: 7 cm past home)
        return (RECENTRED_M + 0.14 * (t - CLUTCH[1]) / 3.0, 0.0, 0.0)
    return (RECENTRED_M + 0.14, 0.0, 0.0)


def _device_buttons(t: float) -> int:
    return 1 if CLUTCH[0] <= t < CLUTCH[1] else 0


def test_handle_drives_the_tool_and_the_push_stays_within_the_missions_force(
    tmp_path: Path,
) -> None:
    scene = tmp_path / "near_wall.toml"
    scene.write_text(
        "[[box]]\n"
        'name = "mockup_wall"\n'
        "size_m = [0.1, 2.0, 2.5]\n"
        f"center_ned_m = [{WALL_FACE_M + 0.05}, 0.0, -1.25]\n"
        "yaw_rad = 0.0\nfriction = 0.3\nrestitution = 0.0\n"
        "stiffness_n_m = 0.0\ndamping_n_s_m = 0.0\n"
        'texture = ""\nrgba = [0.75, 0.72, 0.68, 1.0]\n'
    )
    gains = tmp_path / "gains.toml"
    gains.write_text(f"[haptic]\nscale = {SCALE}\n")

    def hook(t: float, rig: Rig) -> None:
        rig.joystick(_buttons(t))
        px, py, pz = _handle_m(t)
        rig.handle(HapticDev(px, py, pz, _device_buttons(t), int(t * 1e4)))

    rig = fly_with_haptics(26.0, hook, scene=scene, gains_file=gains)
    rows = rig.rows
    t0 = rows[0].t_s
    assert rig.link.received["HAPTICDEV"] >= len(rows) - 2 and rig.link.rejected.total == 0
    home = np.array(load_vehicle().manipulator.home_base_m)
    # free air: the tool follows the scaled handle (the reference of the period before)
    errors = []
    for prev, row in itertools.pairwise(rows):
        if 7.0 <= row.t_s - t0 < 16.0:
            assert row.mode == "free_flight" and prev.target_m is not None
            # really in free air, and nothing to render
            assert np.linalg.norm(row.mstate_force_n) < 0.05
            assert row.haptic[0] == Haptic(0.0, 0.0, 0.0, 0, row.haptic[0].timestamp)
            errors.append(np.linalg.norm(row.mstate_pos_m - prev.target_m))
    assert len(errors) > 800
    assert max(errors) < 0.002
    # and the reference is the scaled handle: home + SCALE * handle (a period's latency)
    row = next(r for r in rows if r.t_s - t0 >= 10.0)
    assert row.target_m is not None
    assert np.allclose(
        row.target_m, home + SCALE * np.array(_handle_m(row.t_s - t0 - 0.02)), atol=4e-4
    )
    # clutch held: the handle moves on, the tool's reference and the tool stay
    clutched = [r for r in rows if CLUTCH[0] + 0.05 <= r.t_s - t0 < CLUTCH[1]]
    assert len(clutched) > 90 and rig.link.teleop.clutch_mask == 1
    still = clutched[0].target_m
    assert all(np.array_equal(r.target_m, still) for r in clutched)
    assert max(np.linalg.norm(r.mstate_pos_m - still) for r in clutched) < 0.002
    # released: the tool carries on from there, the handle's new place its centre
    row = next(r for r in rows if r.t_s - t0 >= CLUTCH[1] + 1.0)
    moved = np.array(_handle_m(row.t_s - t0 - 0.02)) - [RECENTRED_M, 0.0, 0.0]
    assert np.allclose(row.target_m, still + SCALE * moved, atol=4e-4)
    # pushed 7 cm into the wall: the station's force control caps the push at 2 N
    pushing = [r for r in rows if r.t_s - t0 >= CLUTCH[1]]
    fx = np.array([r.mstate_force_n[0] for r in pushing])
    limit = load_mission().contacts[0].force_n
    assert fx.max() > 0.9 * limit  # it did press, and the limit is what held it
    assert fx.max() <= limit * 1.05
    held = np.array([r.mstate_force_n[0] for r in rows if r.t_s - t0 >= 22.0])
    assert held.mean() == pytest.approx(limit, rel=0.05)
    # and the operator feels it
    assert all(r.haptic[0].contact == 1 for r in rows if r.t_s - t0 >= 22.0)
