"""`airobots sweep` on Ray: a 4-point mass sweep on 1 local worker against 2.

    .venv/bin/python bench/sweep.py [--runs 1] [--mission M]

Each point flies the shipped demo mission (takeoff, waypoints, the slide
along the wall, landing: about 40 simulated s), as `airobots sweep` does by
default, so that a point is as long as a real one and the fixed costs weigh
what they weigh in use. Prints, for 1 and 2 workers, the median wall time of
the points (first submitted to last result) and of the whole sweep (Ray's
start and stop included), Ray's start alone, the speed-ups 1 worker / 2
workers (goal >= 1.6 on 2 free cores), the throughput per worker in
simulated seconds per wall second, and the workers' CPU time for the points
with the share of a core each worker had (on a loaded machine the wall
figures say more about the load than about the sweep). The two sweeps' rows must be identical
(exit 1 if not).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

from airobots.flows.sweep import SweepConfig, SweepRun, run_sweep
from airobots.flows.sweep_points import parse_set

MASSES = "body.mass_kg=1.8,2.0,2.2,2.4"
GOAL = 1.6


def _sweep(mission: Path | None, workers: int, out: Path) -> SweepRun:
    cfg = SweepConfig(
        axes=(parse_set(MASSES),),
        out_dir=out,
        mission=mission,
        workers=workers,
        force=True,
        progress=False,
    )
    return run_sweep(cfg)


def main() -> int:
    """Run the benchmark; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--mission", type=Path, help="mission TOML (default: the demo's)")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    points: dict[int, list[float]] = {1: [], 2: []}
    total: dict[int, list[float]] = {1: [], 2: []}
    start: dict[int, list[float]] = {1: [], 2: []}
    cpu: dict[int, list[float]] = {1: [], 2: []}
    rows: dict[int, object] = {}
    sim_s = 0.0
    with tempfile.TemporaryDirectory(prefix="airobots-bench-sweep-") as tmp_name:
        tmp = Path(tmp_name)
        for _ in range(args.runs):
            for workers in (1, 2):
                run = _sweep(args.mission, workers, tmp / f"w{workers}")
                points[workers].append(run.points_wall_time_s)
                total[workers].append(run.wall_time_s)
                start[workers].append(run.ray_start_s)
                cpu[workers].append(run.points_cpu_s)
                rows[workers] = run.rows
                sim_s = sum(float(r["sim_time_s"] or 0.0) for r in run.rows)
    mission = args.mission or "the demo mission"
    print(f"4-point sweep of {MASSES} flying {mission}: {sim_s:.1f} s simulated in all")
    for w in (1, 2):
        p, t, s = (statistics.median(x[w]) for x in (points, total, start))
        print(
            f"{w} worker(s): points {p:.2f} s, whole sweep {t:.2f} s (Ray's start {s:.2f} s), "
            f"median of {args.runs}; {sim_s / p / w:.2f} simulated s per wall s per worker"
        )
    for w in (1, 2):
        c, p = statistics.median(cpu[w]), statistics.median(points[w])
        print(
            f"{w} worker(s): the points took {c:.1f} CPU s ({c / sim_s * 1e3:.0f} ms per "
            f"simulated s); each worker had {c / p / w:.0%} of a core"
        )
    c1, c2 = statistics.median(cpu[1]), statistics.median(cpu[2])
    print(
        f"CPU 2 workers / 1 worker: {c2 / c1:.2f} (about 1: spreading the points adds no work; "
        "a worker short of a full core is the machine's load)"
    )
    one, two = statistics.median(points[1]), statistics.median(points[2])
    whole = statistics.median(total[1]) / statistics.median(total[2])
    print(f"speed-up 1 worker / 2 workers: points {one / two:.2f}, whole sweep {whole:.2f} "
          f"(goal >= {GOAL}: {'met' if one / two >= GOAL else 'not met'})")  # fmt: skip
    load_after = os.getloadavg()[0]
    print(f"load average {load_before:.1f} before, {load_after:.1f} after, {os.cpu_count()} cores")
    same = rows[1] == rows[2]
    print(f"rows identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
