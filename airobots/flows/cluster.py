"""Ray as the one engine for work spread over processes: sweeps and golden-set checks.

`ray_session` starts a local Ray cluster of N worker processes (no
dashboard, no usage report, Ray's own logging kept at ERROR and the
workers' output not forwarded), or joins an existing cluster by address
(`--ray-address`, else `RAY_ADDRESS`). `run_tasks` submits one task per item
(each one CPU: one PyBullet client per worker process), retries a task whose
worker died, hands each result to the caller as it arrives (so results are
saved as they come), shows a tqdm bar with the items done and the ETA (on a terminal), and
on Ctrl-C cancels what is left and returns what is done.

Workers import `airobots` themselves: on a cluster it must be installed (the
same version) on every node; `docs/sweeps.md` says how.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, TypeVar

from airobots.errors import ClusterError

T = TypeVar("T")
R = TypeVar("R")
MAX_RETRIES = 3  # a point whose worker process dies (killed, out of memory) runs again


@dataclass(frozen=True)
class Session:
    """The Ray cluster in use: where, and how many CPUs it offers (the parallelism)."""

    address: str | None  # None: the local cluster started for this run
    cpus: int


@dataclass
class TaskRun:
    """What `run_tasks` did: failures by item index (after the retries), Ctrl-C or not."""

    done: int = 0
    failures: dict[int, str] = field(default_factory=dict)
    interrupted: bool = False


def _quiet_ray() -> None:
    """Ray's usage report off and its loggers at ERROR, before it is imported."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    # the "accelerator env var override" notice of Ray 2.4x+ on every ray.init
    os.environ.setdefault("RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO", "0")
    for name in ("ray", "ray._private", "ray.worker"):
        logging.getLogger(name).setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", module=r"ray(\..*)?")


CONNECT_TIMEOUT_S = 10.0  # ray.init waits minutes on an address where nothing listens


def _probe(address: str) -> None:
    """ClusterError unless something accepts TCP at a 'HOST:PORT' address (others: Ray's)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # 'auto', 'ray://...': left to Ray
    try:
        with socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT_S):
            pass
    except OSError as err:
        raise ClusterError(
            f"no Ray cluster at {address}: {err.strerror or err} (is `ray start --head` running?)"
        ) from err


@contextmanager
def ray_session(workers: int = 1, address: str | None = None) -> Iterator[Session]:
    """A Ray cluster for the duration of the block: `address` (or `RAY_ADDRESS`) joins an
    existing one; otherwise a local cluster of `workers` processes starts and stops here."""
    _quiet_ray()
    import ray

    target = address or os.environ.get("RAY_ADDRESS") or None
    if workers < 1:
        raise ClusterError(f"the number of workers must be >= 1, got {workers}")
    common: dict[str, Any] = {
        "log_to_driver": False,
        "logging_level": logging.ERROR,
        "include_dashboard": False,
        "configure_logging": True,
    }
    if target is not None:
        _probe(target)
    try:
        if target is not None:
            ray.init(address=target, **common)
        else:
            ray.init(address="local", num_cpus=workers, **common)
    except Exception as err:
        # Ray raises a bare Exception when its node does not come up in 30 s (fixed in Ray; a
        # heavily loaded machine): one line, not a traceback
        where = f"the Ray cluster at {target}" if target else "a local Ray cluster"
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ClusterError(f"cannot start or join {where}: {first}") from err
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < 1:
            raise ClusterError(f"the Ray cluster at {target} offers no CPU to run on")
        yield Session(target, cpus)
    finally:
        ray.shutdown()


def run_tasks(
    fn: Callable[[T], R],
    items: Sequence[T],
    on_result: Callable[[int, R], None],
    *,
    order: Sequence[int] | None = None,
    label: str = "points",
    progress: bool = True,
) -> TaskRun:
    """Run `fn(item)` as one Ray task per item (inside `ray_session`), calling
    `on_result(index, result)` on the driver as each finishes; `order` is the order to
    submit in (default: as given). A task whose worker dies is retried MAX_RETRIES times;
    one that still fails, or raises, is recorded in `failures`. Ctrl-C cancels the rest."""
    import ray
    from ray.exceptions import RayError
    from tqdm import tqdm

    remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(fn)
    run = TaskRun()
    refs: dict[Any, int] = {}
    pending: list[Any] = []
    bar = tqdm(
        total=len(items), unit=label[:-1] if label.endswith("s") else label, desc=label,
        file=sys.stderr, disable=not progress or not _is_terminal(sys.stderr), dynamic_ncols=True,
    )  # fmt: skip
    try:
        for i in order if order is not None else range(len(items)):
            ref = remote.remote(items[i])
            refs[ref] = i
            pending.append(ref)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                index = refs[ref]
                try:
                    result = ray.get(ref)
                except RayError as err:
                    run.failures[index] = _task_error(err)
                else:
                    on_result(index, result)
                run.done += 1
                bar.update(1)
    except KeyboardInterrupt:
        run.interrupted = True
        for ref in pending:
            ray.cancel(ref, force=True)
    finally:
        bar.close()
    return run


def _is_terminal(stream: Any) -> bool:
    """Whether `stream` is a terminal: a bar in a pipe or a CI log is only noise."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _task_error(err: Exception) -> str:
    """One line for a task that failed: its own exception's message when it raised one."""
    cause = getattr(err, "cause", None)
    if cause is not None and str(cause):
        return f"{type(cause).__name__}: {str(cause).splitlines()[0]}"
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__
