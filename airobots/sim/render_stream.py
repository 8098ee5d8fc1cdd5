"""Cameras on the image channel: render at 10-20 Hz, send IMAGE fragments, never delay the loop.

`CameraStreamer` is a step listener of the `Simulator` (and a button
listener: 65 front, 68 ambient). At every control step on which a camera is
due (every 5th period at 20 Hz, every 10th at 10 Hz) it renders the frame of
that step's state and sends it as IMAGE fragments (PROTOCOL.md) to the
operator console's port 9040 (+ offset), timestamp = simulation time in
1e-4 s ticks, FrameSeq counted per camera.

Where the rendering runs (`render_in`):

- `inline`: in the simulator's own client, in the step, with TinyRenderer.
  Deterministic and simple; the step takes as long as the render (~20 ms for
  a 320x240 frame of the default scene on this machine), so this is the
  lockstep default.
- `process`: in worker processes, one per camera, each with a mirror
  PyBullet client holding the same scene and vehicle, on SCHED_BATCH so that
  waking one never preempts the loop (the operator's view also niced below
  the stereo pair's).
  The step only sends the vehicle's pose and joint positions down a pipe
  (a fraction of a millisecond) and returns; a worker holds at most
  `max_pending` requests (2: one rendering, one waiting, so that it never
  idles between the 10 ms steps at which its acknowledgements are read);
  beyond that a frame is skipped and counted, and a stereo pair is skipped
  whole. The real-time default. With
  `lockstep=True` the step waits for its frames, which keeps lockstep
  output in order.

The renderer of the worker clients comes from `render_backend`; the chosen
one is logged in one line.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import socket
import statistics
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from airobots.clock import wall_time_ns
from airobots.codecs import DEFAULT_HOST, DEFAULT_PORTS, fragment_frame, ticks_from_ns
from airobots.codecs.images import CAMERA_NAMES
from airobots.errors import SimError
from airobots.models.scene import Scene
from airobots.models.vehicle import VehicleParams
from airobots.net import send_socket
from airobots.sim.buttons import SimButtons
from airobots.sim.cameras import STEREO, CameraFrame, CameraId, CameraRig
from airobots.sim.quiet_bullet import quiet_client
from airobots.sim.render_backend import TINY, resolve_renderer, select_backend

Log = Callable[[str], None]
TappedDatagram = tuple[str, bytes, tuple[str, int], tuple[str, int], int]
FrameTap = Callable[[str, bytes, tuple[str, int], tuple[str, int], int], None]
RENDER_IN = ("auto", "inline", "process")
# one process per camera: the pair renders in parallel, and the operator's big view never
# holds a stereo frame back
WORKER_GROUPS: tuple[tuple[CameraId, ...], ...] = (
    (CameraId.LEFT,),
    (CameraId.RIGHT,),
    (CameraId.OPERATOR,),
)
READY_TIMEOUT_S = 60.0
RENDER_HISTORY = 2000  # render times kept per camera for the statistics


class FrameSender:
    """Cuts frames into IMAGE fragments and sends them to one UDP destination; seq per camera."""

    def __init__(self, host: str, port: int, tap: FrameTap | None = None) -> None:
        try:
            self.dst = (socket.gethostbyname(host), port)
        except OSError as err:
            raise SimError(f"cannot resolve the image host {host!r}: {err}") from err
        self.sock = send_socket(host)
        # a recorder sees every fragment sent, like the simulator's packet tap
        self.tap = tap
        self._src: tuple[str, int] | None = None
        self._seq: Counter[int] = Counter()
        self.frames_sent: Counter[int] = Counter()
        self.send_errors = 0

    def send(self, frame: CameraFrame) -> int:
        """Send one frame; returns its FrameSeq. A missing receiver is counted, not raised."""
        cam = int(frame.camera)
        seq = self._seq[cam]
        self._seq[cam] += 1
        data = np.ascontiguousarray(frame.rgba).tobytes()
        stamp = ticks_from_ns(frame.time_ns, 32)
        for fragment in fragment_frame(cam, seq, frame.width_px, frame.height_px, data, stamp):
            datagram = fragment.pack()
            try:
                self.sock.sendto(datagram, self.dst)
            except OSError:  # as the simulator's own sends: counted, never fatal
                self.send_errors += 1
                continue
            if self.tap is not None:
                if self._src is None:  # bound by the first send
                    self._src = self.sock.getsockname()[:2]
                self.tap("out", datagram, self._src, self.dst, wall_time_ns())
        self.frames_sent[cam] += 1
        return seq

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


@dataclass(frozen=True, slots=True)
class RenderRequest:
    """What a worker needs to draw one step: the vehicle's state in the simulator's client."""

    time_ns: int
    base_pos_nwu_m: tuple[float, float, float]
    base_quat_xyzw: tuple[float, float, float, float]
    joint_positions: tuple[float, ...]  # every joint of the vehicle body, by index
    cameras: tuple[int, ...]
    operator_mode: str


@dataclass(frozen=True, slots=True)
class WorkerConfig:
    """Everything a render worker builds its mirror world from (pickled to a spawned process)."""

    vehicle: VehicleParams
    scene: Scene
    with_manipulator: bool
    renderer: str
    host: str
    port: int
    nice: int
    batch: bool = True
    record: bool = False  # hand every datagram back with the acknowledgement, for a recorder


def _mirror_world(config: WorkerConfig) -> tuple[BulletClient, int, Any]:
    """A DIRECT client with the scene and a fixed copy of the vehicle; (client, body, files)."""
    from airobots.sim.body import BodyFiles, EeGeometry, load_body
    from airobots.sim.world import build_scene

    client = quiet_client(pb.DIRECT)
    backend = select_backend(client._client, config.renderer)
    build_scene(client, config.scene)
    v = config.vehicle
    files = BodyFiles(v, EeGeometry.from_params(v), config.with_manipulator)
    body = load_body(client, files, v, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), True)
    return client, body, (files, backend)


def worker_main(conn: Connection, config: WorkerConfig) -> None:
    """Render worker: mirror the vehicle's state of each request, render, send, acknowledge."""
    # SCHED_BATCH: a worker woken by a request never preempts the simulator that sent it
    # (with the normal policy the sender lost the CPU until the next tick, ~4 ms, on 2 cores)
    if config.batch:
        with contextlib.suppress(OSError, AttributeError):
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    if config.nice:
        with contextlib.suppress(OSError):  # not allowed: run at the same priority
            os.nice(config.nice)
    files = None
    try:
        client, body, (files, backend) = _mirror_world(config)
        rig = CameraRig(config.vehicle.cameras, backend.flag)
        kept: list[TappedDatagram] = []
        sender = FrameSender(
            config.host, config.port, (lambda *d: kept.append(d)) if config.record else None
        )
        n_joints = client.getNumJoints(body)
        conn.send(("ready", backend.detail))
        while True:
            try:
                req = conn.recv()
            except EOFError:
                break
            if req is None:
                break
            client.resetBasePositionAndOrientation(body, req.base_pos_nwu_m, req.base_quat_xyzw)
            for j, q in zip(range(n_joints), req.joint_positions, strict=False):
                client.resetJointState(body, j, q)
            rig.set_operator_mode(req.operator_mode)
            done = []
            for frame in rig.render(client._client, body, req.time_ns, req.cameras):
                sender.send(frame)
                done.append((int(frame.camera), frame.render_ns, frame.render_cpu_ns))
            conn.send(("done", (done, kept[:])))
            kept.clear()
        sender.close()
    except Exception as err:  # reported to the simulator, which logs it and goes on
        with contextlib.suppress(OSError):
            conn.send(("error", f"{type(err).__name__}: {err}"))
    finally:
        if files is not None:
            files.close()


