"""`airobots sweep`: fly a mission at every point of a parameter sweep, on Ray, and tabulate.

Each point is one Ray task: the mission flown in lockstep in the worker's
process (`flows.lockstep_flight.fly_lockstep`) with the point's effective
vehicle and gains files, then held against its plan by `viewers.compare`.
The task returns the row and the log's bytes, and the driver writes the log
under DIR, so logs come back whatever node flew them. `results.json` and
`results.csv` are rewritten (beside, then renamed) after every point, so a
Ctrl-C or a lost driver keeps every finished row. Rows are sorted by point
index and hold no wall-clock figure: the same sweep gives the same rows on 1
worker, 2 workers or a cluster.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from airobots.errors import AirobotsError, ConfigError
from airobots.flows.cluster import ray_session, run_tasks
from airobots.flows.sweep_points import Axis, SweepPoint, point_files, sweep_points
from airobots.models.mission import DEFAULT_MISSION_PATH, load_mission
from airobots.models.scene import load_scene, scene_to_toml

RESULTS_JSON = "results.json"
RESULTS_CSV = "results.csv"
RESULTS_PLOT = "results.png"
MAX_FLIGHT_S = 300.0  # simulated: a mission that never finishes stops here (mission_done false)
# the compare figures of a row, in column order (units in the names)
FIGURES = (
    "cross_track_max_m",
    "time_aligned_max_m",
    "waypoint_misses",
    "slide_force_mean_n",
    "slide_force_std_n",
    "flight_time_s",
    "error_m",
)


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to fly one point: texts only, so any node can fly it."""

    index: int
    params: tuple[tuple[str, float | int], ...]
    vehicle_toml: str
    gains_toml: str
    mission_toml: str
    scene_toml: str
    output: str
    max_error_m: float | None
    command_line: str = ""  # the driver's: a worker's own is Ray's default_worker.py


@dataclass(frozen=True)
class PointResult:
    """A flown point: its row (parameters, compare figures, pass/fail) and its log."""

    index: int
    row: dict[str, Any]
    log: bytes
    cpu_s: float = 0.0  # the worker's CPU time for the point (outside the row: not repeatable)


def log_name(index: int) -> str:
    """The file name of point `index`'s log under the sweep's directory."""
    return f"point-{index:03d}.mcap"


