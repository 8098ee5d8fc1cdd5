"""`airobots demo`: simulator, ground station and recorder fly the default mission.

One process. In lockstep (the default) the flow owns both ends, so it calls
the simulator and the ground station directly, one after the other
(`flows.lockstep_flight.DirectLink`: no sockets, no threads taking the GIL
from each other), and records every datagram as the UDP route would (same
channels, same bytes). `udp=True` (or real time) runs them over real UDP on
127.0.0.1 at a free port offset instead, the simulator server in a thread.
Writes the log, the Rerun recording, a trace and the summary.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from airobots.clock import wall_time_ns
from airobots.codecs import DEFAULT_PORTS, Packet
from airobots.control.station import ReceivedTelemetry, StationCore, StationStep, kick_packets
from airobots.control.station_files import make_station
from airobots.errors import AirobotsError, Interrupted

if TYPE_CHECKING:
    from airobots.control.pilot import MissionPilot
    from airobots.log.live import LiveHub
    from airobots.recorder.flight_recorder import FlightRecorder
    from airobots.recorder.offload import RecorderProcess
    from airobots.sim.simulator import Simulator


# demo --cameras: re-send after 2 s, give up after 60 s without telemetry (a frame has been
# seen to take 5 s to render on a loaded machine)
SUMMARY_JSON = "summary.json"  # written last: a folder holding one is an earlier demo's
CAMERA_RESEND_NS = 2_000_000_000
CAMERA_TIMEOUT_NS = 60_000_000_000


def _start_cameras(sim: Any, port: int, realtime: bool, recorder: Any, buttons: Any) -> Any:
    """The stereo pair and the operator view, hooked into the simulator's steps; their
    fragments go to the (unheard) operator port and, through the tap, into the log."""
    from airobots.sim.render_stream import CameraStreamOptions, attach_cameras

    options = CameraStreamOptions(port=port, lockstep=not realtime, tap=recorder)
    return attach_cameras(sim, options, lambda line: None, buttons)


def _scene_geometry(recorder: Any, scene: Any, core: Any, mission: Any) -> Any:
    """Foxglove scene geometry on /scene (recorder.scene_geometry): the scene's boxes, the
    planned path, the mission's waypoints and touch points now; the flown path as it goes."""
    if recorder is None:
        return None
    from airobots.models.mission import WaypointStep
    from airobots.recorder.scene_geometry import SceneGeometry

    points, labels, n_wp, n_contact = [], [], 0, 0
    for step in mission.steps:
        if isinstance(step, WaypointStep):
            n_wp += 1
            points.append(step.pos_ned_m)
            labels.append(f"wp {n_wp}")
        else:
            n_contact += 1
            points.append(step.wall_point_ned_m)
            labels.append(f"contact {n_contact}")
    geometry = SceneGeometry(recorder)
    geometry.start(wall_time_ns(), scene, core.planned_path_ned_m(), points, labels)
    return geometry


