"""Faulty and hostile links, end to end over loopback: `airobots sim`, `record --relay`, `gs`.

The lockstep flights fly a short mission (take-off, one waypoint, landing: ~9 simulated s).

- a lockstep mission through relays that drop 1 % of datagrams flies to the end and lands,
  each re-send an event in the ground station's output and each repeat in the sim's log;
- 1000 valid WRENCH from a foreign port of the ground-station host, sent while it flies,
  change nothing;
- a lockstep flight through relays under a garbage flood is step for step the direct run;
- a relay killed for 1.3 s mid-flight in real time: the gap and the engine cut are reported
  and `gs --autopilot` exits non-zero.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from airobots.codecs import DEFAULT_PORTS, Ports, Wrench
from airobots.log.reader import open_log
from airobots.net import free_port_offset

pytestmark = pytest.mark.slow
AIROBOTS = str(Path(sys.executable).parent / "airobots")
FLIGHT_TIMEOUT_S = 600


def _sim(ports_offset: int, log: Path | None, err: Path, *extra: str) -> subprocess.Popen[str]:
    """`airobots sim`, its log lines (stderr) into `err` to be read while it runs."""
    args = [AIROBOTS, "sim", "--port-offset", str(ports_offset), *extra]
    if log is not None:
        args += ["--record", str(log)]
    with err.open("w") as sink:
        return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=sink, text=True)


def _wait_for_line(path: Path, text: str, timeout_s: float = 120.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if text in path.read_text():
            return
        time.sleep(0.05)
    raise AssertionError(f"{text!r} never in {path}")


def _relay_args(gs: Ports, sim: Ports, out: Path, *extra: str) -> list[str]:
    """Commands gs -> relay -> sim, telemetry sim -> relay -> gs: four relays."""
    pairs = [
        (gs.vehicle, sim.vehicle),
        (gs.manipulator, sim.manipulator),
        (sim.telemetry, gs.telemetry),
        (sim.mstate, gs.mstate),
    ]
    args = [AIROBOTS, "record", "-o", str(out), "--json", *extra]
    for listen, target in pairs:
        args += ["--relay", f"127.0.0.1:{listen}:127.0.0.1:{target}"]
    return args


def _start_relay(args: list[str]) -> subprocess.Popen[str]:
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()  # "recording relay on ...": bound
    assert "recording relay" in line, line + proc.stderr.read()
    return proc


def _stop(proc: subprocess.Popen[str]) -> tuple[str, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def _gs(offset: int, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [AIROBOTS, "gs", "--autopilot", "--port-offset", str(offset), "--stats-json", "-", *extra],
        capture_output=True,
        text=True,
        timeout=FLIGHT_TIMEOUT_S,
    )


def _poses(log: Path) -> list[bytes]:
    """The sim's POSEs, step by step (a repeat, the same bytes again, counted once)."""
    out: list[bytes] = []
    with open_log(log) as flight:
        for d in flight.datagrams(["POSE"], "out"):
            if not out or d.data != out[-1]:
                out.append(d.data)
    return out


