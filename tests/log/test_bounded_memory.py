"""Every reading command holds a window of the flight, not the flight: the peak of the
Python heap (tracemalloc, numpy's buffers included) of each command, on a short flight and
on one five times longer, must not grow with the length (a command that keeps every
packet grows ~4x), the summary's chunk index aside. The windows are shrunk (columnar
batches of 256 packets, a protobuf arena renewed every 128 parses, check's pairing
horizon 0.25 s, the recorder's chunks 0.1 s) so that flights of seconds span many."""

from __future__ import annotations

import gc
import importlib
import math
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from airobots.codecs import MState, Omega, Pose, Wrench
from airobots.flows import refly
from airobots.flows.check import check_log
from airobots.flows.diff import diff_logs
from airobots.log import info, reader
from airobots.log.dump import DumpFilter, format_rows, row, select
from airobots.log.info import log_info
from airobots.log.mcap_out import ChunkPolicy
from airobots.log.reader import open_log
from airobots.recorder.exporters.ros2 import export_ros2
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

PERIOD_NS = 10_000_000
T0_NS = 1_765_000_000_000_000_000
SHORT_S, LONG_S = 3.0, 15.0
CHECK_SHORT_S, CHECK_LONG_S = 1.0, 5.0  # re-flown under tracemalloc: slow
# the long flight's peak over the short one's; keeping every packet gives 3x and more
MAX_RATIO = 1.5


def _write(path: Path, seconds: float, touching: bool = False) -> Path:
    """A flight flown on recorded WRENCH commands (no ground station: check's open route);
    `touching`: with a plan (two waypoints) and the tool pressing the wall throughout."""
    config = RecorderConfig(chunk=ChunkPolicy(max_age_ns=100_000_000))  # chunks of 0.1 s
    with FlightRecorder(path, config, force=True) as rec:
        if touching:
            from airobots.codecs import Waypoint, Waypoints

            wps = (Waypoint(1, 0.5, 0.0, -1.0, 0.0, 0.0), Waypoint(2, 0.0, 0.5, -1.0, 0.0, 0.0))
            rec.record("out", Waypoints(wps, 0).pack(), time_ns=T0_NS)
        for k in range(int(seconds * 100)):
            t = T0_NS + k * PERIOD_NS
            ts32, ts16 = k * 100, (k * 100) & 0xFFFF
            rec.record("in", Wrench(0.0, 0.0, -17.0, 0.0, 0.0, 0.0, 0, ts32).pack(), time_ns=t)
            north = 0.5 * math.sin(0.2 * k * 0.01)
            pose = Pose(north, 0.0, -1.0, 0.0, 0.0, 0.0, ts32)
            rec.record("out", pose.pack(), time_ns=t + 200_000)
            rec.record("out", Omega(512, 512, 512, ts16).pack(), time_ns=t + 200_000)
            force_n = 1.5 + 0.1 * math.sin(0.05 * k) if touching else 0.0
            ms = MState(0.12, 0.0, 0.0, 0.0, force_n, 0.0, 0.0, ts32)
            rec.record("out", ms.pack(), time_ns=t + 200_000)
    return path


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("long")
    return _write(root / "short.mcap", SHORT_S), _write(root / "long.mcap", LONG_S)


@pytest.fixture(scope="module")
def check_flights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The 1 s and 5 s flights of the slow commands (check's re-flight, export's CDR and
    sqlite rows under tracemalloc: ~5 s of CPU for each 10 s of flight)."""
    root = tmp_path_factory.mktemp("check")
    return _write(root / "short.mcap", CHECK_SHORT_S), _write(root / "long.mcap", CHECK_LONG_S)


@pytest.fixture(autouse=True)
def small_windows(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(reader, "_BATCH", 256)
    # the protobuf arena's renewal: the reader's, or its datagram parser's module
    for name in ("airobots.log.reader", "airobots.log.raw_datagrams"):
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError:
            continue
        if hasattr(module, "PARSES_PER_MESSAGE"):
            monkeypatch.setattr(module, "PARSES_PER_MESSAGE", 128)
    monkeypatch.setattr(refly, "PAIR_HORIZON_NS", 250_000_000)
    # info's windows: chunks decoded at once, batches a rate counter queues
    monkeypatch.setattr(info, "DECODE_WINDOW", 8)
    monkeypatch.setattr(info, "PENDING_BATCHES", 8)


def _peak(run: Callable[[], object]) -> int:
    """Peak traced bytes while `run` runs (imports and caches warmed by a first run)."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        run()
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def _summary_bytes(path: Path) -> int:
    """What the open log holds: its summary, whose chunk index (~0.3 kB a chunk, by MCAP's
    design) is the one part that grows with the flight."""
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        with open_log(path):
            return tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()