_LOG_NAME = re.compile(r"point-\d{3,}\.mcap")  # `log_name`'s, and no path


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def fly_point(task: PointTask) -> PointResult:
    """Fly one sweep point in this process and compare it with its plan (a Ray task)."""
    cpu0 = time.process_time()
    # the flight stack (PyBullet, the station, the recorder) is the workers' to import: the
    # driver, which only plans and writes, starts the cluster that much sooner
    from airobots.control.pilot import MissionPilot
    from airobots.control.station import StationConfig, VehicleOutput
    from airobots.flows.lockstep_flight import centred_joystick, fly_lockstep
    from airobots.log.flight import load_flight
    from airobots.viewers.compare import compare_flight
    from airobots.viewers.plan import log_plan

    with tempfile.TemporaryDirectory(prefix="airobots-point-") as tmp_name:
        tmp = Path(tmp_name)
        files: dict[str, Path] = {}
        for role, text in (
            ("vehicle", task.vehicle_toml),
            ("gains", task.gains_toml),
            ("mission", task.mission_toml),
            ("scene", task.scene_toml),
        ):
            path = tmp / f"{role}.toml"
            path.write_text(text, encoding="utf-8")
            files[role] = path
        mission = load_mission(files["mission"])
        log = tmp / log_name(task.index)
        meta = {"sweep_point": str(task.index)}
        if task.command_line:
            meta["command_line"] = task.command_line
        meta.update({f"sweep.{k}": repr(v) for k, v in task.params})
        # the demo's pilot and end: to engine-off after landing (held, for a mission
        # that does not land), so a row's figures are the demo's for the same files
        pilot = MissionPilot(land=mission.land)
        flight = fly_lockstep(
            log,
            lambda last, time_ns: centred_joystick(pilot.update(last).buttons, time_ns),
            MAX_FLIGHT_S,
            files=files,
            station=StationConfig.for_mission(mission, VehicleOutput(task.output)),
            metadata=meta,
            stop_when=lambda _step: pilot.done,
            phase_events=True,
            reference=True,  # the station's timed reference: the time-aligned error
        )
        loaded = load_flight(log, images=False)
        report, _ = compare_flight(loaded, log_plan(loaded))
        data = log.read_bytes()
    slide = report.slide_force if report.slide_force and report.slide_force.samples else None
    error = _finite(report.error_m)
    row: dict[str, Any] = {"index": task.index, **dict(task.params)}
    row.update(
        cross_track_max_m=_finite(report.cross_track_max_m),
        time_aligned_max_m=_finite(report.timed_max_m) if report.timed_samples else None,
        waypoint_misses=sum(w.reached_at_s is None for w in report.waypoints),
        slide_force_mean_n=None if slide is None else _finite(slide.mean_n),
        slide_force_std_n=None if slide is None else _finite(slide.std_n),
        flight_time_s=_finite(report.flight_time_s),
        error_m=error,
        error_kind=report.error_kind,
        passed=None
        if task.max_error_m is None
        else error is not None and error <= task.max_error_m,
        mission_done=pilot.done,
        sim_time_s=flight.sim_time_ns / 1e9,
        final_mode=flight.final_mode.value,
        log=log_name(task.index),
        error=None,
    )
    return PointResult(task.index, row, data, time.process_time() - cpu0)


@dataclass(frozen=True)
class SweepConfig:
    """A sweep as the command line gives it."""

    axes: tuple[Axis, ...]
    out_dir: Path
    zip_axes: bool = False
    mission: Path | None = None
    vehicle: Path | None = None
    gains: Path | None = None
    scene: Path | None = None
    output: str = "wrench"
    max_error_m: float | None = None
    workers: int = 1
    ray_address: str | None = None
    force: bool = False
    progress: bool = True


@dataclass(frozen=True)
class SweepRun:
    """What a sweep did: its rows (by point index), points planned, Ctrl-C, where written."""

    rows: tuple[dict[str, Any], ...]
    points: int
    interrupted: bool
    cpus: int
    wall_time_s: float  # Ray's start and stop included
    points_wall_time_s: float  # first point submitted to last result
    out_dir: Path
    ray_start_s: float = 0.0  # starting (or joining) the cluster: serial, whatever the CPUs
    points_cpu_s: float = 0.0  # the workers' CPU time for the points, all together

    @property
    def failed(self) -> int:
        """Rows that did not fly, or flew past --max-error."""
        return sum(r["error"] is not None or r["passed"] is False for r in self.rows)


def _read(path: Path | None, default: Path, what: str) -> str:
    source = path if path is not None else default
    try:
        return source.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read the {what} file {source}: {err}") from err


def driver_command_line() -> str:
    """This process's command line as a log's metadata records it (`default_metadata`)."""
    return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])


def plan_tasks(cfg: SweepConfig) -> tuple[list[SweepPoint], list[PointTask]]:
    """Every point's task, every file read and every value checked (ConfigError) first."""
    if cfg.output not in ("wrench", "cinputs"):
        raise ConfigError(f"--output must be wrench or cinputs, got {cfg.output!r}")
    points = sweep_points(cfg.axes, cfg.zip_axes)
    mission_text = _read(cfg.mission, DEFAULT_MISSION_PATH, "mission")
    load_mission(cfg.mission)  # named errors before anything flies
    scene_text = scene_to_toml(load_scene(cfg.scene))
    tasks = []
    for p in points:
        files = point_files(p, cfg.axes, cfg.vehicle, cfg.gains)
        tasks.append(
            PointTask(
                p.index,
                p.params,
                files.vehicle_toml,
                files.gains_toml,
                mission_text,
                scene_text,
                cfg.output,
                cfg.max_error_m,
                driver_command_line(),
            )
        )
    return points, tasks


