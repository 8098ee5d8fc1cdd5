"""`compare --plot`: top view, side view and error over time, as a PNG (matplotlib, Agg)."""

from __future__ import annotations

import os

import numpy as np

from airobots.errors import ViewerError
from airobots.viewers.compare import Comparison, ErrorSeries
from airobots.viewers.plan import Plan


def plot_comparison(
    report: Comparison, series: ErrorSeries, plan: Plan, out: str | os.PathLike[str]
) -> None:
    """Write the figure to `out` (format from its extension)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
    formats = fig.canvas.get_supported_filetypes()
    suffix = os.path.splitext(os.fspath(out))[1].lower().lstrip(".")
    if suffix not in formats:
        plt.close(fig)
        raise ViewerError(
            f"cannot write a figure as {os.fspath(out)!r}: the name must end in one of "
            + ", ".join(f".{f}" for f in sorted(formats))
        )
    top, side, err = axes
    flown = series.pos_ned_m
    planned = plan.pos_ned_m
    # top view: east to the right, north up, as on a map
    top.plot(planned[:, 1], planned[:, 0], "--", color="tab:orange", label="planned")
    top.plot(flown[:, 1], flown[:, 0], color="tab:blue", label="flown")
    side.plot(planned[:, 0], -planned[:, 2], "--", color="tab:orange", label="planned")
    side.plot(flown[:, 0], -flown[:, 2], color="tab:blue", label="flown")
    wps = plan.waypoints_ned_m
    if len(wps):
        top.scatter(wps[:, 1], wps[:, 0], marker="x", color="tab:red", zorder=3, label="waypoints")
        side.scatter(wps[:, 0], -wps[:, 2], marker="x", color="tab:red", zorder=3)
        for label, w in zip(plan.waypoint_labels, wps, strict=True):
            top.annotate(label, (w[1], w[0]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    top.set(title="top view", xlabel="east (m)", ylabel="north (m)")
    side.set(title="side view", xlabel="north (m)", ylabel="height (m)")
    for ax in (top, side):
        # equal scales, the limits widened rather than the axes squashed
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    top.legend(loc="best", fontsize=8)
    origin = int(series.time_ns[0])
    t = (series.time_ns - origin) / 1e9
    err.plot(t, series.cross_track_m, color="tab:green", label="cross-track")
    if len(series.timed_time_ns):
        err.plot(
            (series.timed_time_ns - origin) / 1e9,
            series.timed_error_m,
            color="tab:purple",
            label="time-aligned",
        )
    err.set(title="position error", xlabel="time from first pose (s)", ylabel="error (m)")
    err.set_ylim(bottom=0.0, top=max(1e-3, float(np.nanmax(series.cross_track_m)) * 1.1))
    if len(series.timed_error_m):
        err.set_ylim(top=max(err.get_ylim()[1], float(series.timed_error_m.max()) * 1.1))
    err.legend(loc="best", fontsize=8)
    err.grid(alpha=0.3)
    fig.suptitle(f"{os.path.basename(report.log)} against {report.plan}", fontsize=10)
    try:
        fig.savefig(out, dpi=100)
    except OSError as err_:
        raise ViewerError(f"cannot write {os.fspath(out)}: {err_.strerror or err_}") from err_
    finally:
        plt.close(fig)
