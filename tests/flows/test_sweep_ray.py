"""`airobots sweep` and `airobots check` on Ray, end to end, as a user runs them.

A 4-point mass sweep of a short mission (4.4 simulated s a point) on a local
cluster of 1 worker, and on a two-node cluster of 2 CPUs started here with
`ray start` (a head and a second node, both on 127.0.0.1) with one of its
worker processes killed mid-sweep: the same rows. Two Ray starts for the module
(a third, a local cluster of 2 workers, only repeated the cluster's 2-CPU run;
that `--workers` reaches the session is tests/flows/test_sweep_points.py's,
a local cluster of 2 CPUs is tests/test_golden_logs.py's `check --jobs 2`). Ctrl-C keeps
the finished points. The golden set re-flown on the cluster gives the
reports of the in-process check.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest

pytestmark = pytest.mark.slow

MISSION = """\
name = "sweep test"
cruise_speed_mps = 0.6
climb_speed_mps = 0.6
descent_speed_mps = 0.3
takeoff_altitude_m = 0.5
land = false

[[step]]
kind = "waypoint"
pos_ned_m = [0.3, 0.0, -0.7]
yaw_rad = 0.0
hold_s = 0.3
"""
MASSES = "body.mass_kg=1.8,2.0,2.2,2.4"
GOLDEN = Path(__file__).resolve().parents[1] / "golden"
RAY = str(Path(sys.executable).with_name("ray"))
TIMEOUT_S = 900  # a loaded 2-core machine starts Ray slowly


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    env.pop("RAY_ADDRESS", None)
    return env


def _cli(*args: str, timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "airobots_cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=_env(),
    )


def _rows(out: Path) -> list[dict[str, Any]]:
    doc = json.loads((out / "results.json").read_text())
    return list(doc["rows"])


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("mission") / "short.toml"
    path.write_text(MISSION, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def one_worker(mission: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "w1"
    result = _cli("sweep", "--mission", str(mission), "--set", MASSES, "--out", str(out),
                  "--workers", "1", "--max-error", "0.5")  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "on 1 CPU(s)" in result.stdout
    # Ray's own logs and usage notices of a local cluster stay out of the user's output
    for text in (result.stdout, result.stderr):
        assert "INFO" not in text and "usage" not in text.lower() and "WARNING" not in text
    return out


def test_one_local_worker_flies_every_point(one_worker: Path) -> None:
    rows = _rows(one_worker)
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    assert [r["body.mass_kg"] for r in rows] == [1.8, 2.0, 2.2, 2.4]
    for r in rows:
        assert r["error"] is None and r["mission_done"] and r["passed"] is True
        assert 0.0 < r["cross_track_max_m"] < 0.5 and r["waypoint_misses"] == 0
        # the log carries the station's timed reference: every row has the time-aligned error
        assert 0.0 < r["time_aligned_max_m"] < 0.5
        assert r["error_kind"] == "time-aligned" and r["error_m"] == r["time_aligned_max_m"]
        assert r["flight_time_s"] > 3.0
        log = one_worker / r["log"]
        assert log.stat().st_size > 10_000
    # the masses fly differently: the rows are not one flight copied
    assert len({r["cross_track_max_m"] for r in rows}) == 4
    assert (one_worker / "results.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    csv_lines = (one_worker / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("index,body.mass_kg,cross_track_max_m") and len(csv_lines) == 5


def test_a_point_log_is_a_log_compare_reads(one_worker: Path) -> None:
    result = _cli("compare", str(one_worker / "point-001.mcap"), "--json", timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    row = _rows(one_worker)[1]
    assert report["cross_track_max_m"] == row["cross_track_max_m"]
    assert report["timed_max_m"] == row["time_aligned_max_m"] and report["timed_samples"] > 300


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """A head and a second node started with `ray start --block`, ended by their pids."""

    def __init__(self) -> None:
        self.port = _free_port()
        # a short path: Ray's unix sockets live under it
        self.temp_dir = tempfile.mkdtemp(prefix="ar-ray-", dir="/tmp")
        self.nodes: list[subprocess.Popen[bytes]] = []
        self.logs: list[Path] = []

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def _start(self, *args: str) -> None:
        log = Path(self.temp_dir) / f"node{len(self.nodes)}.log"
        common = ["--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--block",
                  "--dashboard-agent-listen-port", str(_free_port())]  # fmt: skip
        with log.open("wb") as fh:
            self.nodes.append(
                subprocess.Popen([RAY, "start", *args, *common], stdout=fh, stderr=fh, env=_env())
            )
        self.logs.append(log)

    def start(self) -> None:
        head = ["--head", "--port", str(self.port), "--include-dashboard=false",
                "--temp-dir", self.temp_dir]  # fmt: skip
        if importlib.util.find_spec("grpc") is not None:
            # with grpc installed (ray[client]) the head also starts a Ray Client server, on
            # 10001 unless told: give it a free port. Plain `ray` (what we depend on) refuses
            # the flag, and starts no such server.
            head += ["--ray-client-server-port", str(_free_port())]
        self._start(*head)
        self._wait_started(0)
        self._start("--address", self.address)
        self._wait_started(1)
        self._wait_cpus(2)

    def _wait_started(self, node: int) -> None:
        """Until `ray start` says the node runs (its raylet registered with the GCS): a look
        at its log every 0.2 s, not a `ray status` process (seconds each on a loaded machine)."""
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            if b"Ray runtime started" in self.logs[node].read_bytes():
                return
            assert self.nodes[node].poll() is None, self.logs[node].read_text()
            time.sleep(0.2)
        pytest.fail(f"ray start of node {node} never said it started")

    def _wait_cpus(self, cpus: int) -> None:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            status = subprocess.run([RAY, "status", "--address", self.address],
                                    capture_output=True, text=True, env=_env())  # fmt: skip
            if f"/{cpus}.0 CPU" in status.stdout:
                return
            for node, log in zip(self.nodes, self.logs, strict=True):
                assert node.poll() is None, log.read_text()
            time.sleep(2)
        pytest.fail(f"the test cluster never reached {cpus} CPUs")

    def processes(self) -> list[psutil.Process]:
        """Every process the nodes started (raylets, GCS, workers)."""
        found = []
        for node in self.nodes:
            try:
                found += psutil.Process(node.pid).children(recursive=True)
            except psutil.NoSuchProcess:
                continue
        return found

    def stop(self) -> None:
        # `ray stop` would end every Ray node of this user on the machine: end ours by pid
        procs = self.processes()
        for node in reversed(self.nodes):
            if node.poll() is None:
                node.terminate()
        for node in self.nodes:
            try:
                node.wait(30)
            except subprocess.TimeoutExpired:
                node.kill()
        _, alive = psutil.wait_procs(procs, timeout=20)
        for p in alive:
            p.kill()
        shutil.rmtree(self.temp_dir, ignore_errors=True)


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    c = Cluster()
    try:
        c.start()
        yield c
    finally:
        c.stop()


def _kill_a_point_worker(cluster: Cluster, sweep: subprocess.Popen[str]) -> int | None:
    """SIGKILL the first worker process seen flying a point; its pid (None: none was seen)."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline and sweep.poll() is None:
        for p in cluster.processes():
            try:
                title = " ".join(p.cmdline())
            except psutil.Error:
                continue
            if "ray::_fly_or_error" in title:
                p.send_signal(signal.SIGKILL)
                return p.pid
        time.sleep(0.2)
    return None


