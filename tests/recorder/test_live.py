"""Live views beside the recording (airobots.log.live, recorder.live, viewers.live_rerun):
a Foxglove WebSocket client written from the protocol, a Rerun receiver saving what it got,
a stuck viewer that only costs dropped live messages, never recorded ones."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from airobots.codecs import PacketType
from airobots.log import schemas
from airobots.log.live import LiveBatch, LiveHub, LiveSink
from airobots.log.reader import open_log
from airobots.net import free_port_offset
from airobots.recorder.flight_recorder import LIVE_METADATA_NAME, FlightRecorder, RecorderConfig
from airobots.recorder.live import FoxgloveLive

sys.path.insert(0, str(Path(__file__).parent))
from fox_ws_client import FoxgloveClient
from rec_helpers import flight

BIN = Path(sys.executable).parent
AIROBOTS = str(BIN / "airobots")
LIVE = RecorderConfig(flush_types=frozenset({PacketType.POSE}))


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _topic_payloads(path: Path, topic: str) -> list[tuple[int, bytes]]:
    with open_log(path) as log:
        return [(m.log_time_ns, bytes(m.payload)) for m in log.raw_messages([topic])]


def test_foxglove_live_carries_the_log_topics_schemas_and_payloads(tmp_path: Path) -> None:
    fox = FoxgloveLive("127.0.0.1", 0)
    out = tmp_path / "live.mcap"
    rec = FlightRecorder(out, LIVE, live=LiveHub([fox]))
    data = flight(300, frames_every=10)
    for d in data[:60]:
        rec.record(*d)
    client = FoxgloveClient(f"ws://127.0.0.1:{fox.port}")
    try:
        pose = client.wait_for_topic("/vehicle/pose")
        assert pose["schemaName"] == "foxglove.PoseInFrame" and pose["encoding"] == "protobuf"
        assert (
            client.schema_bytes("/vehicle/pose") == schemas.schema_blob("foxglove.PoseInFrame").data
        )
        client.wait_for_topic("/raw/out/POSE")
        client.subscribe("/vehicle/pose")
        client.subscribe("/raw/out/POSE")
        client.read_for(0.3)
        for d in data[60:]:
            rec.record(*d)
        client.read_for(1.5)
        advertised = set(client.channels)
    finally:
        client.close()
        stats = rec.close()
    logged = dict(_topic_payloads(out, "/vehicle/pose"))
    got = client.received["/vehicle/pose"]
    assert len(got.payloads) >= 250
    for t, body in zip(got.log_ns, got.payloads, strict=True):
        assert logged[t] == body  # the very bytes of the MCAP, at its log time
        PoseInFrame.FromString(body)
    assert len(client.received["/raw/out/POSE"].payloads) == len(got.payloads)
    with open_log(out) as log:
        topics = {c.topic for c in log.channels.values()}
    # every recorded topic is advertised (camera frames live as CompressedImage)
    assert topics <= advertised
    assert client.channels["/camera/left/image"]["schemaName"] == "foxglove.CompressedImage"
    assert stats.as_dict()["live_dropped"] == {"foxglove": {}}


class _Stuck(LiveSink):
    """A viewer that never takes anything: its first batch blocks until released."""

    name = "stuck"

    def __init__(self) -> None:
        super().__init__(queue_batches=4)
        self.release = threading.Event()

    def send(self, batch: LiveBatch) -> None:
        self.release.wait(30)


def test_a_stuck_viewer_costs_dropped_live_messages_not_recorded_ones(tmp_path: Path) -> None:
    stuck = _Stuck()
    out = tmp_path / "stuck.mcap"
    ref = tmp_path / "ref.mcap"
    rec = FlightRecorder(out, LIVE, live=LiveHub([stuck]))
    plain = FlightRecorder(ref, LIVE)
    data = flight(400)
    started = time.perf_counter()
    for d in data:
        rec.record(*d)
        plain.record(*d)
    elapsed = time.perf_counter() - started
    stuck.release.set()
    stats = rec.close()
    plain.close()
    assert elapsed < 20  # never waited for the viewer (30 s per batch if it had)
    dropped = stats.live_dropped["stuck"]
    assert dropped["/vehicle/pose"] >= 390 and dropped["/raw/out/POSE"] >= 390
    # the recording is the truth: the same messages as without any live view
    for topic in ("/raw/out/POSE", "/vehicle/pose", "/raw/in/WRENCH"):
        assert [b for _, b in _topic_payloads(out, topic)] == [
            b for _, b in _topic_payloads(ref, topic)
        ]
    with open_log(out) as log:
        meta = log.metadata.get(LIVE_METADATA_NAME)
    assert meta is not None and int(meta["dropped.stuck./vehicle/pose"]) == dropped["/vehicle/pose"]


def test_a_port_in_use_is_one_error_line(tmp_path: Path) -> None:
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        res = subprocess.run(
            [
                AIROBOTS,
                "record",
                "-o",
                str(tmp_path / "x.mcap"),
                "--listen",
                str(_free_tcp_port()),
                "--duration",
                "0.1",
                "--live",
                "foxglove",
                "--foxglove-port",
                str(port),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert res.returncode == 1
    assert "Traceback" not in res.stderr
    assert f"cannot serve Foxglove on 127.0.0.1:{port}" in res.stderr
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize(
    ("flag", "value", "text"),
    [
        ("--foxglove-port", "70000", "70000"),
        ("--foxglove-host", "not a host", "expected an IP address"),
        ("--rerun-url", "http://x", "--rerun-url must be"),
    ],
)
def test_bad_live_options_are_one_line(tmp_path: Path, flag: str, value: str, text: str) -> None:
    live = "rerun" if flag == "--rerun-url" else "foxglove"
    res = subprocess.run(
        [
            *(AIROBOTS, "record", "-o", str(tmp_path / "x.mcap"), "--listen", "1"),
            *("--live", live, flag, value),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode != 0 and "Traceback" not in res.stderr
    assert text in res.stderr


def _wait_listening(port: int, timeout_s: float = 60.0) -> None:
    """Until something accepts TCP connections on 127.0.0.1:port (a viewer started with
    `rerun --port`: a fixed sleep was either too long, or too short on a loaded machine)."""
    deadline = time.monotonic() + timeout_s
    while True:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        assert time.monotonic() < deadline, f"nothing listens on {port}"
        time.sleep(0.1)


def _stop_group(proc: subprocess.Popen[bytes]) -> None:
    """End a process started with start_new_session and every child of it (the `rerun`
    wrapper script alone would leave the viewer binary running)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=10)


