"""Shared fixtures: the repository paths and the real logs in ../shared/data; and the two
rules that let pytest-xdist's two workers (`-n 2` in pyproject.toml) share the machine.

- A test marked `alone` (it asserts on wall-clock rates, latencies or pacing) runs with
  no test beside it: the other worker waits at its next test until it is done. Every other
  test holds a shared lock, an `alone` one the exclusive lock (`_turn`).
- A session fixture that flies something (`demo_flight`) is built once per run, by the
  first worker that asks; the other one waits for it and reads the same folder
  (`once_per_run`).

Outside xdist (`-n 0`, `-p no:xdist`) both are plain: no locks, a fixture per session.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "tests" / "golden"


def _shared_data() -> Path:
    for candidate in (REPO.parent / "shared" / "data", Path("/work/shared/data")):
        if candidate.is_dir():
            return candidate
    return REPO.parent / "shared" / "data"


SHARED_DATA = _shared_data()


def _run_dir(factory: pytest.TempPathFactory) -> Path | None:
    """The folder all xdist workers of this run share (the controller's basetemp, the
    parent of each worker's own), or None when this process is not an xdist worker."""
    if "PYTEST_XDIST_WORKER" not in os.environ:
        return None
    return factory.getbasetemp().parent


@contextlib.contextmanager
def _turn(config: pytest.Config, alone: bool) -> Iterator[None]:
    """Hold the run's test lock for one test: shared, or exclusive when `alone`.

    A readers-writer lock on flock(2) with a turnstile, so that an `alone` test waiting
    for the exclusive lock is not starved by the other worker's stream of shared ones:
    whoever wants the test lock first passes the turnstile, which an `alone` test keeps
    until it has the lock. The kernel drops both locks if a worker dies.
    """
    shared = _run_dir(config._tmp_path_factory)  # type: ignore[attr-defined]
    if shared is None:
        yield
        return
    with open(shared / "turnstile.lock", "a") as gate, open(shared / "tests.lock", "a") as lock:
        fcntl.flock(gate, fcntl.LOCK_EX)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        finally:
            fcntl.flock(gate, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> object:
    # set-up, call and tear-down: a fixture's processes are gone before an `alone` test runs
    with _turn(item.config, alone=item.get_closest_marker("alone") is not None):
        return (yield)


def once_per_run(
    tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], None]
) -> Path:
    """A folder `name` filled by `build(folder)` once for the whole run, for session
    fixtures that many tests read (never write). Under xdist the first worker to ask
    builds it while the other waits on a lock; a build that raised is tried again by the
    next one to ask (and fails that test in turn)."""
    shared = _run_dir(tmp_path_factory)
    if shared is None:
        out = tmp_path_factory.mktemp(name)
        build(out)
        return out
    out, done = shared / name, shared / f"{name}.built"
    with open(shared / f"{name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not done.exists():
                shutil.rmtree(out, ignore_errors=True)
                out.mkdir()
                build(out)
                done.touch()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return out


@pytest.fixture
def golden_dir() -> Path:
    return GOLDEN


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"the real logs in {SHARED_DATA} are missing")
    return SHARED_DATA


@pytest.fixture(scope="session")
def demo_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`airobots demo`'s output folder (flight.mcap, flight.rrd, summary.json), flown once for
    every test that reads it (read only: a test writes its own files under its tmp_path)."""
    from airobots.flows.demo import fly_demo

    return once_per_run(
        tmp_path_factory,
        "demo",
        lambda out: fly_demo(out, "wrench", "eeforce", realtime=False, gui=False),
    )