def _check_out_dir(out: Path, force: bool, inputs: Sequence[Path | None], points: int) -> None:
    """Refuse a DIR that is a file or already holds a sweep (without --force), and any
    output that would overwrite an input file, even with --force."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a directory")
    outputs = [out / n for n in (RESULTS_JSON, RESULTS_CSV, RESULTS_PLOT)]
    outputs += [out / log_name(i) for i in range(points)]
    written = {p.resolve() for p in outputs}
    for given in inputs:
        if given is not None and given.resolve() in written:
            raise ConfigError(f"the sweep would overwrite its input {given}; choose another --out")
    if out.is_dir() and not force:
        taken = [p.name for p in outputs if p.exists()]
        taken += sorted(p.name for p in out.glob("point-*.mcap") if p.name not in taken)
        if taken:
            raise ConfigError(
                f"--out {out} already holds a sweep ({taken[0]}); give --force to replace it"
            )


def replaced_sweep_files(out: Path) -> list[Path]:
    """What a --force sweep into `out` replaces: the point logs the earlier sweep's
    results.json names, then its results (results.json last, so a run stopped midway
    still names what is left). Nothing else in `out`; nothing without a readable
    results.json, which alone says a file is that sweep's."""
    doc_path = out / RESULTS_JSON
    try:
        rows = json.loads(doc_path.read_text(encoding="utf-8"))["rows"]
        names = {row.get("log") for row in rows}
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return []
    logs = sorted(out / n for n in names if isinstance(n, str) and _LOG_NAME.fullmatch(n))
    results = [out / RESULTS_CSV, out / RESULTS_PLOT, doc_path]
    return [p for p in [*logs, *results] if p.is_file()]


def write_atomic(path: Path, data: bytes) -> None:
    """Write `path` beside (a temporary name in the same folder), then rename over it."""
    tmp = path.with_name(f".{path.name}.part")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _columns(axes: Sequence[Axis]) -> list[str]:
    return ["index", *(a.name for a in axes), *FIGURES, "passed", "error_kind",
            "mission_done", "sim_time_s", "final_mode", "log", "error"]  # fmt: skip


def results_csv(rows: Sequence[dict[str, Any]], axes: Sequence[Axis]) -> bytes:
    """The rows as CSV (empty cells for missing figures)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=_columns(axes), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in writer.fieldnames})
    return buf.getvalue().encode()


def write_results(
    cfg: SweepConfig,
    rows: Sequence[dict[str, Any]],
    points: int,
    interrupted: bool,
    extra: dict[str, Any],
) -> None:
    """results.json and results.csv of the rows so far (sorted by point index)."""
    ordered = sorted(rows, key=lambda r: r["index"])
    doc = {
        "sweep": {
            "keys": [a.name for a in cfg.axes],
            "values": {a.name: list(a.values) for a in cfg.axes},
            "mode": "zip" if cfg.zip_axes else "grid",
            "mission": str(cfg.mission or DEFAULT_MISSION_PATH),
            "vehicle": str(cfg.vehicle) if cfg.vehicle else "default",
            "gains": str(cfg.gains) if cfg.gains else "default",
            "output": cfg.output,
            "max_error_m": cfg.max_error_m,
        },
        "points": points,
        "done": len(ordered),
        "interrupted": interrupted,
        **extra,
        "rows": ordered,
    }
    write_atomic(cfg.out_dir / RESULTS_JSON, (json.dumps(doc, indent=2) + "\n").encode())
    write_atomic(cfg.out_dir / RESULTS_CSV, results_csv(ordered, cfg.axes))


def _failed_row(point: SweepPoint, message: str) -> dict[str, Any]:
    row: dict[str, Any] = {"index": point.index, **dict(point.params)}
    row.update({k: None for k in FIGURES})
    row.update(passed=False, error_kind=None, mission_done=False, sim_time_s=None,
               final_mode=None, log=None, error=message)  # fmt: skip
    return row


class _SigintLatch:
    """Once the points are flown, Ctrl-C is noted, not raised: Ray's shutdown and the
    results, the plot and the summary are finished, and the run reports it (exit 130)."""

    def __init__(self) -> None:
        self.caught = False
        self._old: Any = None

    def _note(self, signum: int, frame: Any) -> None:
        self.caught = True

    def arm(self) -> None:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._note)

    def disarm(self) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None


def run_sweep(cfg: SweepConfig) -> SweepRun:
    """Check everything, then fly every point on Ray and write DIR's logs and results."""
    points, tasks = plan_tasks(cfg)
    _check_out_dir(
        cfg.out_dir, cfg.force, [cfg.mission, cfg.vehicle, cfg.gains, cfg.scene], len(points)
    )
    latch = _SigintLatch()
    try:
        return _run(cfg, points, tasks, latch)
    finally:
        latch.disarm()