def _wait_line(proc: subprocess.Popen[str], needle: str) -> str:
    assert proc.stderr is not None
    while needle not in (line := proc.stderr.readline()):
        assert line, f"ended before printing {needle!r}"
    return line


@pytest.mark.slow
@pytest.mark.alone
def test_sim_live_foxglove_pose_at_100_hz_within_20_ms(tmp_path: Path) -> None:
    """`sim --record --live foxglove` flown by `gs --autopilot` in real time."""
    offset = free_port_offset()
    port = _free_tcp_port()
    out = tmp_path / "flight.mcap"
    sim = subprocess.Popen(
        [
            *(AIROBOTS, "sim", "--port-offset", str(offset), "--record", str(out)),
            *("--duration", "10", "--live", "foxglove", "--foxglove-port", str(port)),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    gs = None
    try:
        _wait_line(sim, "simulator real time on")
        gs = subprocess.Popen(
            [AIROBOTS, "gs", "--autopilot", "--port-offset", str(offset)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        client.wait_for_topic("/vehicle/pose")
        client.subscribe("/vehicle/pose")
        client.read_for(2.0)  # settle while the ground station starts
        first = len(client.received["/vehicle/pose"].log_ns)
        client.read_for(4.0)
        client.close()
    finally:
        if gs is not None:
            gs.terminate()
            gs.communicate(timeout=30)
        sim.terminate()  # ends as at its --duration (an upper bound): log closed, counts said
        _, err = sim.communicate(timeout=60)
    got = client.received["/vehicle/pose"]
    print(f"live pose messages {len(got.log_ns)}, {first} in the first 2 s")
    rate_hz = (len(got.log_ns) - first) / 4.0
    assert 85 <= rate_hz <= 115, rate_hz
    latency_ms = (np.array(got.recv_ns[first:]) - np.array(got.log_ns[first:])) / 1e6
    p99 = float(np.percentile(latency_ms, 99))
    print(
        f"live pose {rate_hz:.1f} Hz, latency p50 {np.median(latency_ms):.2f} ms p99 {p99:.2f} ms"
    )
    # the 20 ms goal is the median here; p99 is measured by `bench/recorder.py --live` (a
    # timed tail on a shared 2-core machine says more about its load than about the sink),
    # so the test only catches a sink that batches or stalls
    assert float(np.median(latency_ms)) < 20, np.median(latency_ms)
    assert p99 < 250, p99
    for body in got.payloads:
        msg = PoseInFrame.FromString(body)
        assert msg.frame_id == "world"
    assert "Traceback" not in err
    assert "live foxglove: 0 messages dropped" in err
    logged = dict(_topic_payloads(out, "/vehicle/pose"))
    assert all(logged[t] == b for t, b in zip(got.log_ns, got.payloads, strict=True))


def _rrd_print(rrd: Path, home: Path) -> list[str]:
    env = dict(os.environ, HOME=str(home))
    res = subprocess.run(
        [str(BIN / "rerun"), "rrd", "print", str(rrd)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    return res.stdout.splitlines()


@pytest.mark.slow
def test_sim_live_rerun_saves_pose_plots_and_frames(tmp_path: Path) -> None:
    """`rerun --port P --save live.rrd` receives the live flight, cameras on."""
    offset = free_port_offset()
    port = _free_tcp_port()
    rrd = tmp_path / "live.rrd"
    env = dict(os.environ, HOME=str(tmp_path))
    viewer = subprocess.Popen(
        [str(BIN / "rerun"), "--port", str(port), "--save", str(rrd)],
        start_new_session=True,  # the `rerun` script runs the viewer binary as a child
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    gs = None
    try:
        _wait_listening(port)
        sim = subprocess.Popen(
            [
                *(AIROBOTS, "sim", "--port-offset", str(offset), "--duration", "8", "--cameras"),
                *("--live", "rerun", "--rerun-url", f"rerun+http://127.0.0.1:{port}/proxy"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        _wait_line(sim, "simulator real time on")
        gs = subprocess.Popen(
            [AIROBOTS, "gs", "--autopilot", "--port-offset", str(offset)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        _, err = sim.communicate(timeout=120)
    finally:
        if gs is not None:
            gs.terminate()
            gs.communicate(timeout=30)
        time.sleep(1.0)
        _stop_group(viewer)
    assert sim.returncode == 0, err
    assert "Traceback" not in err and "live rerun stopped" not in err
    lines = _rrd_print(rrd, tmp_path)

    def columns(entity: str) -> str:
        return " ".join(ln for ln in lines if f" - {entity} - " in ln or f" {entity} " in ln)

    text = "\n".join(lines)
    assert "/world/vehicle" in text and "Transform3D" in columns("/world/vehicle"), text[:3000]
    assert "Scalars" in columns("/plots/pose/position")
    assert "Scalars" in columns("/plots/mstate/force")
    assert "EncodedImage" in columns("/camera/left")


@pytest.mark.slow
def test_demo_live_rerun_counts_what_the_viewer_could_not_take(tmp_path: Path) -> None:
    """`demo --live rerun` flies at lockstep speed: the viewer gets what it can take, the log
    is the same as without it, and the drops are in the summary."""
    port = _free_tcp_port()
    rrd = tmp_path / "live.rrd"
    viewer = subprocess.Popen(
        [str(BIN / "rerun"), "--port", str(port), "--save", str(rrd)],
        start_new_session=True,  # the `rerun` script runs the viewer binary as a child
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=dict(os.environ, HOME=str(tmp_path)),
    )
    try:
        _wait_listening(port)
        res = subprocess.run(
            [
                *(AIROBOTS, "demo", "--out", str(tmp_path / "demo"), "--no-replay"),
                *("--live", "rerun", "--rerun-url", f"rerun+http://127.0.0.1:{port}/proxy"),
            ],
            capture_output=True,
            text=True,
            timeout=600,
        )
    finally:
        time.sleep(1.0)
        _stop_group(viewer)
    assert res.returncode == 0, res.stderr
    assert "note: live rerun:" in res.stdout and "messages dropped" in res.stdout
    assert "4/4" in res.stdout  # the mission itself is unchanged
    lines = _rrd_print(rrd, tmp_path)
    assert any(" - /world/vehicle - " in ln and "Transform3D" in ln for ln in lines)
    with open_log(tmp_path / "demo" / "flight.mcap") as log:
        assert log.channels["/raw/out/POSE"].message_count > 1000


@pytest.mark.slow
@pytest.mark.alone
def test_sim_live_without_record_writes_no_log(tmp_path: Path) -> None:
    """`sim --live foxglove` alone: the viewer gets the poses, no file is left anywhere."""
    port = _free_tcp_port()
    sim = subprocess.Popen(
        [
            # 8 s of real time: the client's connect and subscribe may take seconds under load
            *(AIROBOTS, "sim", "--port-offset", str(free_port_offset()), "--duration", "8"),
            *("--live", "foxglove", "--foxglove-port", str(port)),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        _wait_line(sim, "simulator real time on")
        client = FoxgloveClient(f"ws://127.0.0.1:{port}")
        client.wait_for_topic("/vehicle/pose")
        client.subscribe("/vehicle/pose")
        # 100 poses, read for as long as they take to come within the sim's 8 s (a pytest
        # run in four read 1.5 s after subscribing and got none, on a loaded machine)
        deadline = time.monotonic() + 6.0
        while len(client.received["/vehicle/pose"].payloads) < 100:
            assert time.monotonic() < deadline, len(client.received["/vehicle/pose"].payloads)
            client.read_for(0.5)
        client.close()
    finally:
        sim.terminate()  # ends as at its --duration (an upper bound)
        _, err = sim.communicate(timeout=60)
    assert sim.returncode == 0, err
    assert len(client.received["/vehicle/pose"].payloads) >= 100
    assert "live foxglove: 0 messages dropped" in err
    assert list(tmp_path.iterdir()) == []


def test_rerun_live_without_a_viewer_says_so_and_counts_every_message_dropped() -> None:
    """No viewer at --rerun-url: one reason, nothing handed to the SDK (which would buffer
    and drop it uncounted), every message counted dropped, close() quick and quiet."""
    from airobots.viewers.live_rerun import RerunLive

    port = _free_tcp_port()  # bound and released: nothing listens there
    sink = RerunLive(f"rerun+http://127.0.0.1:{port}/proxy")
    assert sink.error is not None and "no Rerun viewer" in sink.error
    hub = LiveHub([sink])
    hub.start()
    batch = LiveBatch(messages=[("/vehicle/pose", "foxglove.PoseInFrame", 1, b"")])
    for _ in range(3):
        hub.offer(batch)
    started = time.monotonic()
    hub.close()
    assert time.monotonic() - started < 5
    assert sink.dropped == {"/vehicle/pose": 3} and sink.sent == 0