def _fly_lockstep(
    tmp: Path,
    name: str,
    relay_extra: tuple[str, ...] | None = None,
    gs_extra: tuple[str, ...] = (),
    **kw: object,
) -> tuple[subprocess.CompletedProcess[str], tuple[str, str], tuple[str, str] | None, Path]:
    """One lockstep mission; with `relay_extra`, through relays given those options; `gs_extra`:
    more `gs` options (another --mission).

    `flood`: garbage datagrams to the relay's (or the sim's) vehicle port while flying;
    `foreign`: valid WRENCH from another port of the gs host, straight to the sim."""
    sim_offset = free_port_offset()
    sim_ports = DEFAULT_PORTS.with_offset(sim_offset)
    gs_offset = sim_offset
    relay = None
    sim_log = tmp / f"{name}-sim.mcap"
    sim_err = tmp / f"{name}-sim.err"
    sim = _sim(sim_offset, sim_log, sim_err, "--lockstep")
    stopper = threading.Event()
    threads: list[threading.Thread] = []
    try:
        if relay_extra is not None:
            gs_offset = _free_offset_besides(sim_offset)
            relay = _start_relay(
                _relay_args(
                    DEFAULT_PORTS.with_offset(gs_offset),
                    sim_ports,
                    tmp / f"{name}-relay.mcap",
                    *relay_extra,
                )
            )
        flood_dst = DEFAULT_PORTS.with_offset(gs_offset).vehicle
        if kw.get("flood"):
            garbage = lambda k: b"\x2c\x00\x35\x02garbage%d" % k  # noqa: E731
            threads.append(_spray(stopper, flood_dst, garbage, burst=2))
        gs_run: list[subprocess.CompletedProcess[str]] = []
        flying = threading.Thread(
            target=lambda: gs_run.append(_gs(gs_offset, "--lockstep", *gs_extra))
        )
        flying.start()
        if kw.get("foreign"):
            # once the simulator has learnt the ground station's port, soon after (the short
            # mission flies in a few s of wall time): all 1000 must come while it flies
            _wait_for_line(sim_err, "vehicle commands from port")
            wrench = lambda k: Wrench(0, 0, -60.0, 0.5, 0, 0, 0, 7 + k).pack()  # noqa: E731
            spray = _spray(stopper, sim_ports.vehicle, wrench, count=1000, start_s=0.2)
            threads.append(spray)
            spray.join(FLIGHT_TIMEOUT_S)
            assert flying.is_alive(), "the flight ended before the foreign WRENCH were all sent"
        flying.join(FLIGHT_TIMEOUT_S + 10)
        gs = gs_run[0]
    finally:
        stopper.set()
        for t in threads:
            t.join(10)
        relay_out = _stop(relay) if relay is not None else None
        sim_out = (_stop(sim)[0], sim_err.read_text())
    return gs, sim_out, relay_out, sim_log


def _free_offset_besides(taken: int) -> int:
    for _ in range(20):
        offset = free_port_offset()
        if abs(offset - taken) >= 100:
            return offset
    raise AssertionError("no second port offset")


