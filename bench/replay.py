"""Reading long flights: time and peak memory of every reading command, beside `rerun mcap convert`.

The flight is synthesised through the real FlightRecorder (100 Hz WRENCH, CINPUTS,
MINPUTS, EEFORCE, JOYSTICK in; POSE, OMEGA, MSTATE out; WAYPOINTS every 2 s; two
320x240 RGBA cameras at 10 Hz cut into IMAGE fragments) and cached; with
`--split-duration S` it is recorded as a split series and read as one flight. For
each length, each command runs in a fresh process (imports included): `replay`
(into .rrd), `compare`, `info`, `dump` (POSE and WRENCH to a file), `diff` (the log
against itself), `check` (the open-loop re-fly of the recorded commands), `export`
(a ROS 2 bag) and, in the same run, `rerun mcap convert` of the same file. Prints
the median wall time, the CPU time and the peak resident memory of each (the
child's own, from wait4 in a small launcher: not the bench's), and with two or
more lengths the memory ratio of each command between the longest and the
shortest (goal: within 1.3x).

Goals on the 2-core machine: a 60-minute flight with stereo at 10 Hz replays in
under 60 s, ahead of `rerun mcap convert` in both time and memory.

`--patrol MINUTES` adds a flown flight: a patrol mission of many laps (a square at
1.2 m), flown as users fly it, by `airobots sim --lockstep --record` and `airobots gs
--lockstep --autopilot` in two processes over UDP (the log holds the ground station's
WAYPOINTS and its REFERENCE every period), cached too (`airobots_bench_patrol2_*`; the
`airobots_bench_patrol_*` of one process, without REFERENCE, are not reused), its
commands run the same way (its `check` flies it closed loop).

Run: python bench/replay.py [--minutes 5 30 60] [--patrol 10] [--repeats 1] [--no-images]
     [--split-duration S] [--commands replay,compare,info,dump,check,diff,export,rerun]
"""

from __future__ import annotations

import argparse
import binascii
import ctypes
import math
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from airobots.codecs import (
    CInputs,
    EEForce,
    Joystick,
    MInputs,
    MState,
    Omega,
    Pose,
    Waypoint,
    Waypoints,
    Wrench,
)
from airobots.codecs.images import MAX_PAYLOAD
from airobots.log.mcap_out import ChunkPolicy
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

PERIOD_NS = 10_000_000
T0_NS = 1_765_000_000_000_000_000
WIDTH, HEIGHT = 320, 240
FRAME_EVERY = 10  # steps: 10 Hz
STEREO_SHIFT_PX = 8  # the right camera's view, shifted
PATROL_SIDE_M = 2.0
LAP_S = 22.0  # one lap of the square at 0.5 m/s with its holds, about