def _peaks(
    make: Callable[[Path], Callable[[], object]], flights: tuple[Path, Path], collect: bool = False
) -> tuple[int, int]:
    """Peak traced bytes of the short and the long flight's run, summaries aside."""
    short, long = flights
    # warm on the long flight: imports, caches, and Python's free lists (tuples, floats,
    # frames), whose reuse tracemalloc would otherwise count as growth; no full
    # collection (it empties them) while measuring
    make(long)()
    if not collect:
        gc.disable()
    try:
        return (
            _peak(make(short)) - _summary_bytes(short),
            _peak(make(long)) - _summary_bytes(long),
        )
    finally:
        gc.enable()


def _assert_bounded(
    name: str,
    make: Callable[[Path], Callable[[], object]],
    flights: tuple[Path, Path],
    collect: bool = False,
    max_ratio: float = MAX_RATIO,
) -> None:
    peak_short, peak_long = _peaks(make, flights, collect)
    ratio = peak_long / peak_short
    assert ratio < max_ratio, (
        f"{name}: peak {peak_short / 1e6:.2f} MB for the short flight, "
        f"{peak_long / 1e6:.2f} MB for the 5x longer one (x{ratio:.2f}), summaries aside"
    )


@pytest.mark.slow
def test_check_holds_a_window(check_flights: tuple[Path, Path]) -> None:
    flights = check_flights

    def make(path: Path) -> Callable[[], object]:
        def run() -> object:
            report = check_log(path)
            assert report.error is None, report.error
            assert report.route == "open"
            assert sum(c.compared + c.missing for c in report.channels) > 0
            return report

        return run

    # check measured x1.64 here (~300 B a period) while Packet.fields() built a tuple of
    # dataclass Fields per call, two a compared packet: CPython's free lists of 7- and
    # 8-tuples (Pose's, MState's) filled towards their cap of 2000 each (~0.35 MB traced)
    # with the flight's length. With the names cached: x1.05. A check that held the
    # recorded flight (~1.2 kB a period) measures x2.5
    _assert_bounded("check", make, flights, collect=True, max_ratio=1.25)


def test_diff_holds_a_few_batches(flights: tuple[Path, Path]) -> None:
    def make(path: Path) -> Callable[[], object]:
        def run() -> object:
            report = diff_logs(path, path)
            assert report.identical
            assert report.channel("out/POSE").count_a == report.channel("out/POSE").count_b > 0
            return report

        return run

    _assert_bounded("diff", make, flights)


# export on the 1 s and 5 s flights: ~60 B a period here (~0 B on 3 s and 15 s); an export
# that held every message (~1.2 kB a period) is over 1000
MAX_EXPORT_BYTES_PER_PERIOD = 250


def test_export_holds_a_few_messages(check_flights: tuple[Path, Path], tmp_path: Path) -> None:
    def make(path: Path) -> Callable[[], object]:
        def run() -> object:
            # sqlite3: rosbags' mcap storage holds a chunk of its own (1 MiB) before writing
            bag = tmp_path / f"{path.stem}_bag"
            report = export_ros2(path, bag, "sqlite3", force=True, time_base="sim")
            assert report.counts["/airobots/pose"] == round(
                (CHECK_SHORT_S if path.stem == "short" else CHECK_LONG_S) * 100
            )
            return report

        return run

    _assert_per_period_growth(
        "export",
        make,
        check_flights,
        (CHECK_LONG_S - CHECK_SHORT_S) * 100,
        MAX_EXPORT_BYTES_PER_PERIOD,
    )


def _info(path: Path) -> object:
    with open_log(path) as log:
        return log_info(log)


