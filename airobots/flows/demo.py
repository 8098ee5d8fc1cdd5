"""`airobots demo`: simulator, ground station and recorder fly the default mission.

Real UDP on 127.0.0.1 at a free port offset, lockstep (or real time), one
process; writes the log, the Rerun recording, a trace and the summary.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from airobots.clock import wall_time_ns
from airobots.codecs import DEFAULT_PORTS
from airobots.control.setup import make_station


def _start_cameras(sim: Any, port: int, realtime: bool, recorder: Any) -> Any:
    """The stereo pair and the operator view, hooked into the simulator's steps; their
    fragments go to the (unheard) operator port and, through the tap, into the log."""
    from airobots.sim.render_stream import CameraStreamOptions, attach_cameras

    options = CameraStreamOptions(port=port, lockstep=not realtime, tap=recorder)
    return attach_cameras(sim, options, lambda line: None)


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


def fly_demo(
    out_dir: Path,
    output: str,
    tool_output: str,
    realtime: bool,
    gui: bool,
    record: bool = True,
    replay: bool = True,
    cameras: bool = False,
) -> dict[str, Any]:
    """Simulator, ground station and recorder in one process, flying the default mission.

    Real UDP on 127.0.0.1 at a free port offset; returns the summary as a dict. With
    `cameras` the stereo pair and the operator view stream IMAGE frames that the
    recorder taps, so the log holds pose and camera frames together.
    """
    from airobots.control.flight_log import FlightTrace, planned_path_csv, reference_csv
    from airobots.control.pilot import MissionPilot
    from airobots.control.udp import GroundStation, GroundStationOptions
    from airobots.errors import ControlError
    from airobots.flows.flightfiles import attach_sim_options
    from airobots.models.mission import DEFAULT_MISSION_PATH
    from airobots.models.scene import load_scene, scene_to_toml
    from airobots.models.trajectory import PLAN_ATTACHMENT, REFERENCE_ATTACHMENT
    from airobots.models.vehicle import vehicle_to_toml
    from airobots.net import free_port_offset
    from airobots.sim.server import ServerOptions, SimServer
    from airobots.sim.simulator import SimOptions, Simulator

    out_dir.mkdir(parents=True, exist_ok=True)
    core, mission = make_station(None, None, None, output, tool_output, mission_default=True)
    assert mission is not None
    scene = load_scene()
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    log_path = out_dir / "flight.mcap"
    recorder = None
    notes: list[str] = []
    if record:
        try:
            from airobots.control.gains import DEFAULT_GAINS_PATH
            from airobots.recorder.flight_recorder import FlightRecorder
        except ImportError:
            notes.append("no recorder in this install: flight not logged")
        else:
            recorder = FlightRecorder(
                log_path,
                metadata={"mode": "demo", "mission": mission.name, "output": output},
                attachments=[
                    DEFAULT_MISSION_PATH,
                    DEFAULT_GAINS_PATH,
                    ("vehicle.toml", vehicle_to_toml(core.vehicle).encode()),
                    ("scene.toml", scene_to_toml(scene).encode()),
                ],
            )
    sim = Simulator(core.vehicle, scene, SimOptions(gui=gui))
    if recorder is not None:  # so that `airobots check` steps the re-flight alike
        attach_sim_options(recorder, sim.options)
    server = SimServer(
        sim,
        ServerOptions(ports=ports, lockstep=not realtime, duration_ns=None),
        packet_tap=recorder,
    )
    trace = FlightTrace()
    phase: list[str] = [""]
    geometry = _scene_geometry(recorder, scene, core, mission)

    def on_step(step: Any, telemetry: Any) -> None:
        trace(step, telemetry)
        if geometry is not None:
            geometry.step(wall_time_ns(), step.time_ns, step.state.pos_ned_m)
        if recorder is not None and step.phase != phase[0]:
            # `compare` finds the sliding samples by these (sim time of the step, in ns)
            phase[0] = step.phase
            recorder.log_event(wall_time_ns(), 2, "phase", f"{step.phase} at {step.time_ns} ns")
        if recorder is not None and step.transition is not None:
            tr_ = step.transition
            recorder.log_event(
                wall_time_ns(),
                2,
                "mode",
                f"{tr_.before.value} -> {tr_.after.value} (buttons {tr_.button})",
            )

    max_sim_s = 120.0
    gs = GroundStation(
        core,
        GroundStationOptions(ports=ports, duration_ns=int(max_sim_s * 1e9)),
        pilot=MissionPilot(land=mission.land),
        on_step=on_step,
    )
    streamer = _start_cameras(sim, ports.image, realtime, recorder) if cameras else None
    thread = server.start()
    wall_start = time.monotonic()
    try:
        if not realtime:
            gs.kick()
        gs.run(lockstep=not realtime)
    finally:
        server.stop()
        thread.join(5.0)
        server.close()
        gs.close()
        if streamer is not None:
            notes.extend(streamer.stats().lines())
            streamer.close()
        sim.close()
    wall_s = time.monotonic() - wall_start
    if gs.pilot is not None and not gs.pilot.done:
        raise ControlError(f"the mission did not finish within {max_sim_s:g} s of flight")
    planned = core.planned_path_ned_m()
    summary = trace.summary(planned, mission)
    outputs: dict[str, str] = {}
    if recorder is not None:
        if geometry is not None:
            geometry.finish(wall_time_ns())
        recorder.attach(PLAN_ATTACHMENT, "text/csv", planned_path_csv(planned))
        # `compare` holds the flight against this, time for time
        recorder.attach(
            REFERENCE_ATTACHMENT, "text/csv", reference_csv(trace.time_ns, trace.ref_ned_m)
        )
        recorder.close()
        outputs["log"] = str(log_path)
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
    summary_path = out_dir / "summary.json"
    outputs["summary"] = str(summary_path)
    result = {
        "mission": mission.name,
        "output": output,
        "tool_output": tool_output,
        "mode": "real time" if realtime else "lockstep",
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
