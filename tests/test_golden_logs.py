"""The golden logs of tests/golden/: each re-flies bit for bit, and a changed vehicle shows."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots.control.station import StationConfig, ToolOutput, VehicleOutput
from airobots.flows.check import check_log
from airobots.flows.diff import diff_logs
from airobots.flows.lockstep_flight import fly_lockstep, mission_pilot
from airobots.log.reader import open_log
from airobots.models.mission import DEFAULT_MISSION_PATH, load_mission
from airobots.testing import assert_refly
from airobots_cli.main import cli

GOLDEN = Path(__file__).resolve().parent / "golden"
NAMES = ("hover", "waypoints", "contact", "cinputs", "joystick")
# numpy dispatch limits that make this machine take another CPU's float64 kernels (numpy reads
# the variable when it is imported, so they only act in a fresh process): no AVX2/FMA
# (X86_V3) and no AVX-512 at all, and AVX2 without AVX-512 (an AVX-512 machine then proves
# the goldens for the machines without it)
DISPATCH_LIMITS = ("X86_V3 X86_V4 AVX512_ICL AVX512_SPR", "X86_V4 AVX512_ICL AVX512_SPR")
AIROBOTS = Path(sys.executable).parent / "airobots"


def _make_golden():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("make_golden", GOLDEN / "make_golden.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_golden_set_is_complete() -> None:
    assert sorted(p.stem for p in GOLDEN.glob("*.mcap")) == sorted(NAMES)
    assert tuple(_make_golden().GOLDEN_LOGS) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_golden_log_passes_check_exact(name: str) -> None:
    report = check_log(GOLDEN / f"{name}.mcap", exact=True)
    stale = "if the simulator or ground station changed on purpose, run tests/golden/make_golden.py"
    assert report.exit_code == 0, "\n".join([stale, *report.lines()])
    assert report.warnings == ()  # vehicle and scene came from the log itself
    for ch in report.channels:
        assert ch.missing == 0 and ch.identical == ch.compared
    # telemetry and the station's commands of every step (a CINPUTS flight's kick is its one
    # WRENCH and EEFORCE)
    assert sum(ch.compared > 400 for ch in report.channels) == (3 if name == "joystick" else 5)


def _start_check(args: list[str], disabled: str) -> subprocess.Popen[str]:
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=disabled)
    return subprocess.Popen(
        [str(AIROBOTS), "check", *args, "--json"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _check_result(proc: subprocess.Popen[str], disabled: str) -> dict:  # type: ignore[type-arg]
    try:
        stdout, stderr = proc.communicate(timeout=1800)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode in (0, 1), stderr
    payload: dict = json.loads(stdout)  # type: ignore[type-arg]
    # the limit took: the checking process dispatched without the disabled extensions
    features = set(payload["platform"]["numpy_cpu_features"].split())
    assert not features & set(disabled.split())
    return payload


def _check_json(args: list[str], disabled: str) -> dict:  # type: ignore[type-arg]
    return _check_result(_start_check(args, disabled), disabled)


def _summary(payload: dict) -> str:  # type: ignore[type-arg]
    return json.dumps(
        [(Path(r["path"]).name, r["first_divergence"], r["platform"]) for r in payload["reports"]]
    )


@pytest.fixture(scope="module")
def dispatch_checks() -> Iterator[dict[str, subprocess.Popen[str]]]:
    """One `check --exact` process per dispatch limit, started together: the two run side by
    side on two cores, in their own processes (no Ray cluster to start for each)."""
    logs = [str(GOLDEN / f"{n}.mcap") for n in NAMES]
    procs = {d: _start_check([*logs, "--exact", "--jobs", "1"], d) for d in DISPATCH_LIMITS}
    try:
        yield procs
    finally:
        for proc in procs.values():
            if proc.poll() is None:  # a test that did not run, or failed early
                proc.kill()
                proc.communicate()


@pytest.mark.slow
@pytest.mark.parametrize("disabled", DISPATCH_LIMITS)
def test_golden_logs_pass_exact_under_numpy_dispatch_limits(
    disabled: str, dispatch_checks: dict[str, subprocess.Popen[str]]
) -> None:
    payload = _check_result(dispatch_checks[disabled], disabled)
    assert payload["exit_code"] == 0, _summary(payload)
    assert [r["route"] for r in payload["reports"]] == ["closed"] * len(NAMES)


@pytest.mark.slow
def test_the_cinputs_inspection_mission_re_flown_closed_loop_stays_within_1_mm(
    tmp_path: Path,
) -> None:
    """The default inspection mission (waypoints, wall contact, slide, landing) flown on servo
    commands, recorded here, re-flown closed loop with numpy's dispatch limited."""
    mission = load_mission(DEFAULT_MISSION_PATH)
    station = StationConfig.for_mission(mission, VehicleOutput.CINPUTS, ToolOutput.MINPUTS)
    log = tmp_path / "inspection_cinputs.mcap"
    flown = fly_lockstep(
        log,
        mission_pilot(land=mission.land),
        120.0,
        files={"mission": DEFAULT_MISSION_PATH},
        station=station,
        stop_when=lambda step: step.mission_done,
    )
    assert flown.sim_time_ns < 120e9  # the mission finished
    payload = _check_json([str(log), "--route", "closed"], DISPATCH_LIMITS[0])
    (report,) = payload["reports"]
    assert report["route"] == "closed"
    channels = {ch["channel"]: ch for ch in report["channels"]}
    assert channels["POSE"]["compared"] == flown.steps and channels["POSE"]["missing"] == 0
    assert channels["POSE"]["max_error"]["position"] <= 1e-3, _summary(payload)
    assert channels["MSTATE"]["max_error"]["position"] <= 1e-3, _summary(payload)
    assert channels["CINPUTS"]["compared"] == flown.steps - 1  # all but the kick's WRENCH