def test_cluster_sweep_survives_a_killed_worker_and_equals_the_local_run(
    cluster: Cluster, one_worker: Path, mission: Path
) -> None:
    out = one_worker.parent / "cluster"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "airobots_cli", "sweep", "--mission", str(mission), "--set",
         MASSES, "--out", str(out), "--ray-address", cluster.address, "--max-error", "0.5"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
    )  # fmt: skip
    killed = _kill_a_point_worker(cluster, sweep)
    stdout, stderr = sweep.communicate(timeout=TIMEOUT_S)
    assert killed is not None, "no worker was seen flying a point"
    assert sweep.returncode == 0, stdout + stderr
    assert "on 2 CPU(s)" in stdout
    assert _rows(out) == _rows(one_worker)
    assert sorted(p.name for p in out.glob("point-*.mcap")) == [
        f"point-00{i}.mcap" for i in range(4)
    ]


def test_golden_set_on_the_cluster_equals_the_local_check(cluster: Cluster) -> None:
    logs = [str(GOLDEN / "hover.mcap"), str(GOLDEN / "waypoints.mcap")]
    local = _cli("check", *logs, "--json")
    remote = _cli("check", *logs, "--json", "--ray-address", cluster.address)
    assert local.returncode == 0 == remote.returncode, remote.stdout + remote.stderr

    def reports(text: str) -> list[dict[str, Any]]:
        found = json.loads(text)["reports"]
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in found]

    assert reports(remote.stdout) == reports(local.stdout)
    assert json.loads(remote.stdout)["jobs"] == 2


def test_ctrl_c_keeps_the_finished_points(cluster: Cluster, mission: Path, tmp_path: Path) -> None:
    # on the running cluster: Ctrl-C is the driver's (a local cluster would only add a start)
    out = tmp_path / "interrupted"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "airobots_cli", "sweep", "--mission", str(mission), "--set",
         "body.mass_kg=1.8:2.4:8", "--out", str(out), "--ray-address", cluster.address],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
    )  # fmt: skip
    deadline = time.monotonic() + TIMEOUT_S
    while not (out / "results.json").exists() and time.monotonic() < deadline:
        assert sweep.poll() is None, sweep.communicate()
        time.sleep(0.2)
    sweep.send_signal(signal.SIGINT)
    stdout, stderr = sweep.communicate(timeout=300)
    assert sweep.returncode == 130, stdout + stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    doc = json.loads((out / "results.json").read_text())
    assert doc["interrupted"] is True and doc["points"] == 8
    assert 1 <= doc["done"] < 8
    for row in doc["rows"]:
        assert row["error"] is None and (out / row["log"]).exists()
    assert (out / "results.png").exists()
