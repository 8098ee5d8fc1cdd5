"""`airobots diff` and `airobots check` on a 10-minute log, in one tree or several.

    .venv/bin/python bench/logread.py [--minutes 10] [--runs 3] [--trees /work/main .]

The flight (every command and telemetry channel at 100 Hz, waypoints every 2 s) is
synthesised once through the flight recorder and cached. Each command runs as a
subprocess with PYTHONPATH set to each tree in turn, so a tree before a change and
one after it are timed on the same file. Prints the median CPU time of `diff A A`,
of `check A` (`--skip-check`: not run; its re-fly of 60,000 steps takes long) and of
the reading that check does before it re-flies (the command and telemetry datagrams
plus the events, through `open_log`, then their decoding into the recording), then
the ratios first tree / each tree. The verdicts are only printed: this is a timing,
not a test.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# the read phase of check: open_log has moved between trees (recorder.reader -> log.reader)
READ = """
import sys, time
try:
    from airobots.log.reader import open_log
except ImportError:
    from airobots.recorder.reader import open_log
from airobots.codecs import PacketType
from airobots.flows import refly
t0, c0 = time.perf_counter(), time.process_time()
with open_log(sys.argv[1]) as log:
    dgs = [d for d in log.datagrams(
        ["POSE", "OMEGA", "MSTATE", "WRENCH", "CINPUTS", "EEFORCE", "MINPUTS", "JOYSTICK"]
    ) if d.valid]
    e = len(log.events())
c1 = time.process_time()
# check decodes what it read, before the re-fly (the decoder's name differs between trees)
if hasattr(refly, "_samples"):
    sum(1 for _ in refly._samples(iter(dgs), PacketType.POSE))
else:
    refly._recording(dgs, PacketType.POSE)
c2 = time.process_time()
print(f"{time.perf_counter() - t0:.3f} {len(dgs)} {e} {c1 - c0:.3f} {c2 - c1:.3f}")
"""


def synthesise(path: Path, minutes: float) -> None:
    """Write the flight with this tree's recorder; prints how long it took."""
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
    from airobots.recorder.flight_recorder import FlightRecorder

    period_ns, t0_ns = 10_000_000, 1_765_000_000_000_000_000
    steps = int(minutes * 60 * 100)
    t_start = time.perf_counter()
    with FlightRecorder(path) as rec:
        for k in range(steps):
            t = t0_ns + k * period_ns
            ts32, ts16 = k * 100, (k * 100) & 0xFFFF
            rec.record("in", Wrench(0.1, -0.1, -17.0, 0.0, 0.01, 0.0, 0, ts32).pack(), time_ns=t)
            rec.record("in", CInputs.from_servos([2048] * 8 + [3000], ts16).pack(), time_ns=t)
            rec.record("in", MInputs(0.01, -0.02, 0.03, 0.0, ts16).pack(), time_ns=t)
            rec.record("in", EEForce(1.5, 0.0, 0.0, 0.0, ts32).pack(), time_ns=t)
            rec.record("in", Joystick(512, 600, 512, 512, 0, ts16).pack(), time_ns=t)
            pose = Pose(0.001 * k % 2.0, 0.0, -1.0, 0.01, -0.02, 0.001 * k % 3.0, ts32)
            rec.record("out", pose.pack(), time_ns=t + 200_000)
            rec.record("out", Omega(512, 515, 509, ts16).pack(), time_ns=t + 200_000)
            ms = MState(0.12, 0.0, 0.0, 0.0, 1.5 if (k // 1000) % 2 else 0.0, 0.0, 0.0, ts32)
            rec.record("out", ms.pack(), time_ns=t + 200_000)
            if k % 200 == 0:
                wps = Waypoints((Waypoint(1, 2.0, 0.0, -1.0, 0.0, 1.0),), ts32)
                rec.record("out", wps.pack(), time_ns=t + 300_000)
    print(
        f"synthesised {minutes:g} min ({steps} steps) in {time.perf_counter() - t_start:.1f} s: "
        f"{path} ({path.stat().st_size / 1e6:.0f} MB)"
    )


def _children_cpu_s() -> float:
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return kids.ru_utime + kids.ru_stime


def _run(tree: Path, argv: list[str]) -> tuple[float, int, str]:
    """(CPU seconds of the command, exit code, its last line of output); CPU time, not
    wall time, since the shared machine's load makes wall times meaningless."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0, c0 = time.perf_counter(), _children_cpu_s()
    proc = subprocess.run(
        [sys.executable, *argv], env=env, cwd=tree, capture_output=True, text=True, check=False
    )
    last = (proc.stdout.strip().splitlines() or [""])[-1]
    cpu = _children_cpu_s() - c0
    print(f"  {' '.join(argv[:3])[:60]}: {cpu:.2f} s CPU, {time.perf_counter() - t0:.2f} s wall")
    return cpu, proc.returncode, last


def main() -> int:
    """Run the benchmark; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--trees", nargs="+", type=Path, default=[REPO])
    parser.add_argument("--cache", type=Path, default=None)
    parser.add_argument("--skip-check", action="store_true", help="time diff and the read only")
    args = parser.parse_args()
    log = (
        args.cache or Path(tempfile.gettempdir()) / f"airobots_bench_logread_{args.minutes:g}.mcap"
    )
    if not log.is_file():
        synthesise(log, args.minutes)
    print(f"log: {log} ({log.stat().st_size / 1e6:.0f} MB); load average {os.getloadavg()}")
    medians: dict[str, list[float]] = {"diff": [], "read": [], "decode": [], "check": []}
    for tree in args.trees:
        tree = tree.resolve()
        runs: dict[str, list[float]] = {k: [] for k in medians}
        for _ in range(args.runs):
            t, code, last = _run(tree, ["-m", "airobots_cli", "diff", str(log), str(log)])
            runs["diff"].append(t)
            diff_note = f"exit {code}"
            t, code, last = _run(tree, ["-c", READ, str(log)])
            fields = last.split() if code == 0 else ["nan"] * 5
            runs["read"].append(float(fields[3]))
            runs["decode"].append(float(fields[4]))
            read_note = f"{fields[1]} datagrams, {fields[0]} s wall"
            if not args.skip_check:
                t, code, _ = _run(tree, ["-m", "airobots_cli", "check", str(log)])
                runs["check"].append(t)
                check_note = f"exit {code}"
        for k in medians:
            medians[k].append(statistics.median(runs[k]) if runs[k] else float("nan"))
        print(
            f"{tree}: diff median {medians['diff'][-1]:.2f} s CPU ({diff_note}); check's read "
            f"median {medians['read'][-1]:.2f} s CPU ({read_note}), its decoding "
            f"{medians['decode'][-1]:.2f} s CPU; check median "
            f"{medians['check'][-1]:.2f} s CPU"
            + ("" if args.skip_check else f" ({check_note}, re-fly included)")
        )
    for i, tree in enumerate(args.trees[1:], start=1):
        ratios = ", ".join(f"{k} {medians[k][0] / medians[k][i]:.1f}x" for k in medians)
        print(f"{args.trees[0]} / {tree}: {ratios}")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
