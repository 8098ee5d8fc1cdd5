"""PyBullet's step cost for this body under engine settings (issue 23, item C).

Flies the inspection mission once (WRENCH, the direct route, no recorder) and saves
PyBullet's state at four points: in flight (waypoint 1), near the mockup wall
(waypoint 3), the tool sliding on the wall (slide) and landing. Then, for every
variant, restores each state and times 20 control periods of `Simulator.advance`
(200 `stepSimulation` calls at 1 kHz, the held wrench re-applied per step), variants
interleaved round by round; a cell is the smallest over the rounds of the median
`stepSimulation` time on this thread's CPU clock (other processes' slices are not
counted, so a loaded machine inflates it less than the wall clock).

Then it flies the whole mission under each variant and says whether the flight is
the same bit for bit (a hash of every period's telemetry) and its figures (flight
time, waypoint errors, sliding force): a variant is adoptable only with the same
figures. Below the table, bare steps with the dampers' velocity motors as flown
and all off (what the motors cost); then the bare vehicle without its manipulator
chain and an empty world, hovering (gravity off).

    .venv/bin/python bench/step_cost.py [--rounds 5] [--no-missions]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import time
import timeit
import xml.etree.ElementTree as ET
from collections.abc import Callable
from typing import Any

import pybullet as pb

from airobots.control.pilot import MissionPilot
from airobots.control.station import kick_packets
from airobots.control.station_files import make_station
from airobots.flows.lockstep_flight import DirectLink
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.sim.body import BodyFiles, EeGeometry
from airobots.sim.quiet_bullet import quiet_client
from airobots.sim.simulator import SimOptions, Simulator

# PyBullet's defaults for what the variants change (getPhysicsEngineParameters
# reports only some of them)
DEFAULTS: dict[str, Any] = {
    "numSolverIterations": 50,
    "deterministicOverlappingPairs": 1,
    "contactBreakingThreshold": 0.02,
    "enableConeFriction": 1,
    "useSplitImpulse": 1,
    "solverResidualThreshold": 1e-7,
}
VARIANTS: dict[str, dict[str, Any]] = {
    "PyBullet's defaults (as flown)": {},
    "numSolverIterations 20": {"numSolverIterations": 20},
    "numSolverIterations 10": {"numSolverIterations": 10},
    "useSplitImpulse 0": {"useSplitImpulse": 0},
    "contactBreakingThreshold 5 mm": {"contactBreakingThreshold": 0.005},
    "deterministicOverlappingPairs 0": {"deterministicOverlappingPairs": 0},
    "enableConeFriction 0": {"enableConeFriction": 0},
    "solverResidualThreshold 1e-4": {"solverResidualThreshold": 1e-4},
}
CHECKPOINTS = {"waypoint 1": 200, "waypoint 3": 300, "slide": 200, "landing": 250}


def _mission(
    prepare: Callable[[Simulator], None] | None, snapshots: bool
) -> tuple[Simulator, dict[str, Any], dict[str, Any]]:
    """Fly the mission (WRENCH); the simulator, its saved states and the flight's figures."""
    core, mission = make_station(None, None, None, "wrench", "eeforce", mission_default=True)
    assert mission is not None
    sim = Simulator(core.vehicle, load_scene())
    if prepare is not None:
        prepare(sim)
    link = DirectLink(sim, None)
    pilot = MissionPilot(land=mission.land)
    tool, vehicle = kick_packets()
    last = None
    seen: dict[str, int] = {}
    saved: dict[str, Any] = {}
    digest = hashlib.sha256()
    slide: list[float] = []
    while not pilot.done and sim.time_ns < 120_000_000_000:
        tel, _ = link.exchange(tool, vehicle)
        last = core.step(tel, pilot.update(last))
        tool, vehicle = last.tool_packet, last.vehicle_packet
        for p in (tel.pose, tel.omega, tel.mstate):
            digest.update(p.pack())
        phase = last.phase
        seen[phase] = seen.get(phase, 0) + 1
        if phase == "slide" and tel.mstate is not None:
            slide.append(tel.mstate.fx_n)
        if snapshots and seen[phase] == CHECKPOINTS.get(phase):
            saved[phase] = (sim.client.saveState(), sim._held)
    figures = {
        "hash": digest.hexdigest()[:12],
        "flight_s": sim.time_ns / 1e9,
        "slide_mean_n": statistics.fmean(slide) if slide else float("nan"),
        "slide_std_n": statistics.pstdev(slide) if slide else float("nan"),
    }
    return sim, saved, figures


