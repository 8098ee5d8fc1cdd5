"""`airobots check` over the golden logs: each route, one job against two (medians of a few runs).

    .venv/bin/python bench/check.py [--runs 3] [--routes closed,open]

Prints, for the closed route (simulator and ground station re-fly the
recorded JOYSTICK) and the open route (the recorded commands into the
simulator), the median wall time of `check_logs(golden, exact=True)` with 1
and with 2 jobs, the ratio, CPU seconds, and the re-fly rate in simulated
seconds per wall second, beside the load average. The open route leaves out
joystick.mcap, which records no commands. Within a route the two verdicts
must agree; the figures are only printed.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
from pathlib import Path

from airobots.flows.check import check_logs

GOLDEN = Path(__file__).resolve().parents[1] / "tests" / "golden"
JOBS = (1, 2)


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _logs(route: str) -> list[Path]:
    logs = sorted(GOLDEN.glob("*.mcap"))
    return [p for p in logs if p.stem != "joystick"] if route == "open" else logs


def bench_route(route: str, runs: int) -> bool:
    """Time one route with 1 and 2 jobs; prints its lines, returns whether the verdicts agree."""
    logs = _logs(route)
    times: dict[int, list[float]] = {j: [] for j in JOBS}
    cpu: dict[int, list[float]] = {j: [] for j in JOBS}
    verdicts: dict[int, list[int]] = {}
    sim_s = 0.0
    for _ in range(runs):
        for jobs in JOBS:
            before = _cpu_s()
            run = check_logs(logs, exact=True, jobs=jobs, route=route)
            cpu[jobs].append(_cpu_s() - before)
            times[jobs].append(run.wall_time_s)
            verdicts[jobs] = [r.exit_code for r in run.reports]
            sim_s = sum(r.steps for r in run.reports) * 0.01
    one, two = statistics.median(times[1]), statistics.median(times[2])
    print(f"{route} route: {len(logs)} golden logs, {sim_s:.1f} s simulated in all")
    for label, jobs, t in (("1 job ", 1, one), ("2 jobs", 2, two)):
        print(
            f"  check --exact --route {route}, {label}: median {t:.2f} s over {runs} runs "
            f"({sim_s / t:.1f}x real time), CPU {statistics.median(cpu[jobs]):.2f} s"
        )
    print(f"  speed-up 1 job / 2 jobs: {one / two:.2f}")
    print(f"  verdicts agree: {verdicts[1] == verdicts[2]} ({verdicts[1]})")
    return verdicts[1] == verdicts[2]


def main() -> int:
    """Run the benchmark; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--routes", default="closed,open")
    args = parser.parse_args()
    if not list(GOLDEN.glob("*.mcap")):
        print(f"no golden logs in {GOLDEN}; run tests/golden/make_golden.py", file=sys.stderr)
        return 2
    agree = [bench_route(route, args.runs) for route in args.routes.split(",")]
    print(
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
        f"(a busy machine leaves the second job no core)"
    )
    return 0 if all(agree) else 1


if __name__ == "__main__":
    sys.exit(main())
