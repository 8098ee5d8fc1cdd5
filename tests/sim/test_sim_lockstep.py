"""Lockstep over loopback UDP: bit-identical runs, rejected packets, SIMCTL, buttons, waypoints."""

from __future__ import annotations

import socket
import struct
import time

import pytest
from sim_helpers import lockstep, wait_until, wrench

from airobots.codecs import (
    TICK_NS,
    Button,
    EEForce,
    Omega,
    Pose,
    SimCommand,
    SimCtl,
    Waypoints,
    crc16,
    decode,
)
from airobots.models.vehicle import load_vehicle
from airobots.sim.buttons import SimButtons


def _commands(k: int) -> tuple[bytes, bytes | None]:
    """Step k of a fixed input stream: a thrust ramp with small torques, EEFORCE every 10 steps."""
    w = wrench(fx=0.3, fz=-20.0 - 0.05 * k, tx=0.001 * (k % 7), tz=0.002, ts=k)
    m = EEForce(0.5, 0.1 * ((k // 10) % 3), 0.0, 0.0, k).pack() if k % 10 == 1 else None
    return w.pack(), m


def _junk(good: bytes) -> list[bytes]:
    """Datagrams every receiver must reject: bad CRC, short, wrong length, unknown type."""
    bad_crc = bytearray(good)
    bad_crc[10] ^= 0xFF
    unknown = struct.pack("<HH", 8, 999)
    unknown += struct.pack("<H", 0) + struct.pack("<H", crc16(unknown + b"\0\0"))
    return [bytes(bad_crc), b"\x01\x02", good + b"\x00", unknown]


def _run(with_junk: bool, spin_ns: int = 0) -> tuple[list[bytes], dict[str, int]]:
    with lockstep(server_options={"lockstep_spin_ns": spin_ns}) as (_, server, client):
        foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        foreign.bind(("127.0.0.2", 0))
        try:
            for k in range(1, 61):
                w, m = _commands(k)
                if with_junk:
                    for junk in _junk(w):
                        client.send_vehicle(junk)
                        client.send_manipulator(junk)
                    # valid packets, wrong channel or wrong sender
                    client.send_manipulator(w)
                    client.send_vehicle(EEForce(9.0, 0.0, 0.0, 0.0, k).pack())
                    client.send_vehicle(Pose(1.0, 2.0, 3.0, 0.0, 0.0, 0.0, k).pack())
                    foreign.sendto(w, ("127.0.0.1", client.ports.vehicle))
                    foreign.sendto(
                        EEForce(-5.0, 0.0, 0.0, 0.0, k).pack(),
                        ("127.0.0.1", client.ports.manipulator),
                    )
                if m is not None:
                    client.send_manipulator(m)
                client.send_vehicle(w)
                client.telemetry()
        finally:
            foreign.close()
        return client.raw["POSE"], server.stats().rejected


def test_two_runs_give_byte_identical_pose_streams_and_junk_changes_nothing() -> None:
    first, rejected_first = _run(with_junk=False)
    second, _ = _run(with_junk=False)
    assert len(first) == 60
    assert first == second
    assert rejected_first == {}
    # the vehicle really flew: the stream is not trivially constant
    assert decode(first[0]) != decode(first[-1])
    with_junk, rejected = _run(with_junk=True)
    assert with_junk == first
    n = 60
    assert rejected == {
        "bad_crc": 2 * n,
        "short": 2 * n,
        "length_mismatch": 2 * n,
        "unknown_type": 2 * n,
        "wrong_channel": 3 * n,
        "foreign_source": 2 * n,
    }


def test_polling_for_commands_changes_nothing_in_the_stream() -> None:
    # `airobots sim --spin-us`: the server polls before it sleeps; the physics must not notice
    assert _run(with_junk=False, spin_ns=2_000_000)[0] == _run(with_junk=False)[0]


def test_each_packet_leaves_as_soon_as_it_is_known() -> None:
    """Listeners (cameras) before any telemetry; POSE before OMEGA is even computed."""
    with lockstep() as (sim, server, client):
        sent = server.endpoints.sent  # counted once the kernel took the datagram
        seen: dict[str, dict[str, int]] = {}
        measure = sim.gyro.measure

        def measure_after_pose(rate: tuple[float, float, float], ts: int) -> Omega:
            seen.setdefault("when the gyro is read", dict(sent))
            return measure(rate, ts)

        sim.gyro.measure = measure_after_pose  # type: ignore[method-assign]
        sim.listeners.append(lambda _t, _s: seen.setdefault("when the listeners run", dict(sent)))
        client.send_vehicle(wrench(fz=-25.0, ts=1))
        telemetry = client.rx[client.ports.telemetry]
        first, second = decode(telemetry.recv(65536)), decode(telemetry.recv(65536))
    assert seen == {"when the listeners run": {}, "when the gyro is read": {"POSE": 1}}
    assert isinstance(first, Pose) and isinstance(second, Omega)
    assert server.stats().sent == {"MSTATE": 1, "OMEGA": 1, "POSE": 1, "WAYPOINTS": 1}


def test_a_send_the_kernel_refuses_is_counted_not_fatal() -> None:
    with lockstep() as (_, server, _client):
        e = server.endpoints
        before = e.send_errors
        # broadcast without SO_BROADCAST: EACCES, not a refused port
        e.send(Pose(0, 0, 0, 0, 0, 0, 0), ("255.255.255.255", e.telemetry_dst[1]))
        assert e.send_errors == before + 1


def test_pose_timestamps_count_simulated_time() -> None:
    with lockstep() as (_, _, client):
        stamps = [client.step(wrench(ts=k))[0].timestamp for k in range(1, 6)]
    period_ticks = 10_000_000 // TICK_NS
    assert stamps == [period_ticks * k for k in range(1, 6)]


def test_simctl_pause_step_resume_and_reset() -> None:
    with lockstep() as (sim, _, client):
        client.step(wrench(ts=1))
        client.send_vehicle(SimCtl(SimCommand.PAUSE, 0, 0))
        client.send_vehicle(wrench(fz=-30.0, ts=2))  # held, but no step while paused
        client.rx[client.ports.telemetry].settimeout(0.2)
        with pytest.raises(TimeoutError):
            client.telemetry()
        client.rx[client.ports.telemetry].settimeout(5.0)
        client.send_vehicle(SimCtl(SimCommand.STEP, 3, 0))
        stamps = [client.telemetry()[0].timestamp for _ in range(3)]
        assert stamps == [200, 300, 400]
        client.send_vehicle(SimCtl(SimCommand.RESUME, 0, 0))
        for k in range(3, 40):
            pose, _, _ = client.step(wrench(fz=-30.0, ts=k))
        assert pose.z_m < -0.5  # the held 30 N thrust lifted it
        client.send_vehicle(SimCtl(SimCommand.RESET, 0, 0))
        pose, _, _ = client.step(wrench(ts=41))
        start_z = -load_vehicle().body.landed_com_height_m
        assert pose.z_m == pytest.approx(start_z, abs=3e-3)
        assert pose.timestamp == 100 * sim.steps  # the clock keeps running through a reset


def test_buttons_drop_waypoints_and_global_reset_clears_them() -> None:
    with lockstep() as (_, _, client):
        client.step(wrench(ts=1))
        first = client.waypoints()
        assert isinstance(first, Waypoints) and first.waypoints == ()
        for k in range(2, 30):
            pose, _, _ = client.step(wrench(fz=-30.0, ts=k))
        client.step(wrench(fz=-30.0, buttons=Button.DROP_WAYPOINT, ts=30))
        dropped = client.waypoints()
        assert isinstance(dropped, Waypoints) and len(dropped.waypoints) == 1
        wp = dropped.waypoints[0]
        assert wp.id == 1
        assert wp.z_m < -0.3
        client.step(wrench(fz=-30.0, ts=31))  # release: the next press is a new edge
        client.step(wrench(fz=-30.0, buttons=Button.DROP_WAYPOINT, ts=32))
        two = client.waypoints()
        assert isinstance(two, Waypoints) and [w.id for w in two.waypoints] == [1, 2]
        client.step(wrench(ts=33))
        pose, _, _ = client.step(wrench(buttons=Button.GLOBAL_RESET, ts=34))
        cleared = client.waypoints()
        assert isinstance(cleared, Waypoints) and cleared.waypoints == ()
        assert pose.z_m == pytest.approx(-load_vehicle().body.landed_com_height_m, abs=3e-3)


def test_waypoints_repeat_every_2_s_of_simulated_time() -> None:
    with lockstep() as (_, _, client):
        for k in range(1, 451):  # 4.5 s
            client.step(wrench(ts=k))
        sent = client.drain_waypoints()
    assert len(sent) == 3  # at 0.01 s, 2.01 s, 4.01 s
    assert [p.timestamp for p in sent] == [100, 20100, 40100]


def test_reset_replays_a_fresh_run_exactly() -> None:
    from sim_helpers import make_sim

    def run(sim) -> list[tuple[float, ...]]:  # type: ignore[no-untyped-def]
        out = []
        for k in range(1, 31):
            w, m = _commands(k)
            if m is not None:
                sim.apply(decode(m))
            tel = sim.step(decode(w))
            p = tel.pose
            out.append((p.x_m, p.y_m, p.z_m, p.roll_rad, p.pitch_rad, p.yaw_rad, tel.mstate.px_m))
        return out

    sim = make_sim()
    try:
        fresh = run(sim)
        sim.reset()
        again = run(sim)
    finally:
        sim.close()
    assert again == fresh


def test_manipulator_packets_never_step_the_lockstep_clock() -> None:
    with lockstep() as (sim, _, client):
        client.step(wrench(ts=1))
        for k in range(5):
            client.send_manipulator(EEForce(0.5, 0.0, 0.0, 0.0, k))
        client.rx[client.ports.telemetry].settimeout(0.2)
        with pytest.raises(TimeoutError):
            client.telemetry()
        client.rx[client.ports.telemetry].settimeout(5.0)
        assert sim.steps == 1
        _, _, mstate = client.step(wrench(ts=2))
    assert sim.steps == 2 and mstate is not None and mstate.px_m > 0.12


def test_landing_reset_button_puts_the_vehicle_down_where_it_is() -> None:
    from sim_helpers import make_sim

    sim = make_sim()
    try:
        sim.command_wrench((0.4, 0.3, -25.0), (0.0, 0.0, 0.01))
        for _ in range(40):
            sim.step()
        above = sim.vehicle_state()
        assert above.position_ned_m[2] < -0.5
        events = SimButtons(sim).apply(wrench(buttons=Button.LANDING_RESET))
        for _ in range(20):
            tel = sim.step()
    finally:
        sim.close()
    assert events == ["landing reset"]
    x, y, z = tel.vehicle.position_ned_m
    assert (x, y) == pytest.approx(above.position_ned_m[:2], abs=2e-3)
    assert z == pytest.approx(-load_vehicle().body.landed_com_height_m, abs=2e-3)
    assert tel.vehicle.yaw_rad == pytest.approx(above.yaw_rad, abs=1e-3)
    assert sim.vehicle_command.force_frd_n == (0.0, 0.0, 0.0)


def test_allow_from_accepts_another_host() -> None:
    with lockstep(server_options={"allow_from": ("127.0.0.2",)}) as (_, server, client):
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other.bind(("127.0.0.2", 0))
        try:
            other.sendto(wrench(ts=1).pack(), ("127.0.0.1", client.ports.vehicle))
            pose, _, _ = client.telemetry()  # telemetry still goes to the ground station
        finally:
            other.close()
        assert pose.timestamp == 100
        assert server.stats().rejected == {}


HUGE_STEP = 2_000_000_000  # hours of PyBullet at full speed


def test_stop_ends_a_huge_simctl_step_promptly() -> None:
    with lockstep() as (sim, server, client):
        client.send_vehicle(SimCtl(SimCommand.STEP, HUGE_STEP, 0))
        assert wait_until(lambda: sim.steps >= 20)  # it is inside the STEP
        server.stop()
        t0 = time.monotonic()
        server.join(5.0)
        assert server._thread is not None and not server._thread.is_alive()
        assert time.monotonic() - t0 < 2.0
        assert sim.steps < HUGE_STEP


def test_the_duration_ends_a_huge_simctl_step() -> None:
    lines: list[str] = []
    duration_ns = 30 * 10_000_000  # 30 steps
    with lockstep(server_options={"duration_ns": duration_ns}, log=lines.append) as (
        sim,
        server,
        client,
    ):
        client.send_vehicle(SimCtl(SimCommand.STEP, HUGE_STEP, 0))
        server.join(10.0)
        assert server._thread is not None and not server._thread.is_alive()
        assert sim.time_ns == duration_ns
        assert any(f"STEP {HUGE_STEP} ended after 30 steps" in line for line in lines)
