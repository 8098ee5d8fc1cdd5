"""`airobots check` over the golden logs: one job against two (medians of a few runs).

    .venv/bin/python bench/check.py [--runs 3]

Prints the median wall time of `check_logs(golden, exact=True)` with 1 and
with 2 jobs, their ratio, and the re-fly rate in simulated seconds per wall
second. The two verdicts must agree; the figures are only printed.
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


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> int:
    """Run the benchmark; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    logs = sorted(GOLDEN.glob("*.mcap"))
    if not logs:
        print(f"no golden logs in {GOLDEN}; run tests/golden/make_golden.py", file=sys.stderr)
        return 2
    times: dict[int, list[float]] = {1: [], 2: []}
    cpu: dict[int, list[float]] = {1: [], 2: []}
    verdicts: dict[int, list[int]] = {}
    sim_s = 0.0
    for _ in range(args.runs):
        for jobs in (1, 2):
            before = _cpu_s()
            run = check_logs(logs, exact=True, jobs=jobs)
            cpu[jobs].append(_cpu_s() - before)
            times[jobs].append(run.wall_time_s)
            verdicts[jobs] = [r.exit_code for r in run.reports]
            sim_s = sum(r.steps for r in run.reports) * 0.01
    one, two = statistics.median(times[1]), statistics.median(times[2])
    print(f"golden logs: {len(logs)}, {sim_s:.1f} s simulated in all")
    for label, t in (("1 job ", one), ("2 jobs", two)):
        print(
            f"check --exact, {label}: median {t:.2f} s over {args.runs} runs "
            f"({sim_s / t:.1f}x real time)"
        )
    print(f"speed-up 1 job / 2 jobs: {one / two:.2f}")
    print(
        f"CPU s per run: 1 job {statistics.median(cpu[1]):.2f}, 2 jobs "
        f"{statistics.median(cpu[2]):.2f}; load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores (a busy machine leaves the second job no core)"
    )
    print(f"verdicts agree: {verdicts[1] == verdicts[2]} ({verdicts[1]})")
    return 0 if verdicts[1] == verdicts[2] else 1


if __name__ == "__main__":
    sys.exit(main())
