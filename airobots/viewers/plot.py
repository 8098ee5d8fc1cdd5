"""`compare --plot`: top and side views with the scene's walls, the position error and the
tool force over time with the mission's phases shaded, as a PNG (matplotlib, Agg)."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from airobots.codecs import PacketType
from airobots.errors import ViewerError
from airobots.log.flight import Flight
from airobots.viewers.compare import Comparison, ErrorSeries, contact_force_n, phases
from airobots.viewers.plan import Plan, scene_of

CONTACT_PHASES = ("touch", "press", "slide")  # the phases in which the tool holds a force
_PHASE_COLOURS = {"touch": "tab:olive", "press": "tab:pink", "slide": "tab:red"}


def _walls(ax_top: Any, ax_side: Any, flight: Flight) -> None:
    """The scene's boxes (the mock-up wall) as outlines: top view (east, north) and side
    view (north, height), yaw applied in the top view."""
    from matplotlib.patches import Polygon, Rectangle

    for box in scene_of(flight).box:
        (n, e, d), (sx, sy, sz) = box.center_ned_m, box.size_m
        c, s = math.cos(box.yaw_rad), math.sin(box.yaw_rad)
        corners = [
            (e + s * dx + c * dy, n + c * dx - s * dy)
            for dx, dy in (
                (-sx / 2, -sy / 2),
                (sx / 2, -sy / 2),
                (sx / 2, sy / 2),
                (-sx / 2, sy / 2),
            )
        ]
        ax_top.add_patch(Polygon(corners, closed=True, color="0.55", alpha=0.5, lw=0))
        ax_side.add_patch(
            Rectangle((n - sx / 2, -d - sz / 2), sx, sz, color="0.55", alpha=0.5, lw=0)
        )


def _shade_phases(axes: list[Any], flight: Flight, origin_ns: int, end_s: float) -> None:
    """Each mission phase (the ground station's phase events) as a band on the time axes;
    the contact phases coloured, the others alternating greys, names along the top."""
    times, names = phases(flight)
    if not len(times):
        return
    starts = (times - origin_ns) / 1e9
    ends = np.append(starts[1:], end_s)
    for k, (a, b, name) in enumerate(zip(starts, ends, names, strict=True)):
        colour = _PHASE_COLOURS.get(name, "0.85" if k % 2 else "0.93")
        for ax in axes:
            ax.axvspan(a, b, color=colour, alpha=0.25 if name in _PHASE_COLOURS else 0.6, lw=0)
        if b - a > 0.04 * end_s:
            axes[0].text(
                (a + b) / 2,
                0.98,
                name,
                transform=axes[0].get_xaxis_transform(),
                ha="center",
                va="top",
                fontsize=7,
                rotation=90,
            )


def _force_panel(ax: Any, flight: Flight, plan: Plan, origin_ns: int) -> None:
    """Measured tool force (MSTATE |F|) against the commanded EEFORCE |F| and the mission's
    target force over the contact phases."""
    t, f = contact_force_n(flight)
    if len(t):
        ax.plot((t - origin_ns) / 1e9, f, color="tab:red", lw=1.2, label="measured |F|")
    cmd = flight.channel(PacketType.EEFORCE)
    if cmd is not None and len(cmd):
        r = cmd.records
        mag = np.sqrt(r["fx_n"] ** 2 + r["fy_n"] ** 2 + r["fz_n"] ** 2)
        ax.plot(
            (cmd.sim_ns - origin_ns) / 1e9, mag, "--", color="tab:blue", lw=1, label="commanded |F|"
        )
    times, names = phases(flight)
    if plan.contact_force_n and len(times):
        target = plan.contact_force_n[0]
        starts = (times - origin_ns) / 1e9
        ends = np.append(starts[1:], starts[-1])
        first = True
        for a, b, name in zip(starts, ends, names, strict=True):
            if name in CONTACT_PHASES:
                ax.hlines(
                    target, a, b, color="k", lw=1, linestyles=":", label="target" if first else None
                )
                first = False
    ax.set(title="tool force", xlabel="time from first pose (s)", ylabel="force (N)")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)


def figure_format(out: str | os.PathLike[str]) -> str:
    """The figure format `out`'s extension names (`png`); ViewerError naming `out` when
    matplotlib cannot write it, so a command refuses the name before any work."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    formats = FigureCanvasAgg.get_supported_filetypes()
    suffix = os.path.splitext(os.fspath(out))[1].lower().lstrip(".")
    if suffix not in formats:
        raise ViewerError(
            f"cannot write a figure as {os.fspath(out)!r}: the name must end in one of "
            + ", ".join(f".{f}" for f in sorted(formats))
        )
    return suffix


def plot_comparison(
    report: Comparison,
    series: ErrorSeries,
    plan: Plan,
    out: str | os.PathLike[str],
    flight: Flight | None = None,
) -> None:
    """Write the figure to `out` (format from its extension); with the `flight` it also
    draws the scene's walls, a force panel and the mission's phases."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fmt = figure_format(out)  # before the figure: a bad name costs nothing
    fig, grid = plt.subplots(2, 2, figsize=(14, 9), constrained_layout=True)
    axes = grid.ravel()
    top, side, err, force = axes
    if flight is not None:
        _walls(top, side, flight)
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
    if flight is not None:
        _force_panel(force, flight, plan, origin)
        force.sharex(err)
        _shade_phases([err, force], flight, origin, float(t[-1]))
    else:
        force.set_visible(False)
    fig.suptitle(f"{os.path.basename(report.log)} against {report.plan}", fontsize=10)
    try:
        fig.savefig(out, dpi=100, format=fmt)
    except OSError as err_:
        raise ViewerError(f"cannot write {os.fspath(out)}: {err_.strerror or err_}") from err_
    finally:
        plt.close(fig)