def _dump(path: Path) -> int:
    with open_log(path) as log:
        rows = (row(d, log.start_ns, False) for d in select(log, DumpFilter(("POSE", "WRENCH"))))
        lines = sum(1 for _ in format_rows(rows, "json", False))
    assert lines == 2 * round((SHORT_S if path.stem == "short" else LONG_S) * 100)
    return lines


def test_info_and_dump_hold_a_window(flights: tuple[Path, Path]) -> None:
    _assert_bounded("info", lambda p: lambda: _info(p), flights)
    _assert_bounded("dump", lambda p: lambda: _dump(p), flights)


@pytest.fixture()
def small_replay_windows(monkeypatch: pytest.MonkeyPatch) -> None:
    from airobots.viewers import compare, replay

    monkeypatch.setattr(replay, "WINDOW_S", 0.5)
    monkeypatch.setattr(replay, "FIRST_PASS_WINDOW_S", 0.5)
    monkeypatch.setattr(replay, "ERROR_BLOCK", 64)
    monkeypatch.setattr(compare, "ERROR_BLOCK", 64)


# replay keeps, of the whole flight, the flown path (its one static line strip: 12 B a
# POSE sample in float32) and POSE's clock where its offset changes (a few samples here);
# the framing, the errors and the force target go window by window. Holding the whole
# flight's records measured 401 B a period here, the overview of POSE's fields and
# MSTATE's force (both clocks, ~120 B a period) 162 B, the flown path and the clock 55 B
MAX_REPLAY_BYTES_PER_PERIOD = 100


def _assert_per_period_growth(
    name: str,
    make: Callable[[Path], Callable[[], object]],
    flights: tuple[Path, Path],
    periods: float,
    max_bytes: int,
) -> None:
    """The long flight's peak over the short one's, per period more, under `max_bytes`."""
    peak_short, peak_long = _peaks(make, flights)
    per_period = (peak_long - peak_short) / periods
    assert per_period < max_bytes, (
        f"{name}: peak {peak_short / 1e6:.2f} MB for the short flight, "
        f"{peak_long / 1e6:.2f} MB for the 5x longer one: {per_period:.0f} B a period"
    )