def _run(
    cfg: SweepConfig, points: list[SweepPoint], tasks: list[PointTask], latch: _SigintLatch
) -> SweepRun:
    rows: dict[int, dict[str, Any]] = {}
    t0 = time.perf_counter()
    with ray_session(cfg.workers, cfg.ray_address) as session:
        cfg.out_dir.mkdir(parents=True, exist_ok=True)  # once there is a cluster to fly on
        if cfg.force:  # an earlier sweep's logs would pass for this one's points
            for path in replaced_sweep_files(cfg.out_dir):
                try:
                    path.unlink(missing_ok=True)
                except OSError as err:
                    raise ConfigError(
                        f"cannot remove {path} of the sweep --force replaces: {err.strerror or err}"
                    ) from err
        extra: dict[str, Any] = {"cpus": session.cpus, "ray_start_s": time.perf_counter() - t0}

        def save(index: int, result: PointResult) -> None:
            if result.log:  # a point that could not fly has no log
                write_atomic(cfg.out_dir / log_name(index), result.log)
            rows[index] = result.row
            extra["points_cpu_s"] = extra.get("points_cpu_s", 0.0) + result.cpu_s
            write_results(cfg, list(rows.values()), len(points), False, extra)

        t1 = time.perf_counter()
        run = run_tasks(_fly_or_error, tasks, save, progress=cfg.progress)
        latch.arm()  # Ray's shutdown (seconds for a local cluster) and the writing
        extra["points_wall_time_s"] = time.perf_counter() - t1
    for index, message in run.failures.items():
        rows[index] = _failed_row(points[index], message)
    wall = time.perf_counter() - t0
    extra["wall_time_s"] = wall
    ordered = tuple(sorted(rows.values(), key=lambda r: r["index"]))
    if ordered:
        from airobots.viewers.sweep_plot import plot_sweep

        png = plot_sweep(ordered, [a.name for a in cfg.axes], FIGURES)
        write_atomic(cfg.out_dir / RESULTS_PLOT, png)
    interrupted = run.interrupted or latch.caught
    write_results(cfg, ordered, len(points), interrupted, extra)
    points_wall = float(extra["points_wall_time_s"])
    return SweepRun(
        ordered,
        len(points),
        interrupted,
        session.cpus,
        wall,
        points_wall,
        cfg.out_dir,
        float(extra["ray_start_s"]),
        float(extra.get("points_cpu_s", 0.0)),
    )


def _fly_or_error(task: PointTask) -> PointResult:
    """`fly_point`, with an AirobotsError turned into a failed row instead of a lost task."""
    try:
        return fly_point(task)
    except AirobotsError as err:
        point = SweepPoint(task.index, task.params)
        return PointResult(task.index, _failed_row(point, str(err)), b"")
