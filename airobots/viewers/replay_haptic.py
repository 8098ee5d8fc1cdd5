"""HAPTIC and HAPTICDEV in the Rerun replay: the force on the operator's hand, the handle.

Entities (body FLU, like the rest of /world/vehicle):
  /world/vehicle/haptic_force   HAPTIC: the force rendered, an arrow at the tool tip
  /world/vehicle/haptic_handle  HAPTICDEV: the handle, a point about the tool's home,
                                and its whole path as a line strip
  /plots/haptic/force           HAPTIC fx, fy, fz, |F| and Contact
  /plots/hapticdev/position     HAPTICDEV px, py, pz; /plots/hapticdev/buttons
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import rerun as rr

from airobots.codecs import PacketType
from airobots.log.flight import Channel, Flight

FloatArray = npt.NDArray[np.float64]
FORCE_ARROW_M_PER_N = 0.05  # as the measured force's arrows: 5 cm per newton


class Sender(Protocol):
    """What replay.py's sender offers (send_columns with row counting)."""

    rec: rr.RecordingStream

    def columns(self, entity: str, log_ns: Any, columns: Any, sim_ns: Any = None) -> None: ...

    def scalars(
        self, entity: str, ch_log: Any, ch_sim: Any, values: Any, names: list[str]
    ) -> None: ...


def _flu(records: np.ndarray, x: str, y: str, z: str) -> FloatArray:
    """Base-frame (FRD axes) columns as body FLU vectors."""
    return np.stack(
        [records[x].astype(np.float64), -records[y].astype(np.float64), -records[z]], axis=-1
    ).astype(np.float64)


def _tool_tip_flu(flight: Flight, sim_ns: Any, home_flu: FloatArray) -> FloatArray:
    """The tool tip (MSTATE position) at `sim_ns`, body FLU; the home without MSTATEs."""
    ms = flight.channel(PacketType.MSTATE)
    if ms is None or not len(ms):
        return np.tile(home_flu, (len(sim_ns), 1))
    order = np.argsort(ms.sim_ns, kind="stable")
    t = ms.sim_ns[order]
    pos = _flu(ms.records[order], "px_m", "py_m", "pz_m") + (home_flu - _home_base_flu(flight))
    return np.stack([np.interp(sim_ns, t, pos[:, k]) for k in range(3)], axis=-1)


def _home_base_flu(flight: Flight) -> FloatArray:
    hx, hy, hz = flight.vehicle().manipulator.home_base_m
    return np.array([hx, -hy, -hz])


def log_haptic(s: Sender, flight: Flight, base_flu: tuple[float, float, float]) -> None:
    """Send the HAPTIC and HAPTICDEV channels of `flight`, if it has them."""
    home_flu = np.asarray(base_flu) + _home_base_flu(flight)
    hp = flight.channel(PacketType.HAPTIC)
    if hp is not None and len(hp):
        _log_force(s, flight, hp, home_flu)
    dev = flight.channel(PacketType.HAPTICDEV)
    if dev is not None and len(dev):
        _log_handle(s, dev, home_flu)


def _log_force(s: Sender, flight: Flight, hp: Channel, home_flu: FloatArray) -> None:
    r = hp.records
    force_flu = _flu(r, "fx_n", "fy_n", "fz_n")
    s.rec.log(
        "/world/vehicle/haptic_force", rr.Arrows3D.from_fields(colors=[[40, 120, 255]]), static=True
    )
    s.columns(
        "/world/vehicle/haptic_force",
        hp.time_ns,
        rr.Arrows3D.columns(
            origins=_tool_tip_flu(flight, hp.sim_ns, home_flu),
            vectors=force_flu * FORCE_ARROW_M_PER_N,
        ),
        hp.sim_ns,
    )
    force = np.stack([r["fx_n"], r["fy_n"], r["fz_n"]], axis=-1).astype(np.float64)
    s.scalars(
        "/plots/haptic/force",
        hp.time_ns,
        hp.sim_ns,
        np.hstack([force, np.linalg.norm(force, axis=1, keepdims=True), r["contact"][:, None]]),
        ["fx (N)", "fy (N)", "fz (N)", "|F| (N)", "contact"],
    )


def _log_handle(s: Sender, dev: Channel, home_flu: FloatArray) -> None:
    r = dev.records
    handle_flu = _flu(r, "px_m", "py_m", "pz_m") + home_flu
    s.rec.log(
        "/world/vehicle/haptic_handle",
        rr.Points3D.from_fields(radii=[0.006], colors=[[40, 200, 120]]),
        static=True,
    )
    s.columns(
        "/world/vehicle/haptic_handle",
        dev.time_ns,
        rr.Points3D.columns(positions=handle_flu),
        dev.sim_ns,
    )
    s.rec.log(
        "/world/vehicle/haptic_handle/path",
        rr.LineStrips3D([handle_flu], colors=[[40, 200, 120]], radii=[0.0015]),
        static=True,
    )
    s.scalars(
        "/plots/hapticdev/position",
        dev.time_ns,
        dev.sim_ns,
        np.stack([r["px_m"], r["py_m"], r["pz_m"]], axis=-1).astype(np.float64),
        ["px (m)", "py (m)", "pz (m)"],
    )
    s.scalars(
        "/plots/hapticdev/buttons", dev.time_ns, dev.sim_ns, r["buttons"][:, None], ["buttons"]
    )