# alone, and each window's drain waited for at once: replay's peak includes what Rerun's
# writer has not written yet, which on a loaded machine (the drain on its thread, one window
# behind) measured 107-217 B a period here; the test is of what replay keeps, not of how far
# the writer lags
@pytest.mark.alone
def test_replay_holds_a_window_and_the_overview(
    flights: tuple[Path, Path],
    tmp_path: Path,
    small_replay_windows: None,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from airobots.viewers import replay
    from airobots.viewers.replay import replay_file

    def drain_at_once(stream: replay._ImageStream) -> None:
        stream._join()
        stream._flush_writer()
        stream._join()

    monkeypatch.setattr(replay._ImageStream, "drain", drain_at_once)

    def make(path: Path) -> Callable[[], object]:
        def run() -> object:
            _, _, stats = replay_file(path, tmp_path / f"{path.stem}.rrd")
            periods = round((SHORT_S if path.stem == "short" else LONG_S) * 100)
            assert stats.rows["/world/vehicle"] == stats.rows["/plots/mstate/force"] == periods
            return stats

        return run

    _assert_per_period_growth(
        "replay", make, flights, (LONG_S - SHORT_S) * 100, MAX_REPLAY_BYTES_PER_PERIOD
    )


# compare streams its report (viewers.compare_stream): a window, and its sums in blocks
# (models.block_stats; here of 64 samples, so that a block's buffer is the same on both
# flights) of a step of the path, a cross-track distance, the tool force in contact and in
# its segment, a period each (every MSTATE here presses the wall). On 9 s and 45 s (on 3 s
# numpy's and the reader's caches still fill): 1.4-2.8 B a period; keeping those scalars for
# numpy's whole-flight sums (the fourth pass) measured 36
COMPARE_SHORT_S, COMPARE_LONG_S = 9.0, 45.0
MAX_COMPARE_BYTES_PER_PERIOD = 10


@pytest.fixture(scope="module")
def touching_flights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("touching")
    return (
        _write(root / "short.mcap", COMPARE_SHORT_S, touching=True),
        _write(root / "long.mcap", COMPARE_LONG_S, touching=True),
    )


def test_compare_streams_its_report(
    touching_flights: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from airobots.models import block_stats
    from airobots.viewers.compare_stream import compare_log

    monkeypatch.setattr(block_stats, "BLOCK", 64)

    def make(path: Path) -> Callable[[], object]:
        def run() -> object:
            report, _ = compare_log(path, window_s=0.5)
            n = round((COMPARE_SHORT_S if path.stem == "short" else COMPARE_LONG_S) * 100)
            assert report.samples == n and report.contact.samples == n
            assert len(report.contact_segments) == 1 and report.error_kind == "cross-track"
            return report

        return run

    peak_short, peak_long = _peaks(make, touching_flights)
    per_period = (peak_long - peak_short) / ((COMPARE_LONG_S - COMPARE_SHORT_S) * 100)
    assert per_period < MAX_COMPARE_BYTES_PER_PERIOD, (
        f"compare: peak {peak_short / 1e6:.2f} MB for the short flight, "
        f"{peak_long / 1e6:.2f} MB for the 5x longer one: {per_period:.0f} B a period"
    )


def _write_flown(path: Path, seconds: float) -> Path:
    """A flight as the two processes leave it (`sim --record` beside `gs --autopilot`): the
    ground station's REFERENCE every period (Timestamp = the period's POSE Timestamp, the
    phase changing every second) and a plan whose vertices grow with the flight, as a
    patrol's do (one every 4 periods: 75 on 3 s, 375 on 15 s)."""
    from airobots.codecs import Reference
    from airobots.models.trajectory import PLAN_ATTACHMENT

    periods = int(seconds * 100)
    rows = [f",{0.5 * (v % 2)},{0.01 * v},-1.0" for v in range(periods // 4)]
    plan = ("t,x,y,z\n" + "\n".join(rows) + "\n").encode()
    config = RecorderConfig(chunk=ChunkPolicy(max_age_ns=100_000_000))  # chunks of 0.1 s
    with FlightRecorder(path, config, force=True, attachments=[(PLAN_ATTACHMENT, plan)]) as rec:
        for k in range(periods):
            t = T0_NS + k * PERIOD_NS
            ts32, ts16 = k * 100, (k * 100) & 0xFFFF
            north = 0.5 * math.sin(0.2 * k * 0.01)
            rec.record("in", Wrench(0.0, 0.0, -17.0, 0.0, 0.0, 0.0, 0, ts32).pack(), time_ns=t)
            ref = Reference(north + 0.01, 0.0, -1.0, 0.0, 256 + k // 100 % 4, ts32)
            rec.record("in", ref.pack(), time_ns=t + 100_000)
            rec.record(
                "out", Pose(north, 0.0, -1.0, 0.0, 0.0, 0.0, ts32).pack(), time_ns=t + 200_000
            )
            rec.record("out", Omega(512, 512, 512, ts16).pack(), time_ns=t + 200_000)
            ms = MState(0.12, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ts32)
            rec.record("out", ms.pack(), time_ns=t + 200_000)
    return path


@pytest.fixture(scope="module")
def flown_flights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("flown")
    return _write_flown(root / "short.mcap", SHORT_S), _write_flown(root / "long.mcap", LONG_S)


# replay of a flown flight keeps what the synthetic one does (55 B a period), the plan's
# copy of the ground station's REFERENCE positions (24 B) and its times (8), with POSE's
# clock whole (REFERENCE's times are mapped through it); the setpoint and the errors go
# window by window, the overview keeps REFERENCE's phase changes alone. The peak is the
# first pass's, REFERENCE whole as the plan is built: 190-209 B a period measured (202-230
# before the eighth pass). The cross-track distance's temporaries grew with the plan up to
# 1M point-segment pairs (100 MB, models.trajectory._PAIRS, the peak of a 30-minute
# patrol): 1099 B a period here (the long flight's plan past 256 segments)
MAX_FLOWN_REPLAY_BYTES_PER_PERIOD = 300


# alone: replay's peak includes what Rerun's writer thread has not written yet; one xdist
# run beside another worker measured 217 B a period here
@pytest.mark.alone
def test_replay_of_a_flown_flight_holds_its_reference(
    flown_flights: tuple[Path, Path], tmp_path: Path, small_replay_windows: None
) -> None:
    from airobots.viewers.replay import replay_file

    def make(path: Path) -> Callable[[], object]:
        def run() -> object:
            _, plan, stats = replay_file(path, tmp_path / f"{path.stem}.rrd")
            periods = round((SHORT_S if path.stem == "short" else LONG_S) * 100)
            assert plan is not None and plan.reference_time_ns is not None
            assert stats.rows["/world/vehicle"] == stats.rows["/world/plan/setpoint"] == periods
            assert stats.rows["/plots/error/cross_track"] == periods
            return stats

        return run

    _assert_per_period_growth(
        "replay of a flown flight",
        make,
        flown_flights,
        (LONG_S - SHORT_S) * 100,
        MAX_FLOWN_REPLAY_BYTES_PER_PERIOD,
    )


# ... and what it holds of a window, whatever the log time it spans (a lockstep flight's
# 60 s of log held 58,000 periods, 9.7 minutes, of a 30-minute one: a peak twice the
# whole 5-minute flight's): at most WINDOW_POSES POSE samples, the setpoint's rows sent
# with them and each window's time-aligned errors taken against the stretch of REFERENCE
# around it (the whole reference's sort and copies, a block: 10 MB at 30 minutes). Their
# Python heap hides behind the first pass's peak (the REFERENCE whole as the plan is
# built, 190-205 B a period on these flights, 380 with the whole flight in one window;
# Rerun's copies are not traced), so the windows are counted: a structural bound, ~1 s
FLOWN_WINDOW_S = 5.0
FLOWN_WINDOW_POSES = 128


def test_replay_of_a_flown_flight_sends_a_window_at_a_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from airobots.viewers import replay

    log = _write_flown(tmp_path / "flown.mcap", FLOWN_WINDOW_S)
    monkeypatch.setattr(replay, "WINDOW_S", 600.0)  # the whole log at once, by log time
    monkeypatch.setattr(replay, "WINDOW_POSES", FLOWN_WINDOW_POSES)
    monkeypatch.setattr(replay, "FIRST_PASS_WINDOW_S", 1.0)
    # POSE rows of each window, rows of each setpoint batch, reference samples of each
    # window's errors
    poses: list[int] = []
    setpoints: list[int] = []
    stretches: list[int] = []
    log_pose, columns, around = replay._log_pose, replay._Sender.columns, replay._TimedPlan.around

    def spy_pose(s: Any, pose: Any, flown_path: bool = True) -> Any:
        poses.append(len(pose))
        return log_pose(s, pose, flown_path)

    def spy_columns(self: Any, entity: str, log_ns: Any, *args: Any, **kw: Any) -> None:
        if entity == replay.SETPOINT:
            setpoints.append(len(log_ns))
        columns(self, entity, log_ns, *args, **kw)

    def spy_around(self: Any, plan: Any, lo_ns: int, hi_ns: int) -> Any:
        narrowed = around(self, plan, lo_ns, hi_ns)
        stretches.append(len(narrowed.reference_time_ns))
        return narrowed

    monkeypatch.setattr(replay, "_log_pose", spy_pose)
    monkeypatch.setattr(replay._Sender, "columns", spy_columns)
    monkeypatch.setattr(replay._TimedPlan, "around", spy_around)
    _, plan, stats = replay.replay_file(log, tmp_path / "flown.rrd")
    periods = round(FLOWN_WINDOW_S * 100)
    assert plan is not None and plan.reference_time_ns is not None
    assert stats.rows["/world/plan/setpoint"] == stats.rows["/world/vehicle"] == periods
    assert stats.rows["/plots/error/time_aligned"] == periods
    assert sum(poses) == periods and max(poses) == FLOWN_WINDOW_POSES
    # a window's REFERENCE (one a period here) and, for the errors, the flight's first and
    # last and one each side
    assert sum(setpoints) == periods and max(setpoints) <= FLOWN_WINDOW_POSES + 1
    assert len(stretches) == len(poses) and max(stretches) <= FLOWN_WINDOW_POSES + 4
