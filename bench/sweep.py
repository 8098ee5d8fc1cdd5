"""`airobots sweep` on Ray: a 4-point mass sweep on 1 local worker against 2.

    .venv/bin/python bench/sweep.py [--runs 1] [--mission M]

Prints, for 1 and 2 workers, the median wall time of the points (first
submitted to last result) and of the whole sweep (Ray's start and stop
included), the speed-up 1 worker / 2 workers (goal >= 1.6 on 2 free
cores), and the throughput per worker in simulated seconds per wall second.
The two sweeps' rows must be identical (exit 1 if not). The default mission
flies two waypoints (about 7.5 simulated s a point).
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

MISSION = """\
name = "bench sweep"
cruise_speed_mps = 0.5
climb_speed_mps = 0.5
descent_speed_mps = 0.3
takeoff_altitude_m = 0.6
land = false

[[step]]
kind = "waypoint"
pos_ned_m = [0.5, 0.0, -0.8]
yaw_rad = 0.0
hold_s = 0.5

[[step]]
kind = "waypoint"
pos_ned_m = [0.5, 0.4, -0.7]
yaw_rad = 0.3
hold_s = 0.5
"""
MASSES = "body.mass_kg=1.8,2.0,2.2,2.4"


def _sweep(mission: Path, workers: int, out: Path) -> SweepRun:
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
    parser.add_argument("--mission", type=Path, help="mission TOML (default: two waypoints)")
    args = parser.parse_args()
    points: dict[int, list[float]] = {1: [], 2: []}
    total: dict[int, list[float]] = {1: [], 2: []}
    rows: dict[int, object] = {}
    sim_s = 0.0
    with tempfile.TemporaryDirectory(prefix="airobots-bench-sweep-") as tmp_name:
        tmp = Path(tmp_name)
        mission = args.mission
        if mission is None:
            mission = tmp / "mission.toml"
            mission.write_text(MISSION, encoding="utf-8")
        for _ in range(args.runs):
            for workers in (1, 2):
                run = _sweep(mission, workers, tmp / f"w{workers}")
                points[workers].append(run.points_wall_time_s)
                total[workers].append(run.wall_time_s)
                rows[workers] = run.rows
                sim_s = sum(float(r["sim_time_s"] or 0.0) for r in run.rows)
    print(f"4-point sweep of {MASSES}: {sim_s:.1f} s simulated in all")
    for w in (1, 2):
        p, t = statistics.median(points[w]), statistics.median(total[w])
        print(
            f"{w} worker(s): points median {p:.2f} s, whole sweep {t:.2f} s "
            f"over {args.runs} run(s); {sim_s / p / w:.2f} simulated s per wall s per worker"
        )
    one, two = statistics.median(points[1]), statistics.median(points[2])
    print(f"speed-up 1 worker / 2 workers (points): {one / two:.2f} (goal >= 1.6)")
    print(
        f"speed-up with Ray's start and stop: "
        f"{statistics.median(total[1]) / statistics.median(total[2]):.2f}"
    )
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    same = rows[1] == rows[2]
    print(f"rows identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
