"""Simulator speed figures (issue 3/4 goals); prints medians and ratios, asserts nothing.

1. Wake-up cost: a UDP echo between two processes, the echo answering at
   once or after 150 us of busy work; the round trip less the work is what a
   sleeping CPU costs to wake (on a VM, a halted vCPU). It is why 2. polls.
2. Lockstep: a hover client over loopback UDP drives `airobots sim --lockstep`
   (a separate process): simulated time per wall time (goal 50x or more), and
   the command-to-telemetry latency, WRENCH sent -> POSE received (goal p50
   under 0.5 ms). Both sides poll for their peer's answer before they sleep
   (`airobots.net.ReadyWait`): the simulator 1 ms (`airobots sim --spin-us`'s
   default), the client, which reads POSE only, 2 ms. A second run with
   neither polling (`--spin-us 0`) shows what that is worth.
3. Real time: `airobots sim` at 100 Hz for `--seconds` (default 30): POSE
   period jitter |dt - 10 ms| p50 / p99 / max at the client (goal p99 < 1 ms).
4. In-process steps per second, free flight beside the end-effector in
   sliding contact with the mockup wall.
5. (--live-stuck) 3. with `--record --live foxglove` and a viewer that subscribes to every
   topic, then never reads its socket again (goal: POSE jitter p99 still < 1 ms).

Run: `.venv/bin/python bench/sim.py [--seconds 30] [--steps 3000] [--physics-hz 1000]
[--live-stuck]`
"""

from __future__ import annotations

import argparse
import base64
import itertools
import json
import math
import os
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

from airobots.codecs import DEFAULT_PORTS, PacketType, Ports, Pose, Wrench, decode, peek_type
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import ReadyWait, free_port_offset
from airobots.sim import SimOptions, Simulator

G = 9.81


class Hover:
    """PID hover 1 m above the start, from POSE alone: height -> thrust, position -> tilt,
    attitude -> torque (the integrators take up the manipulator's weight ahead of the CoM)."""

    def __init__(self, mass_kg: float) -> None:
        self.mass_kg = mass_kg
        self.last: Pose | None = None
        self.integral = [0.0, 0.0]

    def command(self, pose: Pose, ts: int) -> Wrench:
        """Body wrench for the next period (FRD)."""
        dt = 0.01
        prev = self.last or pose
        self.last = pose
        vx, vy, vz = (
            (a - b) / dt
            for a, b in zip(
                (pose.x_m, pose.y_m, pose.z_m), (prev.x_m, prev.y_m, prev.z_m), strict=True
            )
        )
        p, q, r = (
            (a - b) / dt
            for a, b in zip(
                (pose.roll_rad, pose.pitch_rad, pose.yaw_rad),
                (prev.roll_rad, prev.pitch_rad, prev.yaw_rad),
                strict=True,
            )
        )
        pitch_ref = max(-0.2, min(0.2, 0.3 * pose.x_m + 0.4 * vx))
        roll_ref = max(-0.2, min(0.2, -(0.3 * pose.y_m + 0.4 * vy)))
        e_roll, e_pitch = roll_ref - pose.roll_rad, pitch_ref - pose.pitch_rad
        self.integral[0] += e_roll * dt
        self.integral[1] += e_pitch * dt
        tau_x = 2.0 * e_roll - 0.3 * p + 3.0 * self.integral[0]
        tau_y = 2.0 * e_pitch - 0.3 * q + 3.0 * self.integral[1]
        tau_z = -0.2 * pose.yaw_rad - 0.05 * r
        tilt = math.cos(pose.roll_rad) * math.cos(pose.pitch_rad)
        thrust = self.mass_kg * (G + 4.0 * (pose.z_m + 1.0) + 3.0 * vz) / max(0.5, tilt)
        fz = -max(0.0, min(30.0, thrust))
        return Wrench(0.0, 0.0, fz, tau_x, tau_y, tau_z, 0, ts % (1 << 32))


def start_sim(offset: int, extra: list[str]) -> subprocess.Popen[bytes]:
    """`airobots sim` in its own process."""
    return subprocess.Popen(
        [sys.executable, "-m", "airobots_cli", "sim", "--port-offset", str(offset), *extra],
        stderr=subprocess.DEVNULL,
    )


CLIENT_SPIN_NS = 2_000_000  # the hover client polls this long for each POSE before it sleeps


