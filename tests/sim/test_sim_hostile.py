"""Hostile and lossy links at the simulator: background STEP counts, repeats, source ports."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sim_helpers import Client, lockstep, wait_until, wrench

from airobots.codecs import DEFAULT_PORTS, EEForce, Pose, SimCommand, SimCtl, decode
from airobots.net import free_port_offset

UINT32_MAX = 4_294_967_295
PERIOD_S = 0.01


def _arrivals(client: Client, seconds: float) -> list[tuple[float, Pose]]:
    """(monotonic arrival s, POSE) of every POSE that comes in `seconds`."""
    sock = client.rx[client.ports.telemetry]
    sock.settimeout(0.02)
    out: list[tuple[float, Pose]] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            pkt = decode(sock.recv(65536))
        except TimeoutError:
            continue
        if isinstance(pkt, Pose):
            out.append((time.monotonic(), pkt))
    return out


def _stops_within_a_period(client: Client, command: SimCtl) -> list[tuple[float, Pose]]:
    """Send `command`; assert the count's POSEs stop one period after it; returns the rest."""
    sent = time.monotonic()
    client.send_vehicle(command)
    after = _arrivals(client, 0.5)
    # 150 ms of slack for a loaded machine (a CI run saw the last POSE 52 ms after RESET): a
    # count that went on would fill the whole 0.5 s window, one POSE every ~2 ms
    late = [t - sent for t, _ in after if t - sent > PERIOD_S + 0.15]
    assert len(late) <= 1, f"{len(late)} POSEs came {max(late):.3f} s after {command.command.name}"
    return after


@pytest.mark.parametrize("ends_it", [SimCommand.PAUSE, SimCommand.RESET, SimCommand.STEP])
def test_a_huge_step_in_real_time_is_a_background_count(ends_it: SimCommand) -> None:
    lines: list[str] = []
    options = {"lockstep": False, "realtime_priority": False}
    with lockstep(server_options=options, log=lines.append) as (sim, server, client):
        client.send_vehicle(SimCtl(SimCommand.PAUSE, 0, 0))
        assert wait_until(lambda: server.paused)
        client.send_vehicle(SimCtl(SimCommand.STEP, UINT32_MAX, 0))
        running = _arrivals(client, 1.0)
        assert len(running) > 150  # back to back, faster than real time
        arg = 5 if ends_it == SimCommand.STEP else 0
        _stops_within_a_period(client, SimCtl(ends_it, arg, 0))
        steps = sim.steps
        time.sleep(0.2)
        if ends_it == SimCommand.STEP:  # the new count replaced the old one, and ran out
            assert any("STEP 5 done" in line for line in lines)
        assert sim.steps == steps  # stays paused
    assert any(f"STEP {UINT32_MAX} ended after" in line for line in lines)


@pytest.mark.alone
def test_resume_ends_a_count_and_goes_back_to_real_time() -> None:
    options = {"lockstep": False, "realtime_priority": False}
    with lockstep(server_options=options) as (sim, server, client):
        client.send_vehicle(SimCtl(SimCommand.STEP, UINT32_MAX, 0))
        assert wait_until(lambda: sim.steps > 100)
        client.send_vehicle(SimCtl(SimCommand.RESUME, 0, 0))
        time.sleep(0.1)
        start = sim.steps
        time.sleep(0.5)
        assert 30 <= sim.steps - start <= 70  # 100 Hz again
        assert not server.paused


def test_lockstep_step_count_is_served_between_steps() -> None:
    with lockstep() as (sim, server, client):
        client.send_vehicle(SimCtl(SimCommand.STEP, UINT32_MAX, 0))
        assert wait_until(lambda: sim.steps > 20)
        client.send_vehicle(SimCtl(SimCommand.PAUSE, 0, 0))
        assert wait_until(lambda: server.paused, 1.0)
        steps = sim.steps
        time.sleep(0.2)
        assert sim.steps == steps


def test_a_resent_command_is_a_repeat_not_a_new_step() -> None:
    with lockstep() as (sim, server, client):
        first = client.step(wrench(fz=-5.0, ts=7), EEForce(0.5, 0.0, 0.0, 0.0, 7))
        raw = {k: list(v) for k, v in client.raw.items()}
        again = client.step(wrench(fz=-5.0, ts=7), EEForce(0.5, 0.0, 0.0, 0.0, 7))
        assert again == first and sim.steps == 1
        assert client.raw["POSE"][-1] == raw["POSE"][-1]  # the same bytes again
        nxt = client.step(wrench(fz=-5.0, ts=8))
        assert nxt[0].timestamp == first[0].timestamp + 100 and sim.steps == 2
        assert server.stats().repeats == 1