def step_table(rounds: int) -> dict[tuple[str, str], float]:
    """Median us per stepSimulation at each checkpoint under each variant (min over rounds)."""
    sim, saved, _ = _mission(None, snapshots=True)
    c = sim.client
    bare = pb.stepSimulation
    spent: list[int] = []
    clock = time.thread_time_ns

    def timed(*args: Any) -> Any:
        t = clock()
        out = bare(*args)
        spent.append(clock() - t)
        return out

    cells: dict[tuple[str, str], list[float]] = {(v, p): [] for v in VARIANTS for p in saved}
    pb.stepSimulation = timed  # Simulator.advance looks it up at each call
    try:
        for _ in range(rounds):
            for name, params in VARIANTS.items():
                c.setPhysicsEngineParameter(**{**DEFAULTS, **params})
                for phase, (state, held) in saved.items():
                    c.restoreState(state)
                    sim._held = held
                    sim._dampers_set = None  # the motors as the restored state has them
                    spent.clear()
                    for _ in range(20):
                        sim.advance()
                    cells[name, phase].append(statistics.median(spent) / 1e3)
    finally:
        pb.stepSimulation = bare
    c.setPhysicsEngineParameter(**DEFAULTS)
    motors = damper_rows(sim, saved, rounds)
    sim.close()
    table = {k: min(v) for k, v in cells.items()}
    table.update(motors)
    return table


def damper_rows(sim: Simulator, saved: dict[str, Any], rounds: int) -> dict[tuple[str, str], float]:
    """Bare steps (the held wrench applied, no joint torques) with the dampers' velocity
    motors as the restored state has them, and with all four off: what the motors cost
    (a velocity motor is a constraint row in every solver pass, even at a tiny force)."""
    c, body, cid = sim.client, sim.body_id, sim._cid
    bare, clock = pb.stepSimulation, time.thread_time_ns
    rows: dict[tuple[str, str], list[float]] = {}
    for _ in range(rounds):
        for label, off in (("dampers as flown, bare steps", False), ("dampers off", True)):
            for phase, (state, held) in saved.items():
                c.restoreState(state)
                if off:
                    pb.setJointMotorControlArray(
                        body,
                        (1, 2, 3, 4),
                        pb.VELOCITY_CONTROL,
                        targetVelocities=(0.0,) * 4,
                        forces=(0.0,) * 4,
                        physicsClientId=cid,
                    )
                f = held.vehicle.force_frd_n
                t = held.vehicle.torque_frd_nm
                f_flu, t_flu = (f[0], -f[1], -f[2]), (t[0], -t[1], -t[2])
                spent = []
                for _ in range(200):
                    pb.applyExternalForce(body, -1, f_flu, (0.0, 0.0, 0.0), pb.LINK_FRAME, cid)
                    pb.applyExternalTorque(body, -1, t_flu, pb.LINK_FRAME, cid)
                    start = clock()
                    bare(cid)
                    spent.append(clock() - start)
                rows.setdefault((label, phase), []).append(statistics.median(spent) / 1e3)
    return {k: min(v) for k, v in rows.items()}


def reference_rows() -> dict[str, float]:
    """us per stepSimulation, hovering with gravity off: the vehicle with and without its
    chain, and an empty world (PyBullet's fixed cost of a step)."""

    def per_step(cid: int) -> float:
        timer = timeit.Timer(lambda: pb.stepSimulation(cid), timer=time.thread_time)
        return min(timer.repeat(number=1000, repeat=5)) / 1000 * 1e6

    out = {}
    vehicle, scene = load_vehicle(), load_scene()
    for label, opts in (
        ("vehicle + chain, hovering", SimOptions()),
        ("vehicle without chain, hovering", SimOptions(manipulator=False)),
    ):
        sim = Simulator(vehicle, scene, opts)
        sim.client.resetBasePositionAndOrientation(sim.body_id, (0.0, 0.0, 1.5), (0, 0, 0, 1))
        sim.client.setGravity(0.0, 0.0, 0.0)
        out[label] = per_step(sim._cid)
        sim.close()
    out.update(chain_rows())
    empty = quiet_client(pb.DIRECT)
    empty.setPhysicsEngineParameter(fixedTimeStep=0.001, numSubSteps=1)
    out["empty world"] = per_step(empty._client)
    empty.disconnect()
    return out


