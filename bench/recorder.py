"""Recorder speed: packets a second into MCAP, relay latency, drops at full rate.

Prints three figures (goals in brackets):

1. sustained packets/s into MCAP, raw only and raw plus decoded, a flight mix
   of WRENCH, MINPUTS, POSE, OMEGA, MSTATE, JOYSTICK with fsync'd chunks
   [>= 100,000/s with decoded channels];
2. the median latency a relay adds, `airobots record --relay` as its own
   process between a client and an echo server on loopback [< 100 us];
3. datagrams dropped while `airobots record --listen` records a full-rate
   flight (100 Hz control and telemetry) with stereo frames at 20 Hz [0];
   with --live, the same with both live views on (`--live foxglove --live rerun`, a
   headless `rerun --port P --save` receiving, killed half-way through) [0].

Run: .venv/bin/python bench/recorder.py [--quick] [--live]
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from airobots.codecs import Joystick, MInputs, MState, Omega, Pose, Wrench, fragment_frame
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

AIROBOTS = str(Path(sys.executable).parent / "airobots")
GS = ("127.0.0.1", 40001)
SIM = ("127.0.0.1", 9020)


def flight_mix(
    steps: int, spacing_ns: int = 5_000
) -> list[tuple[str, bytes, tuple[str, int], tuple[str, int], int]]:
    """Six packets a step, as a ground station and simulator exchange them,
    arriving `spacing_ns` apart (5 us: a sustained 200k packets a second, so
    the recorder sees the batch sizes such a rate gives)."""
    t0 = time.time_ns()
    out = []
    for k in range(steps):
        t = t0 + k * 6 * spacing_ns
        ts = k & 0xFFFF
        out.append(
            ("in", Wrench(0.001 * k, -0.2, -9.81, 0.01, -0.02, 0.03, 0, k).pack(), GS, SIM, t)
        )
        dt = spacing_ns
        out.append(("in", MInputs(0.01, -0.02, 0.03, 0.0, ts).pack(), GS, SIM, t + dt))
        out.append(("in", Joystick(512, 600, 512, 512, 0, ts).pack(), GS, SIM, t + 2 * dt))
        out.append(
            ("out", Pose(0.001 * k, 0.5, -1.0, 0.01, -0.02, 0.25, k).pack(), SIM, GS, t + 3 * dt)
        )
        out.append(("out", Omega(512, 520, 500, ts).pack(), SIM, GS, t + 4 * dt))
        out.append(
            ("out", MState(0.1, 0.0, 0.2, 0.0, 0.0, 0.0, 1.5, k).pack(), SIM, GS, t + 5 * dt)
        )
    return out


def throughput(decoded: bool, steps: int, repeats: int) -> tuple[float, float]:
    """Median packets/s of FlightRecorder.record .. close on the flight mix:
    (per wall second, per CPU second of this process; the second one does not
    drop when other jobs share the cores)."""
    items = flight_mix(steps)
    wall, cpu = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            path = Path(tmp) / f"t{r}.mcap"
            start, start_cpu = time.perf_counter(), time.process_time()
            rec = FlightRecorder(path, RecorderConfig(decoded=decoded))
            record = rec.record
            for item in items:
                record(*item)
            rec.close()
            wall.append(len(items) / (time.perf_counter() - start))
            cpu.append(len(items) / (time.process_time() - start_cpu))
            path.unlink()
    return statistics.median(wall), statistics.median(cpu)


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


ECHO = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", int(sys.argv[1])))
print("ready", flush=True)
while True:
    data, addr = s.recvfrom(65535)
    if data == b"quit":
        break
    s.sendto(data, addr)
"""


def _rtts(target: tuple[str, int], n: int) -> list[float]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(2)
    data = Wrench(0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0, 1).pack()
    out = []
    for _ in range(50):  # warm up
        sock.sendto(data, target)
        sock.recvfrom(65535)
    for _ in range(n):
        t = time.perf_counter_ns()
        sock.sendto(data, target)
        sock.recvfrom(65535)
        out.append((time.perf_counter_ns() - t) / 1000)
        time.sleep(0.0005)  # a control loop, not a flood
    sock.close()
    return out