class _Worker:
    """The simulator's handle on one render worker process."""

    def __init__(self, ctx: Any, config: WorkerConfig, cameras: tuple[CameraId, ...]) -> None:
        self.cameras = cameras
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=worker_main, args=(child, config), name="airobots-render", daemon=True
        )
        self.process.start()
        child.close()
        self.pending = 0
        self.alive = True
        self.detail = ""
        self.error = ""
        self.tap: FrameTap | None = None

    def wait_ready(self, timeout_s: float) -> None:
        if not self.conn.poll(timeout_s):
            raise SimError(f"the render worker did not start within {timeout_s:g} s")
        kind, payload = self.conn.recv()
        if kind != "ready":
            raise SimError(f"the render worker failed to start: {payload}")
        self.detail = payload

    def take_acks(self, block: bool, on_done: Callable[[list[tuple[int, int, int]]], None]) -> None:
        """Collect acknowledgements; with `block`, wait until none is pending."""
        try:
            while self.pending and (self.conn.poll(None if block else 0)):
                kind, payload = self.conn.recv()
                if kind == "error":
                    self.alive, self.error = False, payload
                    return
                self.pending -= 1
                acks, datagrams = payload
                on_done(acks)
                if self.tap is not None:
                    for datagram in datagrams:
                        self.tap(*datagram)
        except (EOFError, OSError):
            self.alive, self.error = False, "the render worker exited"

    def send(self, req: RenderRequest) -> None:
        try:
            self.conn.send(req)
            self.pending += 1
        except (BrokenPipeError, OSError):
            self.alive, self.error = False, "the render worker exited"

    def close(self) -> None:
        if self.alive:
            with contextlib.suppress(OSError):
                self.conn.send(None)
        self.process.join(5.0)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(5.0)
        self.conn.close()