def chain_rows(rounds: int = 5) -> dict[str, float]:
    """us per stepSimulation of the body's URDF with its chain cut after k links (the
    vehicle alone for k = 0), motors off, hovering with gravity off above the floor;
    the six worlds timed in turn, round by round (the smallest of the rounds)."""
    vehicle = load_vehicle()
    files = BodyFiles(vehicle, EeGeometry.from_params(vehicle))
    urdf = files.urdf_path.read_text()
    directory = files.urdf_path.parent
    links = len(ET.fromstring(urdf).findall("joint"))
    clients = {}
    for keep in range(links, -1, -1):
        tree = ET.fromstring(urdf)
        for joint in tree.findall("joint")[keep:]:
            child = joint.find("child")
            assert child is not None
            tree.remove(joint)
            for link in tree.findall("link"):
                if link.get("name") == child.get("link"):
                    tree.remove(link)
        path = directory / f"cut{keep}.urdf"
        path.write_text(ET.tostring(tree, encoding="unicode"))
        client = quiet_client(pb.DIRECT)
        client.setPhysicsEngineParameter(fixedTimeStep=0.001, numSubSteps=1)
        client.createMultiBody(0.0, client.createCollisionShape(pb.GEOM_PLANE))
        body = client.loadURDF(str(path), (0.0, 0.0, 1.5), flags=pb.URDF_USE_INERTIA_FROM_FILE)
        for j in range(client.getNumJoints(body)):  # motors off, as load_body leaves them
            client.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, force=0.0)
        clients[f"the body with {keep} of its {links} chain links"] = client
    best = dict.fromkeys(clients, float("inf"))
    for _ in range(rounds):
        for label, client in clients.items():
            timer = timeit.Timer(
                lambda c=client._client: pb.stepSimulation(c), timer=time.thread_time
            )
            best[label] = min(best[label], timer.timeit(number=1000) / 1000 * 1e6)
    for client in clients.values():
        client.disconnect()
    files.close()
    return best


def mission_rows() -> dict[str, dict[str, Any]]:
    """The mission under each variant: same bits as the default, and its figures."""
    rows = {}
    for name, params in VARIANTS.items():

        def prepare(sim: Simulator, params: dict[str, Any] = params) -> None:
            build = sim._build

            def build_with(*args: Any, **kwargs: Any) -> None:
                build(*args, **kwargs)
                sim.client.setPhysicsEngineParameter(**{**DEFAULTS, **params})

            sim._build = build_with  # type: ignore[method-assign]  # a reset keeps them
            sim.client.setPhysicsEngineParameter(**{**DEFAULTS, **params})

        sim, _, figures = _mission(prepare, snapshots=False)
        sim.close()
        rows[name] = figures
    return rows


def main() -> None:
    """Measure and print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-missions", action="store_true", help="skip the mission re-flights")
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f}; {os.cpu_count()} CPUs")
    table = step_table(args.rounds)
    phases = list(dict.fromkeys(p for _, p in table))
    extra = [n for n in dict.fromkeys(n for n, _ in table) if n not in VARIANTS]
    missions = {} if args.no_missions else mission_rows()
    base = missions.get(next(iter(VARIANTS)), {}).get("hash")
    head = "| us CPU per stepSimulation | " + " | ".join(phases) + " |"
    if missions:
        head += " mission (bits, flight s, slide N mean / std) |"
    print(head)
    print("|---" * (len(phases) + 1 + bool(missions)) + "|")
    for name in VARIANTS:
        row = f"| {name} | " + " | ".join(f"{table[name, p]:.1f}" for p in phases) + " |"
        if missions:
            m = missions[name]
            same = "same" if m["hash"] == base else "moved"
            row += (
                f" {same}, {m['flight_s']:.2f}, {m['slide_mean_n']:.4f} / {m['slide_std_n']:.4f} |"
            )
        print(row)
    for name in extra:
        print(f"| {name} | " + " | ".join(f"{table[name, p]:.1f}" for p in phases) + " |")
    for label, us in reference_rows().items():
        print(f"reference: {label}: {us:.1f} us per stepSimulation")
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