def _scene_image() -> np.ndarray:
    """A checker floor under a sky gradient, the kind of frame the simulator renders."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    img = np.zeros((HEIGHT, WIDTH, 4), np.uint8)
    img[..., 3] = 255
    sky = y < HEIGHT // 2
    img[sky, 0] = 120 + (y[sky] // 2)
    img[sky, 1] = 160 + (y[sky] // 3)
    img[sky, 2] = 230
    checker = ((x // 20 + y // 20) % 2).astype(np.uint8)
    floor = ~sky
    img[floor, 0] = img[floor, 1] = img[floor, 2] = 90 + 80 * checker[floor]
    return img


def _zero_run_table(length: int) -> np.ndarray:
    """CRC-16 register after `length` zero bytes, for every starting register (65536,).

    CRC-16/CCITT-FALSE is affine in its register: crc(r, payload) = crc(r, zeros) ^
    crc(0, payload), and r -> crc(r, zeros) is linear, so 16 runs give the whole table."""
    zeros = bytes(length)
    basis = np.array([binascii.crc_hqx(zeros, 1 << bit) for bit in range(16)], np.uint16)
    regs = np.arange(65536, dtype=np.uint32)
    table = np.zeros(65536, dtype=np.uint16)
    for bit in range(16):
        table ^= np.where(regs >> bit & 1, basis[bit], 0).astype(np.uint16)
    return table


class _FramePacker:
    """IMAGE fragments of the bench's frames, the bytes `fragment_frame(...).pack()` gives.

    The frames cycle through WIDTH rolls of one scene (consecutive frames differ, as a
    moving camera's do); each roll's fragment payloads and their CRCs from a zero register
    are computed once, so a fragment costs a 44-byte header CRC and a table look-up instead
    of a CRC over 60 kB (synthesising an hour of stereo took 82 minutes on a loaded machine)."""

    def __init__(self) -> None:
        base = _scene_image()
        self._frames = [np.roll(base, k, axis=1).tobytes() for k in range(WIDTH)]
        size = WIDTH * HEIGHT * 4
        self.count = -(-size // MAX_PAYLOAD)
        self._cuts = [
            (i * MAX_PAYLOAD, min(size, (i + 1) * MAX_PAYLOAD)) for i in range(self.count)
        ]
        self._payload_crcs = [
            [binascii.crc_hqx(memoryview(f)[a:b], 0) for a, b in self._cuts] for f in self._frames
        ]
        self._zero_runs = {n: _zero_run_table(n) for n in {b - a for a, b in self._cuts}}
        self._header = struct.Struct("<11I")

    def fragments(self, camera: int, frame_seq: int, roll: int, timestamp: int) -> list[bytes]:
        """The datagrams of one frame: the scene rolled by `roll` pixels."""
        k = roll % WIDTH
        frame, crcs = self._frames[k], self._payload_crcs[k]
        out = []
        for i, (a, b) in enumerate(self._cuts):
            n = b - a
            head = self._header.pack(
                44 + n + 4, 606, camera, frame_seq, WIDTH, HEIGHT, 1, i, self.count, a, timestamp
            )
            crc = int(self._zero_runs[n][binascii.crc_hqx(head, 0xFFFF)]) ^ crcs[i]
            out.append(head + frame[a:b] + crc.to_bytes(4, "little"))
        return out


LAYOUT_TAG = "_bulk"  # the cache name's suffix for logs with camera frames (see main)


def _keep_freed_memory() -> None:
    """glibc: keep freed big buffers for reuse instead of unmapping them. Filling fresh
    pages runs at ~0.3 GB/s on the shared VM against ~5 GB/s reused, and the recorder
    allocates a few 300 kB buffers a frame. A no-op off glibc."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 64 << 20)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 256 << 20)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        pass


def synthesise(
    path: Path, minutes: float, images: bool = True, split_duration_s: float | None = None
) -> None:
    """Write the flight through the real FlightRecorder (its batching, chunking and zstd;
    no fsync a chunk, which changes no byte); prints how long it took."""
    steps = int(minutes * 60 * 100)
    _keep_freed_memory()
    packer = _FramePacker() if images else None
    t_start = time.perf_counter()
    cfg = RecorderConfig(
        split_duration_ns=None if split_duration_s is None else round(split_duration_s * 1e9),
        chunk=ChunkPolicy(fsync=False),
    )
    wps = (Waypoint(1, 2.0, 0.0, -1.0, 0.0, 1.0), Waypoint(2, 0.0, 1.5, -1.0, 0.0, 1.0))
    with FlightRecorder(path, cfg, force=True) as rec:
        record = rec.record
        for k in range(steps):
            t = T0_NS + k * PERIOD_NS
            t_s = k * 0.01
            ts32, ts16 = k * 100, (k * 100) & 0xFFFF
            north, east = 2.0 * math.sin(0.05 * t_s), 1.5 * math.sin(0.1 * t_s)
            record("in", Wrench(0.1, -0.1, -17.0, 0.0, 0.01, 0.0, 0, ts32).pack(), time_ns=t)
            record("in", CInputs.from_servos([2048] * 8 + [3000], ts16).pack(), time_ns=t)
            record("in", MInputs(0.01, -0.02, 0.03, 0.0, ts16).pack(), time_ns=t)
            record("in", EEForce(1.5, 0.0, 0.0, 0.0, ts32).pack(), time_ns=t)
            record("in", Joystick(512, 600, 512, 512, 0, ts16).pack(), time_ns=t)
            pose = Pose(north, east, -1.0, 0.01, -0.02, 0.1 * t_s % 3.0, ts32)
            record("out", pose.pack(), time_ns=t + 200_000)
            record("out", Omega(512, 515, 509, ts16).pack(), time_ns=t + 200_000)
            force = 1.5 if (k // 1000) % 2 else 0.0
            ms = MState(0.12, 0.0, 0.0, 0.0, force, 0.0, 0.0, ts32)
            record("out", ms.pack(), time_ns=t + 200_000)
            if k % 200 == 0:
                record("out", Waypoints(wps, ts32).pack(), time_ns=t + 300_000)
            if packer is not None and k % FRAME_EVERY == 0:
                for camera in (0, 1):
                    # the right camera sees the scene a few pixels over (stereo)
                    roll = k // FRAME_EVERY + STEREO_SHIFT_PX * camera
                    for datagram in packer.fragments(camera, k, roll, ts32):
                        record("out", datagram, time_ns=t + 400_000)
    size = sum(Path(f).stat().st_size for f in rec.stats.files)
    print(
        f"synthesised {minutes:g} min ({steps} steps) in {time.perf_counter() - t_start:.1f} s: "
        f"{path} ({size / 1e6:.0f} MB in {len(rec.stats.files)} file(s))",
        flush=True,
    )


def patrol_mission(laps: int) -> str:
    """A mission TOML: `laps` times round a square at 1.2 m, no landing."""
    corners = (
        (0.0, 0.0),
        (PATROL_SIDE_M, 0.0),
        (PATROL_SIDE_M, PATROL_SIDE_M),
        (0.0, PATROL_SIDE_M),
    )
    lines = ['name = "patrol"', "cruise_speed_mps = 0.5", "land = false", ""]
    for _ in range(laps):
        for north, east in corners:
            lines += [
                "[[step]]",
                'kind = "waypoint"',
                f"pos_ned_m = [{north}, {east}, -1.2]",
                "yaw_rad = 0.0",
                "hold_s = 0.5",
                "",
            ]
    return "\n".join(lines)


def fly_patrol(path: Path, minutes: float) -> None:
    """Fly the patrol as two processes in lockstep over UDP, as users do: the simulator
    recording to `path` (`sim --lockstep --record`), the ground station flying the
    mission for `minutes` of telemetry (`gs --lockstep --autopilot`) and publishing its
    plan (WAYPOINTS) and every period's REFERENCE, which the simulator records; then
    the simulator is stopped (SIGINT) and its log finished."""
    import signal

    airobots = str(Path(sys.executable).with_name("airobots"))
    # ports of their own: other runs (tests, benches) use PROTOCOL.md's and small offsets
    offset = str(2000 + 100 * (os.getpid() % 400))
    t_start = time.perf_counter()
    laps = max(1, math.ceil(minutes * 60 / LAP_S))
    with tempfile.TemporaryDirectory() as tmp:
        mission = Path(tmp) / "patrol.toml"
        mission.write_text(patrol_mission(laps))
        partial = path.with_name(path.stem + ".flying.mcap")
        partial.unlink(missing_ok=True)  # an earlier run's, cut short
        sim_log = Path(tmp) / "sim.txt"
        with sim_log.open("w") as out:
            sim = subprocess.Popen(
                [airobots, "sim", "--lockstep", "--record", str(partial), "--port-offset", offset],
                stdout=out,
                stderr=subprocess.STDOUT,
            )
            try:
                time.sleep(3.0)  # its sockets open before the first command
                gs = subprocess.run(
                    [
                        *(airobots, "gs", "--lockstep", "--autopilot", "--mission", str(mission)),
                        *("--duration", f"{minutes * 60:g}", "--mission-timeout", "1e9"),
                        *("--port-offset", offset),
                    ],
                    capture_output=True,
                    text=True,
                )
            finally:
                sim.send_signal(signal.SIGINT)
                sim_rc = sim.wait(timeout=120)
        if gs.returncode != 0 or sim_rc != 0 or not partial.is_file():
            sys.exit(
                f"the patrol's flight failed (gs exit {gs.returncode}, sim exit {sim_rc}): "
                f"{(gs.stderr or gs.stdout).strip().splitlines()[-1:]} "
                f"{sim_log.read_text().strip().splitlines()[-1:]}"
            )
        os.replace(partial, path)
    print(
        f"flew a {minutes:g} min patrol ({laps} laps) in two processes in lockstep in "
        f"{time.perf_counter() - t_start:.1f} s: {path} ({path.stat().st_size / 1e6:.0f} MB)",
        flush=True,
    )


@dataclass(frozen=True)
class Run:
    """One command on one flight: medians over the repeats."""

    wall_s: float
    cpu_s: float
    peak_mb: float


# Each command runs under this small launcher, which forks it and reports its rusage on the
# pipe it is given.
# Linux carries the high-water RSS of the memory a process had before exec into its
# ru_maxrss (a child forked or vforked from this bench inherits the bench's: 121 MB after
# a patrol was flown here, above compare's own 45-75 MB); a child of the launcher starts
# from the launcher's few MB, so its peak is its own.
_LAUNCHER = """
import os, sys
report, argv = int(sys.argv[1]), sys.argv[2:]
pid = os.fork()
if pid == 0:
    try:
        os.close(report)
        os.execv(argv[0], argv)
    finally:
        os._exit(127)
_, status, ru = os.wait4(pid, 0)
os.write(report, f"{ru.ru_utime} {ru.ru_stime} {ru.ru_maxrss}".encode())
code = os.waitstatus_to_exitcode(status)
sys.exit(code if code >= 0 else 128 - code)
"""


def run_child(argv: list[str]) -> tuple[float, float, float]:
    """(wall s, CPU s, peak resident MB) of one child process, its own (wait4, in a launcher)."""
    read_fd, write_fd = os.pipe()
    start = time.perf_counter()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-S", "-c", _LAUNCHER, str(write_fd), *argv],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            pass_fds=(write_fd,),
        )
    finally:
        os.close(write_fd)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    proc.wait()
    wall = time.perf_counter() - start
    with os.fdopen(read_fd, "rb") as report:
        figures = report.read().split()
    if proc.returncode not in (0, 1) or len(figures) != 3:  # diff, compare: 1 on a finding
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}): {err.strip()}")
    user_s, sys_s, maxrss_kb = (float(x) for x in figures)
    return wall, user_s + sys_s, maxrss_kb / 1024