def test_golden_logs_hold_what_they_claim() -> None:
    with open_log(GOLDEN / "contact.mcap") as log:
        force = log.packets("MSTATE").records["fx_n"]
        assert force.max() > 1.0  # the end-effector pressed on the wall
    with open_log(GOLDEN / "cinputs.mcap") as log:
        assert log.raw_topics(["CINPUTS", "MINPUTS"], "in") == [
            "/raw/in/CINPUTS",
            "/raw/in/MINPUTS",
        ]
    with open_log(GOLDEN / "joystick.mcap") as log:
        assert log.raw_topics(direction="in") == ["/raw/in/JOYSTICK"]
    # every golden carries its ground station: re-flown closed loop, the station's commands compared
    report = check_log(GOLDEN / "joystick.mcap")
    assert report.route == "closed" and "JOYSTICK" in report.route_reason


def _heavier_vehicle(tmp_path: Path, log_name: str, factor: float) -> Path:
    with open_log(GOLDEN / log_name) as log:
        mass = tomllib.loads(log.attachments["dfmav.toml"].data.decode())["body"]["mass_kg"]
    path = tmp_path / "heavy.toml"
    path.write_text(f"[body]\nmass_kg = {mass * factor!r}\n", encoding="utf-8")
    return path


def test_five_percent_more_mass_fails_and_names_the_first_divergence(tmp_path: Path) -> None:
    heavy = _heavier_vehicle(tmp_path, "hover.mcap", 1.05)
    result = CliRunner().invoke(cli, ["check", str(GOLDEN / "hover.mcap"), "--vehicle", str(heavy)])
    assert result.exit_code == 1, result.output
    line = next(x for x in result.output.splitlines() if "first divergence" in x)
    # the take-off is the first time the thrust has to carry the weight
    channel, time_s = line.split("first divergence: ")[1].split(" at ")[:2]
    # closed loop the station answers the weight first: more thrust, or the state it flies
    assert channel in ("POSE", "OMEGA", "MSTATE", "WRENCH", "EEFORCE")
    assert 0.0 < float(time_s.split(" s")[0]) < 6.0
    assert "vehicle from " + str(heavy) in result.output
    # and the same file with the log's own mass passes
    same = _heavier_vehicle(tmp_path, "hover.mcap", 1.0)
    assert assert_refly(GOLDEN / "hover.mcap", exact=True, vehicle=same).ok


def test_jobs_two_gives_the_same_verdicts_as_one(tmp_path: Path) -> None:
    heavy = _heavier_vehicle(tmp_path, "hover.mcap", 1.05)
    logs = [str(GOLDEN / f"{n}.mcap") for n in ("hover", "cinputs", "joystick")]
    verdicts = {}
    for jobs in ("1", "2"):
        r = CliRunner().invoke(
            cli, ["check", *logs, "--vehicle", str(heavy), "--json", "--jobs", jobs]
        )
        assert r.exit_code == 1, r.output
        payload = json.loads(r.output)
        assert payload["jobs"] == int(jobs)
        verdicts[jobs] = [
            (Path(x["path"]).name, x["exit_code"], x["first_divergence"])
            for x in payload["reports"]
        ]
    assert verdicts["1"] == verdicts["2"]
    assert [v[1] for v in verdicts["1"]] == [1, 1, 1]


def test_diff_of_a_golden_log_with_itself_is_empty() -> None:
    report = diff_logs(GOLDEN / "contact.mcap", GOLDEN / "contact.mcap")
    assert report.identical
    assert {"out/POSE", "out/MSTATE", "in/WRENCH", "in/EEFORCE"} <= {
        c.channel for c in report.channels
    }


@pytest.mark.slow
def test_make_golden_regenerates_the_committed_log(tmp_path: Path) -> None:
    """The committed hover log is what make_golden.py writes today, datagram for datagram."""
    _make_golden().make("hover", tmp_path)
    report = diff_logs(GOLDEN / "hover.mcap", tmp_path / "hover.mcap")
    stale = "the flight changed: if meant, run tests/golden/make_golden.py and commit the logs"
    assert report.identical, "\n".join([stale, *report.lines()])
