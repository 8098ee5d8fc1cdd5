"""Ctrl-C once the points are flown (Ray shutting down, the results being written): the
run still writes its results, plot and summary, and says it was interrupted (exit 130)."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from airobots.flows import sweep
from airobots.flows.cluster import Session, TaskRun


def _ctrl_c() -> None:
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.05)  # the handler runs here, in the main thread


@contextmanager
def _cluster_interrupted_at_shutdown(workers: int, address: str | None) -> Iterator[Session]:
    yield Session(None, workers)
    _ctrl_c()  # as a local cluster's ray.shutdown() takes its seconds


def _one_point(fn: Any, tasks: Any, on_result: Any, **_: Any) -> TaskRun:
    # the driver's side of a flown point: its row and log bytes, as a worker returns them
    task = tasks[0]
    row = sweep._failed_row(sweep.SweepPoint(task.index, task.params), "")
    row.update({k: 1.0 for k in sweep.FIGURES}, waypoint_misses=0, error=None, passed=None,
               mission_done=True, sim_time_s=42.0, final_mode="engine_off",
               log=sweep.log_name(task.index))  # fmt: skip
    on_result(task.index, sweep.PointResult(task.index, row, b"log bytes"))
    return TaskRun(done=1)


def test_ctrl_c_during_ray_shutdown_keeps_everything_and_exits_130(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # it printed "Aborted!", exit 1, no plot, no table: the Ctrl-C test of test_sweep_ray
    # interrupts while points fly, on a running cluster (no shutdown to wait for)
    from airobots_cli.sweep_cmd import command

    monkeypatch.setattr(sweep, "ray_session", _cluster_interrupted_at_shutdown)
    monkeypatch.setattr(sweep, "run_tasks", _one_point)
    out = tmp_path / "swint"
    before = signal.getsignal(signal.SIGINT)  # an earlier test of the session may have set one
    result = CliRunner().invoke(command, ["--set", "body.mass_kg=1.9", "--out", str(out)])
    assert result.exit_code == 130, result.output
    assert "1/1 points" in result.output and "interrupted" in result.output
    assert "Aborted" not in result.output
    assert signal.getsignal(signal.SIGINT) is before  # given back
    doc = json.loads((out / "results.json").read_text())
    assert doc["interrupted"] is True and doc["done"] == 1
    assert (out / "results.png").stat().st_size > 1000
    assert (out / "point-000.mcap").read_bytes() == b"log bytes"


def test_cli_ctrl_c_before_any_point_is_one_line_and_130(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from airobots_cli.sweep_cmd import command

    def no_cluster_yet(cfg: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep, "run_sweep", no_cluster_yet)
    result = CliRunner().invoke(command, ["--set", "body.mass_kg=1.9", "--out", str(tmp_path)])
    assert result.exit_code == 130 and "Aborted" not in result.output
    assert result.output.strip().splitlines() == ["error: interrupted before any point flew"]


def _points_then_ctrl_c(log: bytes, flown: int) -> Any:
    """A cluster that flies the first `flown` points (each log `log`), then is interrupted."""

    def run(fn: Any, tasks: Any, on_result: Any, **_: Any) -> TaskRun:
        for task in tasks[:flown]:
            row = sweep._failed_row(sweep.SweepPoint(task.index, task.params), "")
            row.update(error=None, passed=None, log=sweep.log_name(task.index))
            on_result(task.index, sweep.PointResult(task.index, row, log))
        return TaskRun(done=flown, interrupted=flown < len(tasks))

    return run


def test_a_forced_sweep_interrupted_leaves_no_log_of_the_sweep_it_replaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from airobots_cli.sweep_cmd import command

    out = tmp_path / "sw"
    monkeypatch.setattr(sweep, "ray_session", lambda w, a: _cluster_at(w))
    monkeypatch.setattr(sweep, "run_tasks", _points_then_ctrl_c(b"old", 2))
    old = CliRunner().invoke(command, ["--set", "body.mass_kg=1.9,2.0", "--out", str(out)])
    assert old.exit_code == 0, old.output
    assert (out / "point-001.mcap").read_bytes() == b"old"
    (out / "notes.txt").write_text("mine")  # not the sweep's: kept
    (out / "point-009.mcap").write_bytes(b"?")  # not named by the old results: kept
    monkeypatch.setattr(sweep, "run_tasks", _points_then_ctrl_c(b"new", 1))
    args = ["--set", "body.mass_kg=1.7,1.75,1.8,1.85", "--out", str(out), "--force"]
    new = CliRunner().invoke(command, args)
    assert new.exit_code == 130, new.output
    assert (out / "point-000.mcap").read_bytes() == b"new"
    assert not (out / "point-001.mcap").exists()  # the old sweep's 2.0 kg, named as 1.75 kg
    assert (out / "notes.txt").read_text() == "mine" and (out / "point-009.mcap").exists()
    doc = json.loads((out / "results.json").read_text())
    assert [r["index"] for r in doc["rows"]] == [0] and doc["points"] == 4


@contextmanager
def _cluster_at(workers: int) -> Iterator[Session]:
    yield Session(None, workers)
