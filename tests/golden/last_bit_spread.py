"""The measurement behind `flows.check.Tolerances`: how far a last-bit difference takes a re-fly.

    python tests/golden/last_bit_spread.py [--route closed|open] [--jobs 2]

Another CPU's float kernels differ in the last bit; to emulate that on one
machine, the golden set is re-flown with the vehicle's start moved by 1 nm
and 1e-12 rad (five ways, far below the wire's 1e-6), and the worst error
per channel and metric over logs and runs is printed beside the default
tolerance. Re-run it after the simulator or station changes, and keep each
default about three times the worst.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from airobots.flows.check import METRICS, Tolerances, check_logs

HERE = Path(__file__).resolve().parent
# (start position offset NED m, start yaw offset rad)
NUDGES = (
    ((1e-9, 0.0, 0.0), 0.0),
    ((0.0, 1e-9, 0.0), 0.0),
    ((0.0, 0.0, 0.0), 1e-12),
    ((-1e-9, 1e-9, 0.0), -1e-12),
    ((1e-9, -1e-9, 0.0), 1e-12),
)


def main(argv: list[str]) -> int:
    """Re-fly the golden set once per nudge; print the worst spread per channel and metric."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--route", default="closed", choices=("closed", "open"))
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    logs = sorted(HERE.glob("*.mcap"))
    if args.route == "open":
        logs = [p for p in logs if p.stem != "joystick"]  # records no commands
    worst: dict[tuple[str, str], tuple[float, str]] = {}
    with tempfile.TemporaryDirectory(prefix="airobots-spread-") as tmp:
        for i, (pos, yaw) in enumerate(NUDGES):
            vehicle = Path(tmp) / f"nudge{i}.toml"
            vehicle.write_text(f"[start]\nposition_ned_m = {list(pos)!r}\nyaw_rad = {yaw!r}\n")
            run = check_logs(logs, vehicle=vehicle, jobs=args.jobs, route=args.route)
            for report in run.reports:
                for ch in report.channels:
                    for metric, err in ch.max_error.items():
                        key = (ch.channel, metric)
                        if err > worst.get(key, (-1.0, ""))[0]:
                            worst[key] = (err, Path(report.path).stem)
            verdicts = ", ".join(f"{Path(r.path).stem} {r.exit_code}" for r in run.reports)
            print(f"nudge {i} (start {pos} m, yaw {yaw} rad): exit codes {verdicts}")
    tol = Tolerances()
    print(f"worst over {len(NUDGES)} nudges, {args.route} route:")
    for (channel, metric), (err, log) in sorted(worst.items()):
        unit, attr = METRICS[channel][metric]
        limit = getattr(tol, attr)
        print(f"  {channel} {metric}: {err:.3g} {unit} ({log}); default {limit:g} {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