class GroundPorts:
    """The ground station's three listening ports, as a real one binds them.

    POSE and OMEGA are read; MSTATE and WAYPOINTS are drained. Leaving those
    ports closed would make every MSTATE send on loopback answer with an
    ICMP port-unreachable, a cost the simulator never pays beside a real
    ground station.
    """

    def __init__(self, ports: Ports, spin_ns: int = 0) -> None:
        self.socks = []
        for port in (ports.telemetry, ports.mstate, ports.waypoints):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            s.bind(("127.0.0.1", port))
            self.socks.append(s)
        self.telemetry = self.socks[0]
        self.received = 0
        self.timeout_s = 5.0
        self.ready = ReadyWait([self.telemetry], spin_ns)
        for s in self.socks:
            s.setblocking(False)

    def settimeout(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s

    def recv_telemetry(self) -> bytes:
        """The next datagram on the telemetry port; TimeoutError after `timeout_s`."""
        while True:
            try:
                return self.telemetry.recv(65536)
            except BlockingIOError:
                if not self.ready.wait(round(self.timeout_s * 1e9)):
                    raise TimeoutError("no telemetry") from None

    def drain_others(self) -> None:
        for s in self.socks[1:]:
            try:
                while True:
                    s.recv(65536)
            except BlockingIOError:
                pass

    def close(self) -> None:
        for s in self.socks:
            s.close()


def telemetry_socket(ports: Ports, spin_ns: int = 0) -> GroundPorts:
    """The ground station's listening sockets."""
    return GroundPorts(ports, spin_ns)


def next_pose(ground: GroundPorts) -> Pose:
    """The next POSE on the telemetry port (OMEGA skipped unread; the others drained now
    and then: a full buffer only drops datagrams, which costs the sender nothing)."""
    while True:
        data = ground.recv_telemetry()
        if peek_type(data) == PacketType.POSE:
            ground.received += 1
            if ground.received % 64 == 0:
                ground.drain_others()
            return Pose.unpack(data)


SO_TIMESTAMPNS = 35  # Linux (asm-generic/socket.h); the socket module does not export it


def kernel_arrival_s(sock: socket.socket) -> tuple[bytes, float | None]:
    """One datagram and the kernel's receive time (s, CLOCK_REALTIME), if it gave one.

    The kernel stamps the datagram when it reaches the socket, so a client
    descheduled on a loaded machine does not add its own delay to the
    simulator's jitter.
    """
    data, anc, _, _ = sock.recvmsg(65536, 64)
    for level, kind, raw in anc:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(raw) >= 16:
            sec, nsec = struct.unpack("qq", raw[:16])
            return data, sec + nsec * 1e-9
    return data, None


def _lockstep_once(
    steps: int, physics_hz: int, spin: bool
) -> tuple[float, list[float], float, float]:
    """One lockstep run: (speed x real time, latencies s, final hover z m, median step s)."""
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    rx = telemetry_socket(ports, CLIENT_SPIN_NS if spin else 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dst = ("127.0.0.1", ports.vehicle)
    extra = [] if spin else ["--spin-us", "0"]  # with polling: the simulator's default
    proc = start_sim(offset, ["--lockstep", "--physics-hz", str(physics_hz), *extra])
    params = load_vehicle()
    hover = Hover(params.body.mass_kg + params.manipulator.ee_mass_kg)
    try:
        rx.settimeout(0.2)
        first = None
        for _ in range(200):  # until the simulator has bound its ports
            tx.sendto(Wrench(0, 0, 0, 0, 0, 0, 0, 0).pack(), dst)
            try:
                first = next_pose(rx)
                break
            except TimeoutError:
                continue
        if first is None:
            raise RuntimeError("the simulator did not answer")
        rx.settimeout(5.0)
        pose = first
        latencies = []
        t0 = time.perf_counter()
        marks = [t0]
        for k in range(steps):
            data = hover.command(pose, k).pack()
            sent = time.perf_counter()
            tx.sendto(data, dst)
            pose = next_pose(rx)
            marks.append(time.perf_counter())
            latencies.append(marks[-1] - sent)
        wall = marks[-1] - t0
    finally:
        proc.terminate()
        proc.wait(10)
        rx.close()
        tx.close()
    step_s = statistics.median(b - a for a, b in itertools.pairwise(marks))
    return steps * 0.01 / wall, latencies, pose.z_m, step_s


def bench_lockstep(steps: int, physics_hz: int, repeats: int = 3, spin: bool = True) -> None:
    """Lockstep speed and command-to-telemetry latency, medians over `repeats` runs."""
    runs = [_lockstep_once(steps, physics_hz, spin) for _ in range(repeats)]
    speeds = [r[0] for r in runs]
    p50s = [statistics.median(r[1]) for r in runs]
    p99s = [sorted(r[1])[int(0.99 * len(r[1]))] for r in runs]
    step_s = statistics.median(r[3] for r in runs)
    how = "both poll before sleeping" if spin else "neither polls (--spin-us 0)"
    print(
        f"lockstep, hover client over UDP ({physics_hz} Hz physics, {how}), "
        f"{repeats} x {steps} steps: median {statistics.median(speeds):.1f}x real time "
        f"(runs {', '.join(f'{v:.1f}' for v in speeds)}; goal >= 50x)"
    )
    print(
        "  command-to-telemetry latency (WRENCH sent -> POSE received): "
        f"p50 {statistics.median(p50s) * 1e3:.3f} ms (runs "
        f"{', '.join(f'{v * 1e3:.3f}' for v in p50s)}; goal < 0.5 ms), "
        f"p99 {statistics.median(p99s) * 1e3:.3f} ms; hover z at end {runs[-1][2]:.3f} m"
    )
    print(
        f"  median client step (command to command) {step_s * 1e3:.3f} ms = "
        f"{0.01 / step_s:.1f}x: the speed when no other process takes the CPU"
    )


ECHO_SERVER = """
import socket, sys, time
busy_s = float(sys.argv[1])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
sys.stdout.write(f"{s.getsockname()[1]}\\n")
sys.stdout.flush()
while True:
    data, src = s.recvfrom(2048)
    end = time.perf_counter() + busy_s
    while time.perf_counter() < end:
        pass
    s.sendto(data, src)
"""


def bench_wake(rounds: int = 2000) -> None:
    """UDP echo round trips, the echo answering at once or after 150 us of work."""
    print("wake-up cost: UDP echo round trip less the echo's busy wait, p50")
    for busy_us in (0, 150):
        proc = subprocess.Popen(
            [sys.executable, "-c", ECHO_SERVER, str(busy_us * 1e-6)], stdout=subprocess.PIPE
        )
        try:
            assert proc.stdout is not None
            port = int(proc.stdout.readline())
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.settimeout(5.0)
                trips = []
                for _ in range(rounds):
                    t0 = time.perf_counter()
                    s.sendto(b"x" * 40, ("127.0.0.1", port))
                    s.recv(2048)
                    trips.append(time.perf_counter() - t0)
        finally:
            proc.kill()
            proc.wait(10)
        extra = statistics.median(trips) - busy_us * 1e-6
        print(f"  echo after {busy_us:3d} us of work: {extra * 1e6:.1f} us on top")


def _jitter_line(label: str, stamps: list[float]) -> str:
    jitter = sorted(abs((b - a) - 0.01) for a, b in itertools.pairwise(stamps))
    n = len(jitter)
    return (
        f"{label}: p50 {jitter[n // 2] * 1e3:.3f} ms, p99 {jitter[int(0.99 * n)] * 1e3:.3f} ms, "
        f"max {jitter[-1] * 1e3:.3f} ms"
    )


def _ws_frame(text: str) -> bytes:
    """One masked WebSocket text frame, as a client sends it (RFC 6455)."""
    payload = text.encode()
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x81]) + (
        bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n)
    )
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def stuck_foxglove_client(port: int, settle_s: float = 3.0) -> socket.socket:
    """A Foxglove WebSocket client over a raw socket that subscribes to the first 300 channel
    ids and then never reads again (a frozen viewer); keep the socket open while measuring."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=20)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            "Sec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    if b" 101 " not in head.split(b"\r\n", 1)[0]:
        raise RuntimeError(f"the Foxglove server refused the client: {head[:80]!r}")
    time.sleep(settle_s)  # the channels are advertised as the recorder first writes them
    subs = [{"id": i, "channelId": i} for i in range(1, 301)]
    sock.sendall(_ws_frame(json.dumps({"op": "subscribe", "subscriptions": subs})))
    return sock


def bench_realtime(seconds: float, physics_hz: int, stuck_viewer: bool = False) -> None:
    """POSE period jitter |dt - 10 ms| of `airobots sim` in real time with a hover client;
    `stuck_viewer`: recording, with a Foxglove live view whose client never reads."""
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    rx = telemetry_socket(ports)
    rx.telemetry.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dst = ("127.0.0.1", ports.vehicle)
    extra = ["--physics-hz", str(physics_hz)]
    tmp = tempfile.TemporaryDirectory()
    fox_port = 0
    if stuck_viewer:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            fox_port = probe.getsockname()[1]
        extra += ["--record", f"{tmp.name}/rt.mcap", "--live", "foxglove"]
        extra += ["--foxglove-port", str(fox_port)]
    proc = start_sim(offset, extra)
    viewer = None
    params = load_vehicle()
    hover = Hover(params.body.mass_kg + params.manipulator.ee_mass_kg)
    arrivals: list[float] = []
    kernel: list[float] = []
    try:
        rx.settimeout(20.0)
        pose = next_pose(rx)
        if stuck_viewer:
            viewer = stuck_foxglove_client(fox_port)
            # what queued while the viewer connected is no jitter of the loop
            rx.telemetry.setblocking(False)
            try:
                while True:
                    rx.telemetry.recv(65536)
            except BlockingIOError:
                pass
            rx.telemetry.setblocking(True)
            rx.settimeout(20.0)
            pose = next_pose(rx)
        end = time.perf_counter() + seconds
        k = 0
        while time.perf_counter() < end:
            if not rx.ready.wait(round(rx.timeout_s * 1e9)):
                raise TimeoutError("no telemetry")
            data, stamp = kernel_arrival_s(rx.telemetry)
            pkt = decode(data)
            if not isinstance(pkt, Pose):
                continue
            rx.drain_others()
            pose = pkt
            arrivals.append(time.perf_counter())
            if stamp is not None:
                kernel.append(stamp)
            k += 1
            tx.sendto(hover.command(pose, k).pack(), dst)  # keeps the watchdog quiet
    finally:
        proc.terminate()
        proc.wait(10)
        if viewer is not None:
            viewer.close()
        tmp.cleanup()
        rx.close()
        tx.close()
    rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    what = ", recording, Foxglove viewer that never reads" if stuck_viewer else ""
    print(
        f"real time{what}, {seconds:.0f} s: {len(arrivals)} POSE at {rate:.2f} Hz; "
        "period jitter |dt - 10 ms| (goal p99 < 1 ms)"
    )
    if len(kernel) == len(arrivals):
        print("  " + _jitter_line("at the socket (kernel receive stamps)", kernel))
    print("  " + _jitter_line("in the client (its own wake-ups included)", arrivals))


def bench_contact(steps: int, physics_hz: int) -> None:
    opts = SimOptions(physics_substeps=SimOptions.substeps_for_hz(physics_hz))
    free = Simulator(
        load_vehicle(overrides={"start.landed": False, "start.position_ned_m": [0.0, 0.0, -1.2]}),
        load_scene(overrides={"gravity_m_s2": 0.0}),
        opts,
    )
    # on the test stand, the tool pressed on a wall 2 cm ahead of it and slid sideways
    wall = {"name": "stand_wall", "size_m": [0.1, 1.0, 1.0], "center_ned_m": [0.432, 0.0, -0.5]}
    stand = Simulator(
        load_vehicle(), load_scene(overrides={"box": [wall]}), replace(opts, fixed_base=True)
    )
    results = {}
    for name, sim in (("free flight", free), ("sliding contact", stand)):
        try:
            if name == "sliding contact":
                sim.command_ee_force((2.0, 0.0, 0.0))
            for _ in range(50):
                sim.step()
            contact_steps = 0
            lateral = []
            t0 = time.perf_counter()
            for k in range(steps):
                if name == "sliding contact" and k % 20 == 0:
                    sim.command_ee_force((2.0, 0.8 if (k // 20) % 2 else -0.8, 0.0))
                tel = sim.step()
                lateral.append(tel.ee.position_base_m[1])
                contact_steps += sim.contact_normal_force_n() > 0.0
            wall_s = time.perf_counter() - t0
        finally:
            sim.close()
        results[name] = steps / wall_s
        extra = ""
        if name == "sliding contact":
            extra = (
                f", in contact {100 * contact_steps / steps:.0f} % of steps, tool slid over "
                f"{1e3 * (max(lateral) - min(lateral)):.0f} mm"
            )
        print(
            f"in-process {name}: {steps / wall_s:.0f} steps/s "
            f"({steps / wall_s / 100:.1f}x real time){extra}"
        )
    print(
        "  sliding contact / free flight = "
        f"{results['sliding contact'] / results['free flight']:.2f}"
    )


def load() -> str:
    """The 1, 5 and 15 min load averages."""
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=30.0, help="real-time run length")
    parser.add_argument("--steps", type=int, default=3000, help="lockstep and in-process steps")
    parser.add_argument("--repeats", type=int, default=3, help="lockstep runs (medians)")
    parser.add_argument("--physics-hz", type=int, default=1000)
    parser.add_argument(
        "--live-stuck",
        action="store_true",
        help="only 3. and 5.: real time without and with a stuck Foxglove viewer",
    )
    args = parser.parse_args()
    print(f"start: {load()}")
    if args.live_stuck:
        bench_realtime(args.seconds, args.physics_hz)
        bench_realtime(args.seconds, args.physics_hz, stuck_viewer=True)
        print(f"end: {load()}")
        return
    bench_wake()
    bench_lockstep(args.steps, args.physics_hz, args.repeats)
    bench_lockstep(args.steps, args.physics_hz, args.repeats, spin=False)
    bench_contact(args.steps // 3, args.physics_hz)
    bench_realtime(args.seconds, args.physics_hz)
    print(f"end: {load()}")


if __name__ == "__main__":
    main()