@dataclass(frozen=True, slots=True)
class CameraStreamOptions:
    """Where frames go and how they are rendered."""

    host: str = DEFAULT_HOST  # the operator console (ground-station host)
    port: int = DEFAULT_PORTS.image
    renderer: str = "auto"  # auto | tiny | egl (process mode; inline is always TinyRenderer)
    render_in: str = "auto"  # auto | inline | process; auto: inline in lockstep, else process
    lockstep: bool = False  # process mode: wait for each step's frames
    max_pending: int = 2  # requests a worker may hold (one rendering, one queued) before skipping
    nice: int = 0  # stereo workers' nice increment (SCHED_BATCH already yields); operator +5
    batch: bool = True  # workers on SCHED_BATCH: never preempt the simulator when woken
    # which IMAGE cameras to stream: 0 left, 1 right, 2 operator
    cameras: tuple[int, ...] = (0, 1, 2)
    # a recorder's packet tap (direction, data, src, dst, time_ns): sees every fragment
    tap: FrameTap | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.render_in not in RENDER_IN:
            raise SimError(
                f"render_in must be one of {', '.join(RENDER_IN)}, got {self.render_in!r}"
            )
        if self.max_pending < 1:
            raise SimError(f"max_pending must be >= 1, got {self.max_pending}")
        if not set(self.cameras) <= {int(c) for c in CameraId}:
            raise SimError(f"cameras are 0 left, 1 right, 2 operator; got {self.cameras}")

    @property
    def mode(self) -> str:
        """inline or process, `auto` resolved."""
        if self.render_in != "auto":
            return self.render_in
        return "inline" if self.lockstep else "process"