def relay_latency(n: int) -> tuple[float, float]:
    """(median round trip direct, median round trip through the relay), in us."""
    echo_port, relay_port = _free_udp_port(), _free_udp_port()
    echo = subprocess.Popen(
        [sys.executable, "-c", ECHO, str(echo_port)], stdout=subprocess.PIPE, text=True
    )
    echo.stdout.readline()
    with tempfile.TemporaryDirectory() as tmp:
        relay = subprocess.Popen(
            [
                AIROBOTS,
                "record",
                "-o",
                f"{tmp}/relay.mcap",
                "--relay",
                f"{relay_port}:127.0.0.1:{echo_port}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        relay.stderr.readline()
        try:
            direct = statistics.median(_rtts(("127.0.0.1", echo_port), n))
            via = statistics.median(_rtts(("127.0.0.1", relay_port), n))
        finally:
            relay.send_signal(signal.SIGINT)
            relay.communicate(timeout=20)
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM).sendto(
                b"quit", ("127.0.0.1", echo_port)
            )
            echo.wait(5)
    return direct, via


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def drops_at_full_rate(
    seconds: float, width: int, height: int, live: bool = False
) -> tuple[int, int, int, str]:
    """(sent, recorded, frames recorded, the recorder's live lines) for a real-time flight
    with two cameras at 20 Hz; `live`: both live views on, the Rerun one killed half-way."""
    ports = [_free_udp_port() for _ in range(3)]  # vehicle, telemetry, image
    rgba = np.random.default_rng(0).integers(0, 255, width * height * 4, dtype=np.uint8).tobytes()
    with tempfile.TemporaryDirectory() as tmp:
        out = f"{tmp}/full.mcap"
        live_args: list[str] = []
        viewer = None
        if live:
            rerun_port = _free_tcp_port()
            viewer = subprocess.Popen(
                [
                    str(Path(sys.executable).parent / "rerun"),
                    "--port",
                    str(rerun_port),
                    "--save",
                    f"{tmp}/live.rrd",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=dict(os.environ, HOME=tmp),
            )
            time.sleep(1.0)
            live_args = [
                *("--live", "foxglove", "--foxglove-port", str(_free_tcp_port())),
                *("--live", "rerun", "--rerun-url", f"rerun+http://127.0.0.1:{rerun_port}/proxy"),
            ]
        rec = subprocess.Popen(
            [
                AIROBOTS,
                "record",
                "-o",
                out,
                *[arg for p in ports for arg in ("--listen", str(p))],
                *live_args,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        while "recording" not in rec.stderr.readline():
            pass
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        sent = 0
        start = time.monotonic()
        steps = int(seconds * 100)
        for k in range(steps):
            t_due = start + k * 0.01
            time.sleep(max(0.0, t_due - time.monotonic()))
            ts = k & 0xFFFF
            for data, port in (
                (Wrench(0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0, k).pack(), ports[0]),
                (MInputs(0.01, 0.0, 0.0, 0.0, ts).pack(), ports[0]),
                (Pose(0.0, 0.0, -1.0, 0.0, 0.0, 0.0, k).pack(), ports[1]),
                (Omega(512, 512, 512, ts).pack(), ports[1]),
                (MState(0.1, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, k).pack(), ports[1]),
            ):
                tx.sendto(data, ("127.0.0.1", port))
                sent += 1
            if k % 5 == 0:  # 20 Hz, left and right
                for camera in (0, 1):
                    for frag in fragment_frame(camera, k // 5, width, height, rgba, k):
                        tx.sendto(frag.pack(), ("127.0.0.1", ports[2]))
                        sent += 1
            if viewer is not None and k == steps // 2:
                viewer.kill()  # a viewer that vanishes mid-flight
                viewer.communicate()
        time.sleep(0.5)
        rec.send_signal(signal.SIGINT)
        summary, _ = rec.communicate(timeout=60)
        live_lines = "\n".join(ln for ln in summary.splitlines() if ln.startswith("live "))
        with open_log(out) as log:
            recorded = sum(1 for _ in log.datagrams())
            frames = sum(
                c.message_count for t, c in log.channels.items() if t.startswith("/camera/")
            )
    return sent, recorded, frames, live_lines


def _print_relay(n: int) -> None:
    print(f"load average while measuring: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    direct, via = relay_latency(n)
    print(f"round trip direct (median): {direct:>10.1f} us")
    print(f"round trip via relay:       {via:>10.1f} us")
    print(
        f"relay adds (median):        {(via - direct) / 2:>10.1f} us a pass, "
        f"{via - direct:.1f} us a round trip (goal < 100 a pass)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="shorter runs")
    parser.add_argument("--relay-only", action="store_true", help="only the relay latency")
    parser.add_argument(
        "--live", action="store_true", help="only the full-rate flight, both live views on"
    )
    args = parser.parse_args()
    if args.live:
        print(f"load average while measuring: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        w, h = 320, 240
        sent, recorded, frames, lines = drops_at_full_rate(
            3.0 if args.quick else 10.0, w, h, live=True
        )
        print(
            f"full-rate flight with --live foxglove --live rerun (viewer killed half-way), "
            f"stereo {w}x{h} at 20 Hz: sent {sent}, recorded {recorded}, frames {frames}, "
            f"dropped {sent - recorded} (goal 0)"
        )
        print(lines)
        sys.stdout.flush()
        os._exit(0)
    if args.relay_only:
        _print_relay(500 if args.quick else 2000)
        sys.stdout.flush()
        os._exit(0)
    steps, repeats = (5_000, 3) if args.quick else (20_000, 5)
    raw, raw_cpu = throughput(False, steps, repeats)
    dec, dec_cpu = throughput(True, steps, repeats)
    print(
        f"throughput raw only:        {raw:>10,.0f} packets/s  ({raw_cpu:,.0f} a CPU second; "
        f"median of {repeats}, {6 * steps} packets)"
    )
    print(
        f"throughput raw + decoded:   {dec:>10,.0f} packets/s  ({dec_cpu:,.0f} a CPU second; "
        f"goal >= 100,000)"
    )
    _print_relay(500 if args.quick else 2000)
    w, h = 320, 240
    sent, recorded, frames, _ = drops_at_full_rate(3.0 if args.quick else 10.0, w, h)
    print(
        f"full-rate flight, stereo {w}x{h} RGBA at 20 Hz: sent {sent}, recorded {recorded}, "
        f"frames {frames}, dropped {sent - recorded} (goal 0)"
    )
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