def test_commands_from_another_port_of_the_gs_host_are_foreign() -> None:
    with lockstep() as (sim, server, client):
        client.step(wrench(ts=1))
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other.bind(("127.0.0.1", 0))
        try:
            dst = ("127.0.0.1", client.ports.vehicle)
            for k in range(1000):
                other.sendto(wrench(fz=-30.0, ts=10 + k).pack(), dst)
            # the supervisor's SIMCTL comes from any port of the host (airobots send)
            other.sendto(SimCtl(SimCommand.PAUSE, 0, 0).pack(), dst)
            assert wait_until(lambda: server.paused)
        finally:
            other.close()
        assert sim.steps == 1 and sim.vehicle_command.force_frd_n == (0.0, 0.0, 0.0)
        assert server.stats().rejected == {"foreign_source": 1000}


def test_gs_port_pins_the_source_port_from_the_start() -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    pinned = probe.getsockname()[1]
    try:
        with lockstep(server_options={"gs_port": pinned}) as (sim, server, client):
            client.send_vehicle(wrench(ts=1))  # the client's own port: not the pinned one
            probe.sendto(wrench(ts=2).pack(), ("127.0.0.1", client.ports.vehicle))
            pose, _, _ = client.telemetry()
            assert pose.timestamp == 100 and sim.steps == 1
            assert server.stats().rejected == {"foreign_source": 1}
    finally:
        probe.close()


def test_a_silent_learnt_port_is_learnt_again() -> None:
    lines: list[str] = []
    with lockstep(log=lines.append) as (sim, server, client):
        server.endpoints.relearn_ns = 100_000_000
        client.step(wrench(ts=1))
        time.sleep(0.2)
        restarted = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        restarted.bind(("127.0.0.1", 0))
        try:
            restarted.sendto(wrench(ts=2).pack(), ("127.0.0.1", client.ports.vehicle))
            client.telemetry()
        finally:
            restarted.close()
        assert sim.steps == 2
    assert any("vehicle commands now from port" in line for line in lines)


AIROBOTS = str(Path(sys.executable).parent / "airobots")


@pytest.mark.slow
def test_sim_cli_huge_step_then_pause_resume_reset() -> None:
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    client = Client(ports)
    sim = subprocess.Popen(
        [AIROBOTS, "sim", "--port-offset", str(offset)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert _wait_first_pose(client)
        client.send_vehicle(SimCtl(SimCommand.PAUSE, 0, 0))
        time.sleep(0.1)
        _arrivals(client, 0.05)
        client.send_vehicle(SimCtl(SimCommand.STEP, UINT32_MAX, 0))
        counted = _arrivals(client, 1.0)
        assert len(counted) > 100
        _stops_within_a_period(client, SimCtl(SimCommand.PAUSE, 0, 0))
        assert _arrivals(client, 0.3) == []
        for ends_it in (SimCommand.RESUME, SimCommand.RESET):  # each ends a count too
            client.send_vehicle(SimCtl(SimCommand.STEP, UINT32_MAX, 0))
            assert len(_arrivals(client, 0.5)) > 50
            client.send_vehicle(SimCtl(ends_it, 0, 0))
            time.sleep(0.05)
            _arrivals(client, 0.05)
            assert 25 <= len(_arrivals(client, 0.5)) <= 75  # real time again
    finally:
        sim.terminate()
        _, err = sim.communicate(timeout=30)
        client.close()
    assert "Traceback" not in err
    assert f"STEP {UINT32_MAX} ended after" in err
    assert "(PAUSE)" in err and "(RESUME)" in err and "(RESET)" in err


def _wait_first_pose(client: Client, timeout_s: float = 30.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if _arrivals(client, 0.2):
            return True
    return False


def test_the_ground_stations_plan_and_reference_are_recorded_not_acted_on() -> None:
    """WAYPOINTS and REFERENCE on the manipulator channel (control.publish): counted and seen
    by the tap, never a step nor a change of the held commands: the steps come out alike."""
    from dataclasses import replace

    from airobots.codecs import Reference, Waypoint, Waypoints

    plan = Waypoints((Waypoint(1, 2.0, 0.0, -1.0, 0.0, 1.0),), 0)
    with lockstep() as (sim, server, client):
        tapped: list[str] = []
        server.endpoints.packet_tap = lambda d, data, *_: tapped.append(d)
        plain = [client.step(wrench(fz=-5.0, ts=k), EEForce(0.5, 0.0, 0.0, 0.0, k)) for k in (1, 2)]
        sim.reset()
        with_plan = []
        for k in (1, 2):
            client.send_manipulator(plan)
            client.send_manipulator(Reference(9.0, 9.0, -9.0, 1.0, 2816, k))
            with_plan.append(client.step(wrench(fz=-5.0, ts=k), EEForce(0.5, 0.0, 0.0, 0.0, k)))
        # the same steps (the clock goes on over a reset)
        assert [replace(t[0], timestamp=0) for t in with_plan] == [
            replace(t[0], timestamp=0) for t in plain
        ]
        stats = server.stats()
        assert stats.received["WAYPOINTS"] == 2 and stats.received["REFERENCE"] == 2
        assert stats.rejected == {} and sim.steps == 4
        assert tapped.count("in") == 4 + 4 + 4  # 2 x (WRENCH, EEFORCE) twice, 2 x (plan, ref)