@dataclass(frozen=True, slots=True)
class CameraStreamStats:
    """Frames per camera: sent, skipped (worker busy), render time median / p99 in ms."""

    renderer: str
    render_in: str
    frames: dict[str, int]
    skipped: dict[str, int]
    render_ms_median: dict[str, float]
    render_ms_p99: dict[str, float]
    render_cpu_ms_median: dict[str, float]
    errors: tuple[str, ...] = ()
    step_hook_ms_p99: float = 0.0  # what the cameras add to a control step that has frames due
    step_hook_ms_max: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict."""
        return {
            "renderer": self.renderer,
            "render_in": self.render_in,
            "frames": self.frames,
            "skipped": self.skipped,
            "render_ms_median": self.render_ms_median,
            "render_ms_p99": self.render_ms_p99,
            "render_cpu_ms_median": self.render_cpu_ms_median,
            "errors": list(self.errors),
            "step_hook_ms_p99": self.step_hook_ms_p99,
            "step_hook_ms_max": self.step_hook_ms_max,
        }

    def lines(self) -> list[str]:
        """One summary line per camera."""
        out = []
        for name in self.frames:
            out.append(
                f"camera {name}: {self.frames[name]} frames, {self.skipped.get(name, 0)} skipped, "
                f"render {self.render_ms_median.get(name, 0.0):.1f} ms median "
                f"({self.render_cpu_ms_median.get(name, 0.0):.1f} ms CPU), "
                f"{self.render_ms_p99.get(name, 0.0):.1f} ms p99"
            )
        return out


def _p99(values: Sequence[int]) -> float:
    return float(np.percentile(np.asarray(values), 99)) if values else 0.0


@dataclass
class _Counts:
    frames: Counter[int] = field(default_factory=Counter)
    skipped: Counter[int] = field(default_factory=Counter)
    render_ns: dict[int, deque[int]] = field(default_factory=dict)
    render_cpu_ns: dict[int, deque[int]] = field(default_factory=dict)
    hook_ns: deque[int] = field(default_factory=lambda: deque(maxlen=RENDER_HISTORY))

    def done(self, acks: list[tuple[int, int, int]]) -> None:
        for cam, ns, cpu_ns in acks:
            self.frames[cam] += 1
            self.render_ns.setdefault(cam, deque(maxlen=RENDER_HISTORY)).append(ns)
            self.render_cpu_ns.setdefault(cam, deque(maxlen=RENDER_HISTORY)).append(cpu_ns)


class CameraStreamer:
    """Renders the vehicle's cameras at their rates and streams them; a `Simulator` step listener.

    `attach(buttons)` hooks it into the simulator's steps and the buttons'
    press edges (the operator view switch); `close()`
    stops the workers. Usable as a context manager.
    """

    def __init__(
        self,
        sim: Any,
        options: CameraStreamOptions | None = None,
        log: Log | None = None,
    ) -> None:
        self.sim = sim
        self.buttons: SimButtons | None = None
        self.options = o = options or CameraStreamOptions()
        self._log = log or (lambda line: None)
        self.rig = CameraRig(sim.vehicle.cameras, period_ns=sim.options.period_ns)
        self._counts = _Counts()
        self._workers: list[_Worker] = []
        self._sender: FrameSender | None = None
        self._errors: list[str] = []
        self.render_in = o.mode
        self._enabled = frozenset(CameraId(c) for c in o.cameras)
        if self.render_in == "inline":
            if o.renderer == "egl":
                raise SimError("inline rendering uses TinyRenderer; EGL needs render_in='process'")
            self.renderer_detail = TINY.detail
            self._sender = FrameSender(o.host, o.port, o.tap)
        else:
            self._start_workers()
        c = sim.vehicle.cameras
        views = []
        if set(STEREO) & self._enabled:
            s = c.stereo
            views.append(f"stereo {s.width_px}x{s.height_px} at {s.rate_hz} Hz")
        if CameraId.OPERATOR in self._enabled:
            op = c.operator
            mode = self.rig.operator_mode
            views.append(f"operator {op.width_px}x{op.height_px} at {op.rate_hz} Hz ({mode})")
        self._log(
            f"cameras: {self.renderer_detail}; {', '.join(views) or 'none'}; "
            f"rendering {self.render_in}; IMAGE to {o.host}:{o.port}"
        )

    def _start_workers(self) -> None:
        o = self.options
        # decided once here: every worker would otherwise probe EGL on its own
        renderer, self.renderer_detail = resolve_renderer(o.renderer)
        config = WorkerConfig(
            vehicle=self.sim.vehicle,
            scene=self.sim.scene,
            with_manipulator=bool(getattr(self.sim, "has_manipulator", True)),
            renderer=renderer,
            host=o.host,
            port=o.port,
            nice=o.nice,
            batch=o.batch,
            record=o.tap is not None,
        )
        ctx = mp.get_context("spawn")  # a fresh interpreter: no forked PyBullet state
        groups = [g for g in WORKER_GROUPS if set(g) & self._enabled]
        # the stereo pair feeds vision algorithms: it wins the CPU over the operator's view
        self._workers = [
            _Worker(ctx, replace(config, nice=o.nice + (5 if CameraId.OPERATOR in g else 0)), g)
            for g in groups
        ]
        for w in self._workers:
            w.tap = o.tap
        try:
            for w in self._workers:
                w.wait_ready(READY_TIMEOUT_S)
        except SimError:
            self.close()
            raise

    # -- hooks -------------------------------------------------------------

    def attach(self, buttons: SimButtons | None = None) -> CameraStreamer:
        """Register as the simulator's step listener and `buttons`' listener; returns self."""
        self.sim.listeners.append(self)
        if buttons is not None:
            buttons.listeners.append(self.rig.on_button)
        self.buttons = buttons
        return self

    def __call__(self, time_ns: int, sim: Any) -> None:
        """Step listener: render and send the cameras due on this step."""
        t0 = time.perf_counter_ns()
        due = tuple(c for c in self.rig.due(sim.steps) if c in self._enabled)
        if self.render_in == "inline":
            if due:
                self._render_inline(time_ns, due)
        else:
            for w in self._workers:
                w.take_acks(False, self._counts.done)
            if due:
                self._request(time_ns, due)
        if due:
            self._counts.hook_ns.append(time.perf_counter_ns() - t0)

    def _render_inline(self, time_ns: int, due: tuple[CameraId, ...]) -> None:
        assert self._sender is not None
        client_id = self.sim.client._client
        for frame in self.rig.render(client_id, self.sim.body_id, time_ns, due):
            self._sender.send(frame)
            self._counts.done([(int(frame.camera), frame.render_ns, frame.render_cpu_ns)])

    def _request(self, time_ns: int, due: tuple[CameraId, ...]) -> None:
        c = self.sim.client
        body = self.sim.body_id
        pos, quat = c.getBasePositionAndOrientation(body)
        n = c.getNumJoints(body)
        joints = tuple(s[0] for s in c.getJointStates(body, range(n))) if n else ()
        targets = [
            (w, cams)
            for w in self._workers
            if w.alive and (cams := tuple(int(cam) for cam in due if cam in w.cameras))
        ]
        limit = self.options.max_pending
        busy = {int(cam) for w, _ in targets if w.pending >= limit for cam in w.cameras}
        if busy & {int(cam) for cam in STEREO}:
            busy |= {int(cam) for cam in STEREO}  # a stereo pair goes out whole or not at all
        sent = []
        for w, cams in targets:
            if busy & set(cams):
                for cam in cams:
                    self._counts.skipped[cam] += 1
                continue
            w.send(RenderRequest(time_ns, pos, quat, joints, cams, self.rig.operator_mode))
            sent.append(w)
        for w in sent:
            if self.options.lockstep:
                w.take_acks(True, self._counts.done)
            if not w.alive:
                self._errors.append(w.error)
                self._log(f"cameras: {w.error}; its cameras are off")

    # -- results -----------------------------------------------------------

    def flush(self, timeout_s: float = 5.0) -> None:
        """Wait (up to `timeout_s`) until every requested frame is sent."""
        end = time.monotonic() + timeout_s
        for w in self._workers:
            while w.alive and w.pending and time.monotonic() < end:
                if w.conn.poll(0.05):
                    w.take_acks(False, self._counts.done)

    def stats(self) -> CameraStreamStats:
        """Counters so far, per camera name (left, right, operator)."""
        k = self._counts
        cams = [int(c) for c in CameraId]
        return CameraStreamStats(
            renderer=self.renderer_detail,
            render_in=self.render_in,
            frames={CAMERA_NAMES[c]: k.frames[c] for c in cams},
            skipped={CAMERA_NAMES[c]: k.skipped[c] for c in cams},
            render_ms_median={
                CAMERA_NAMES[c]: statistics.median(k.render_ns[c]) / 1e6
                for c in cams
                if k.render_ns.get(c)
            },
            render_ms_p99={
                CAMERA_NAMES[c]: _p99(list(k.render_ns[c])) / 1e6
                for c in cams
                if k.render_ns.get(c)
            },
            render_cpu_ms_median={
                CAMERA_NAMES[c]: statistics.median(k.render_cpu_ns[c]) / 1e6
                for c in cams
                if k.render_cpu_ns.get(c)
            },
            errors=tuple(self._errors),
            step_hook_ms_p99=_p99(list(k.hook_ns)) / 1e6,
            step_hook_ms_max=max(k.hook_ns, default=0) / 1e6,
        )

    def close(self) -> None:
        """Stop the workers (after their frames in hand) and close the socket."""
        self.flush(2.0)
        for w in self._workers:
            w.close()
        self._workers = []
        if self._sender is not None:
            self._sender.close()
            self._sender = None
        if self in self.sim.listeners:
            self.sim.listeners.remove(self)
        if self.buttons is not None and self.rig.on_button in self.buttons.listeners:
            self.buttons.listeners.remove(self.rig.on_button)

    def __enter__(self) -> CameraStreamer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def attach_cameras(
    sim: Any,
    options: CameraStreamOptions | None = None,
    log: Log | None = None,
    buttons: SimButtons | None = None,
) -> CameraStreamer:
    """Start the cameras of `sim` and hook them into its loop (and `buttons`, the server's or
    the link's, for the operator view switch); `close()` the result at the end."""
    return CameraStreamer(sim, options, log).attach(buttons)