def _spray(
    stop: threading.Event,
    port: int,
    make: object,
    count: int | None = None,
    start_s: float = 0.0,
    burst: int = 20,
) -> threading.Thread:
    """Send make(k) to 127.0.0.1:port from one socket until `stop` (or `count` datagrams),
    resting 1 ms after every `burst` datagrams."""

    def run() -> None:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.bind(("127.0.0.1", 0))
        time.sleep(start_s)
        k = 0
        try:
            while not stop.is_set() and (count is None or k < count):
                tx.sendto(make(k), ("127.0.0.1", port))  # type: ignore[operator]
                k += 1
                if k % burst == 0:
                    time.sleep(0.001)
        finally:
            tx.close()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def _landed(gs: subprocess.CompletedProcess[str]) -> dict[str, object]:
    assert gs.returncode == 0, gs.stdout[-3000:] + gs.stderr[-3000:]
    assert "landing -> idle" in gs.stdout
    return json.loads(gs.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


# take off, one waypoint, land: about 9 simulated s (the inspection mission flies 40), enough
# periods for the relays' 1 % drops to come many times
SHORT_MISSION = """\
name = "short landing"
cruise_speed_mps = 0.6
climb_speed_mps = 0.6
descent_speed_mps = 0.4
takeoff_altitude_m = 0.5
land = true

[[step]]
kind = "waypoint"
pos_ned_m = [0.3, 0.0, -0.6]
yaw_rad = 0.0
hold_s = 0.3
"""


@pytest.fixture(scope="module")
def short_mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    mission = tmp_path_factory.mktemp("mission") / "short.toml"
    mission.write_text(SHORT_MISSION, encoding="utf-8")
    return mission


@pytest.fixture(scope="module")
def direct(tmp_path_factory: pytest.TempPathFactory, short_mission: Path) -> Iterator[list[bytes]]:
    """The direct lockstep run of the short mission: the sim's POSEs, step by step."""
    tmp = tmp_path_factory.mktemp("direct")
    gs, _, _, log = _fly_lockstep(tmp, "direct", gs_extra=("--mission", str(short_mission)))
    _landed(gs)
    yield _poses(log)


def test_a_lossy_relay_mission_lands_and_every_resend_is_logged(
    tmp_path: Path, short_mission: Path
) -> None:
    gs, sim_out, relay_out, sim_log = _fly_lockstep(
        tmp_path,
        "lossy",
        ("--relay-drop", "0.01", "--relay-seed", "15"),
        gs_extra=("--mission", str(short_mission)),
    )
    stats = _landed(gs)
    assert stats["aborted"] is None
    resends = int(stats["resends"])  # type: ignore[call-overload]
    assert resends > 0
    assert gs.stdout.count("event resend:") == resends
    assert [e["kind"] for e in stats["events"]].count("resend") == resends  # type: ignore[union-attr,index]
    assert relay_out is not None
    relay_stats = json.loads(relay_out[0].strip().splitlines()[-1])
    assert relay_stats["capture"]["injected_drops"] > 0
    with open_log(sim_log) as flight:
        repeats = [e for e in flight.events() if "repeat:" in e.message]
    assert len(repeats) > 0  # each repeat the sim answered is in its log
    assert f"repeats {len(repeats)}" in sim_out[1]
    assert "Traceback" not in gs.stderr + sim_out[1]


def test_foreign_wrench_during_a_lockstep_flight_change_nothing(
    tmp_path: Path, direct: list[bytes], short_mission: Path
) -> None:
    gs, sim_out, _, sim_log = _fly_lockstep(
        tmp_path, "foreign", gs_extra=("--mission", str(short_mission)), foreign=True
    )
    _landed(gs)
    assert "foreign_source 1000" in sim_out[1]
    assert _poses(sim_log) == direct


def test_a_flooded_relay_flight_is_the_direct_run_step_for_step(
    tmp_path: Path, direct: list[bytes], short_mission: Path
) -> None:
    gs, sim_out, relay_out, sim_log = _fly_lockstep(
        tmp_path, "flood", (), gs_extra=("--mission", str(short_mission)), flood=True
    )
    _landed(gs)
    assert relay_out is not None
    relay_stats = json.loads(relay_out[0].strip().splitlines()[-1])
    assert relay_stats["rejected"]  # the garbage came, and was recorded as rejected
    assert "rejected: none" not in sim_out[1]
    assert _poses(sim_log) == direct


def test_a_relay_killed_mid_flight_is_reported_and_fails_the_mission(tmp_path: Path) -> None:
    sim_offset = free_port_offset()
    gs_offset = _free_offset_besides(sim_offset)
    args = _relay_args(
        DEFAULT_PORTS.with_offset(gs_offset),
        DEFAULT_PORTS.with_offset(sim_offset),
        tmp_path / "relay.mcap",
    )
    sim = _sim(sim_offset, None, tmp_path / "sim.err")
    relay = _start_relay(args)
    gs_out = tmp_path / "gs.out"
    with gs_out.open("w") as sink:
        gs = subprocess.Popen(
            [AIROBOTS, "gs", "--autopilot", "--port-offset", str(gs_offset), "--stats-json", "-"],
            stdout=sink,
            stderr=subprocess.PIPE,
            text=True,
        )
    try:
        _wait_for_line(gs_out, "idle -> take_off")  # the engine is running: mid-flight
        relay.kill()
        relay.communicate()
        time.sleep(1.3)
        relay = _start_relay([*args[:3], str(tmp_path / "relay2.mcap"), *args[4:]])
        _, err = gs.communicate(timeout=FLIGHT_TIMEOUT_S)
        out = gs_out.read_text()
    finally:
        if gs.poll() is None:
            gs.kill()
            gs.communicate()
        _stop(relay)
        _stop(sim)
    assert "Traceback" not in err
    assert "event gap: no telemetry for" in out
    assert "event engine_cut:" in out
    assert gs.returncode != 0
    assert "mission aborted" in err
    stats = json.loads(out.strip().splitlines()[-1])
    assert stats["aborted"] is not None