def commands(log: Path, series: str, tmp: Path) -> dict[str, list[str]]:
    """Each reading command's argv; `series` names the flight (a file or its pieces)."""
    airobots = str(Path(sys.executable).with_name("airobots"))
    rerun = str(Path(sys.executable).with_name("rerun"))
    return {
        "replay": [airobots, "replay", series, "--save", str(tmp / "flight.rrd"), "-q", "--force"],
        "compare": [airobots, "compare", series, "-q", "--json"],
        "info": [airobots, "info", series, "--json"],
        "dump": [
            airobots,
            "dump",
            series,
            "--type",
            "POSE,WRENCH",
            "-o",
            str(tmp / "d.txt"),
            "--force",
        ],
        "diff": [airobots, "diff", series, series],
        "check": [airobots, "check", series],
        "export": [airobots, "export", series, "-o", str(tmp / "bag"), "--force"],
        "rerun": [rerun, "mcap", "convert", str(log), "-o", str(tmp / "rerun.rrd")],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[10.0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--no-images", action="store_true", help="no camera frames")
    parser.add_argument("--split-duration", type=float, default=None, metavar="S")
    parser.add_argument(
        "--patrol", type=float, nargs="*", default=[], metavar="MINUTES", help="flown flights"
    )
    parser.add_argument("--commands", default="replay,compare,info,dump,check,diff,export,rerun")
    parser.add_argument("--cache-dir", type=Path, default=Path(tempfile.gettempdir()))
    args = parser.parse_args()
    args.cache_dir.mkdir(parents=True, exist_ok=True)
    wanted = [c.strip() for c in args.commands.split(",") if c.strip()]
    # a stereo log's name says the recorder's layout it was written with: since the eighth
    # pass the frames sit in chunks of their own (`_bulk`), and an older cached log (frames
    # and telemetry in the same chunks) is kept, not rewritten, for before/after runs
    tag = ("_noimg" if args.no_images else LAYOUT_TAG) + (
        f"_split{args.split_duration:g}" if args.split_duration else ""
    )
    flights: list[tuple[str, float, Path]] = []  # (kind, minutes, cached log)
    for minutes in args.minutes:
        cache = args.cache_dir / f"airobots_bench_replay_{minutes:g}min{tag}.mcap"
        pieces = sorted(cache.parent.glob(f"{cache.stem}_[0-9][0-9][0-9].mcap"))
        if not (cache.is_file() or pieces):
            synthesise(cache, minutes, not args.no_images, args.split_duration)
        flights.append(("synthetic", minutes, cache))
    for minutes in args.patrol:
        # patrol2: flown in two processes (REFERENCE in the log); the one-process
        # patrols cached as airobots_bench_patrol_* before it are not reused
        cache = args.cache_dir / f"airobots_bench_patrol2_{minutes:g}min.mcap"
        if not cache.is_file():
            fly_patrol(cache, minutes)
        flights.append(("patrol", minutes, cache))
    results: dict[tuple[str, float], dict[str, Run]] = {}
    for kind, minutes, cache in flights:
        pieces = sorted(cache.parent.glob(f"{cache.stem}_[0-9][0-9][0-9].mcap"))
        # rerun converts one file: the first piece of a split series stands in
        log = cache if cache.is_file() else pieces[0]
        label = f"{minutes:g} min{' patrol' if kind == 'patrol' else ''}"
        results[(kind, minutes)] = by = {}
        with tempfile.TemporaryDirectory() as tmp:
            argvs = commands(log, str(cache), Path(tmp))
            for name in wanted:
                runs = [run_child(argvs[name]) for _ in range(args.repeats)]
                r = Run(*(statistics.median(x) for x in zip(*runs, strict=True)))
                by[name] = r
                note = " (first piece only)" if name == "rerun" and pieces else ""
                print(
                    f"{label:<14} {name:<8} {r.wall_s:7.2f} s wall {r.cpu_s:7.2f} s CPU "
                    f"{r.peak_mb:7.0f} MB peak{note}  (load average {os.getloadavg()[0]:.1f})",
                    flush=True,
                )
    if "replay" in wanted and "rerun" in wanted:
        for (kind, minutes), by in results.items():
            ours, theirs = by["replay"], by["rerun"]
            print(
                f"{minutes:g} min {kind}: replay {ours.wall_s:.1f} s / {ours.peak_mb:.0f} MB "
                f"against rerun mcap convert {theirs.wall_s:.1f} s / {theirs.peak_mb:.0f} MB: "
                f"time x{theirs.wall_s / ours.wall_s:.2f}, "
                f"memory x{theirs.peak_mb / ours.peak_mb:.2f} in our favour; "
                f"replay < 60 s: {'met' if ours.wall_s < 60 else 'NOT met'}"
            )
    for kind in ("synthetic", "patrol"):
        lengths = sorted(m for k, m in results if k == kind)
        if len(lengths) < 2:
            continue
        shortest, longest = results[(kind, lengths[0])], results[(kind, lengths[-1])]
        for name in wanted:
            ratio = longest[name].peak_mb / shortest[name].peak_mb
            print(
                f"peak memory of {name} ({kind}): {lengths[-1]:g} min / {lengths[0]:g} min "
                f"= {ratio:.2f} (goal <= 1.3: {'met' if ratio <= 1.3 else 'NOT met'})"
            )


if __name__ == "__main__":
    main()