def is_demo_output(folder: Path) -> bool:
    """True when `folder` holds an earlier demo's output: its summary.json, as written."""
    try:
        summary = json.loads((folder / SUMMARY_JSON).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    keys = {"mission", "mode", "sim_time_s", "outputs"}
    return isinstance(summary, dict) and keys <= summary.keys()


def check_demo_out(out_dir: Path, force: bool = False) -> Path:
    """`--out`: an earlier demo's folder is replaced, one holding other files only with `force`."""
    from airobots.outputs import check_own_folder

    return check_own_folder(out_dir, is_demo_output, "demo --out", force)


def fly_demo(
    out_dir: Path,
    output: str,
    tool_output: str,
    realtime: bool,
    gui: bool,
    record: bool = True,
    replay: bool = True,
    udp: bool = False,
    cameras: bool = False,
    live: LiveHub | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Simulator, ground station and recorder in one process, flying the default mission.

    Lockstep: direct calls (see the module doc); `udp` or `realtime`: real UDP
    on 127.0.0.1 at a free port offset. With `cameras` (over UDP too) the stereo
    pair and the operator view stream IMAGE frames that the recorder taps, so the
    log holds pose and camera frames together. `live`: the live views (airobots.log.live),
    fed by a recorder in this process. `force`: fly into an `out_dir` holding files
    that are not an earlier demo's (check_demo_out). Returns the summary as a dict.
    """
    from airobots.control.flight_log import FlightTrace, planned_path_csv, reference_csv
    from airobots.control.pilot import MissionPilot
    from airobots.errors import ControlError
    from airobots.flows.flightfiles import attach_sim_options
    from airobots.models.mission import DEFAULT_MISSION_PATH
    from airobots.models.scene import load_scene, scene_to_toml
    from airobots.models.trajectory import PLAN_ATTACHMENT, REFERENCE_ATTACHMENT
    from airobots.models.vehicle import vehicle_to_toml
    from airobots.sim.simulator import SimOptions, Simulator

    check_demo_out(out_dir, force)
    out_dir.mkdir(parents=True, exist_ok=True)
    core, mission = make_station(None, None, None, output, tool_output, mission_default=True)
    assert mission is not None
    scene = load_scene()
    log_path = out_dir / "flight.mcap"
    recorder: FlightRecorder | RecorderProcess | None = None
    notes: list[str] = []
    direct = not (realtime or udp or cameras)  # cameras stream IMAGE over UDP
    if record:
        try:
            from airobots.control.gains import DEFAULT_GAINS_PATH
            from airobots.recorder.flight_recorder import FlightRecorder
            from airobots.recorder.offload import RecorderProcess
        except ImportError:
            notes.append("no recorder in this install: flight not logged")
        else:
            # direct calls: the recorder works in a child process, off the loop's path;
            # over UDP it is the simulator server's packet tap, in this process
            # live views are threads beside a recorder in this process
            in_process = not direct or live is not None
            extra: dict[str, Any] = {}
            from airobots.recorder.flight_recorder import RecorderConfig

            # lockstep: a slow step (camera frames) is no silence of the ground station
            config = RecorderConfig() if realtime else RecorderConfig(watchdog_ns=None)
            if live is not None:
                from airobots.codecs import PacketType

                config = replace(config, flush_types=frozenset({PacketType.POSE}))
                extra = {"live": live}
            extra["config"] = config
            recorder = (FlightRecorder if in_process else RecorderProcess)(
                log_path,
                **extra,
                metadata={"mode": "demo", "mission": mission.name, "output": output},
                force=True,  # demo replaces the files of its own --out folder, as documented
                attachments=[
                    DEFAULT_MISSION_PATH,
                    DEFAULT_GAINS_PATH,
                    ("vehicle.toml", vehicle_to_toml(core.vehicle).encode()),
                    ("scene.toml", scene_to_toml(scene).encode()),
                ],
            )
    with _partial_if_cut(recorder):
        sim = Simulator(core.vehicle, scene, SimOptions(gui=gui))
        if recorder is not None:  # so that `airobots check` steps the re-flight alike
            attach_sim_options(recorder, sim.options)
        trace = FlightTrace()
        phase: list[str] = [""]
        geometry = _scene_geometry(recorder, scene, core, mission)

        epoch_ns = wall_time_ns()

        def stamp(step: StationStep) -> int:
            """An event's log time: the datagrams' time base (sim time past the epoch if direct)."""
            return epoch_ns + step.time_ns if direct else wall_time_ns()

        def on_step(step: Any, telemetry: Any) -> None:
            trace(step, telemetry)
            if geometry is not None:
                geometry.step(stamp(step), step.time_ns, step.state.pos_ned_m)
            if recorder is not None and step.phase != phase[0]:
                # `compare` finds the sliding samples by these (sim time of the step, in ns)
                phase[0] = step.phase
                recorder.log_event(stamp(step), 2, "phase", f"{step.phase} at {step.time_ns} ns")
            if recorder is not None and step.transition is not None:
                tr_ = step.transition
                recorder.log_event(
                    stamp(step),
                    2,
                    "mode",
                    f"{tr_.before.value} -> {tr_.after.value} (buttons {tr_.button})",
                )

        max_sim_s = 120.0
        pilot = MissionPilot(land=mission.land)
        wall_start = time.monotonic()
        if direct:
            _fly_direct(sim, core, recorder, pilot, on_step, max_sim_s, epoch_ns)
        else:
            notes.extend(
                _fly_udp(sim, core, recorder, pilot, on_step, not realtime, max_sim_s, cameras)
            )
        wall_s = time.monotonic() - wall_start
        if not pilot.done:
            raise ControlError(f"the mission did not finish within {max_sim_s:g} s of flight")
        planned = core.planned_path_ned_m()
        summary = trace.summary(planned, mission)
        outputs: dict[str, str] = {}
        if recorder is not None:
            if geometry is not None:
                end_ns = int(trace.time_ns[-1]) if len(trace) else 0
                geometry.finish(epoch_ns + end_ns if direct else wall_time_ns())
            recorder.attach(PLAN_ATTACHMENT, "text/csv", planned_path_csv(planned))
            # `compare` holds the flight against this, time for time
            recorder.attach(
                REFERENCE_ATTACHMENT, "text/csv", reference_csv(trace.time_ns, trace.ref_ned_m)
            )
            rec_stats = recorder.close()
    if recorder is not None:
        for sink, counts in rec_stats.live_dropped.items():
            notes.append(f"live {sink}: {sum(counts.values())} messages dropped")
        for sink, text in rec_stats.live_errors.items():
            notes.append(f"live {sink} stopped: {text}")
        outputs["log"] = str(log_path)
        stale = out_dir / "flight.rrd"
        if not replay and stale.is_file():
            # the demo replaces its own outputs: an earlier run's replay is not this flight's
            stale.unlink()
            notes.append(f"removed {stale}, an earlier flight's replay")
        if replay:
            try:
                from airobots.viewers.replay import replay_file
            except ImportError:
                notes.append("no Rerun replay in this install: no .rrd written")
            else:
                rrd = out_dir / "flight.rrd"
                replay_file(log_path, rrd)
                outputs["rerun"] = str(rrd)
    trace_path = out_dir / "trace.npz"
    np.savez_compressed(
        trace_path,
        time_ns=trace.time_ns,
        pos_ned_m=trace.pos_ned_m,
        ref_ned_m=trace.ref_ned_m,
        force_n=trace.force_n,
        phase=np.array(trace.phases),
        planned_path_ned_m=planned,
    )
    outputs["trace"] = str(trace_path)
    summary_path = out_dir / SUMMARY_JSON
    outputs["summary"] = str(summary_path)
    result = {
        "mission": mission.name,
        "output": output,
        "tool_output": tool_output,
        "mode": "real time" if realtime else ("lockstep" if direct else "lockstep over UDP"),
        "wall_time_s": wall_s,
        "sim_time_s": (int(trace.time_ns[-1]) - int(trace.time_ns[0])) / 1e9 if len(trace) else 0.0,
        "flight_time_s": summary.flight_time_s,
        "max_path_deviation_m": summary.max_path_deviation_m,
        "waypoint_errors_m": list(summary.waypoint_errors_m),
        "slide_force": asdict(summary.slide_force),
        "outputs": outputs,
        "notes": notes,
    }
    summary_path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return result


@contextlib.contextmanager
def _partial_if_cut(recorder: FlightRecorder | RecorderProcess | None) -> Iterator[None]:
    """A flight cut short (Ctrl-C, an error) closes its log partial: `flight.partial.mcap`
    beside an earlier demo's files, which stay as they were. Ctrl-C becomes Interrupted,
    one line naming the partial log; an error says it too."""
    try:
        yield
    except BaseException as err:
        if recorder is None or recorder.closed:
            raise
        try:
            partial = recorder.close(complete=False).partial
        except AirobotsError as close_err:
            where = f"its log could not be closed: {close_err}"
        else:
            where = f"the flight so far is in {partial}" if partial else "no log kept"
        if isinstance(err, KeyboardInterrupt):
            raise Interrupted(
                f"demo interrupted: {where}; the earlier demo's files there are as they were"
            ) from None
        if isinstance(err, AirobotsError):
            err.args = (f"{err} ({where})",)
        raise


def _fly_udp(
    sim: Simulator,
    core: StationCore,
    recorder: FlightRecorder | RecorderProcess | None,
    pilot: MissionPilot,
    on_step: Callable[[StationStep, ReceivedTelemetry], None],
    lockstep: bool,
    max_sim_s: float,
    cameras: bool = False,
) -> list[str]:
    """The simulator server in a thread and the ground station here, over real UDP;
    with `cameras` the camera streamer too. Returns the streamer's summary lines."""
    from airobots.control.udp import GroundStation, GroundStationOptions
    from airobots.net import free_port_offset
    from airobots.sim.server import ServerOptions, SimServer

    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    server = SimServer(
        sim,
        ServerOptions(ports=ports, lockstep=lockstep, duration_ns=None),
        packet_tap=recorder,
    )
    # cameras: a lockstep step renders its frames before its telemetry (seconds on a loaded
    # machine); loopback loses nothing, so a re-send would only duplicate telemetry
    plain = GroundStationOptions()
    resend_ns = CAMERA_RESEND_NS if cameras else plain.resend_ns
    timeout_ns = CAMERA_TIMEOUT_NS if cameras else plain.telemetry_timeout_ns
    gs = GroundStation(
        core,
        GroundStationOptions(
            ports=ports,
            duration_ns=int(max_sim_s * 1e9),
            resend_ns=resend_ns,
            telemetry_timeout_ns=timeout_ns,
            # the demo attaches its plan and reference itself: both routes log the same datagrams
            publish_plan=False,
        ),
        pilot=pilot,
        on_step=on_step,
    )
    streamer = None
    if cameras:
        streamer = _start_cameras(sim, ports.image, not lockstep, recorder, server.buttons)
    notes: list[str] = []
    thread = server.start()
    try:
        if lockstep:
            gs.kick()
        gs.run(lockstep=lockstep)
    finally:
        server.stop()
        thread.join(5.0)
        server.close()
        gs.close()
        if streamer is not None:
            notes.extend(streamer.stats().lines())
            streamer.close()
        sim.close()
    return notes


def _fly_direct(
    sim: Simulator,
    core: StationCore,
    recorder: FlightRecorder | RecorderProcess | None,
    pilot: MissionPilot,
    on_step: Callable[[StationStep, ReceivedTelemetry], None],
    max_sim_s: float,
    epoch_ns: int,
) -> None:
    """Lockstep by direct calls: one period of the simulator, then one of the station.

    Log times are `epoch_ns` (the wall clock at the start) plus simulation time.
    """
    from airobots.flows.lockstep_flight import DirectLink

    link = DirectLink(sim, recorder, epoch_ns=epoch_ns, waypoints=True)
    kick_tool, kick_vehicle = kick_packets()
    tool_packet: Packet = kick_tool
    vehicle_packet: Packet = kick_vehicle
    last: StationStep | None = None
    end_ns = round(max_sim_s * 1e9)
    start_ns: int | None = None
    try:
        while True:
            telemetry, _ = link.exchange(tool_packet, vehicle_packet)
            last = core.step(telemetry, pilot.update(last))
            on_step(last, telemetry)
            start_ns = last.time_ns if start_ns is None else start_ns
            if pilot.done or last.time_ns - start_ns >= end_ns:
                break
            tool_packet, vehicle_packet = last.tool_packet, last.vehicle_packet
    finally:
        sim.close()
