"""The simulator core: one PyBullet world, stepped one 10 ms control period at a time.

Library API (used in-process by `airobots demo`, the recorder and the tests)::

    sim = Simulator(load_vehicle(), load_scene(), SimOptions())
    sim.apply(Wrench(...))          # or CInputs, EEForce, MInputs: held until replaced
    telemetry = sim.step()          # one period; telemetry.pose / .omega / .mstate are packets
    sim.reset()                     # back to the initial state (PyBullet rebuilt from scratch)
    sim.listeners.append(f)         # f(time_ns, sim) after every period (cameras hook here)
    sim.close()

`step(command)` applies an optional packet first, then steps. WRENCH buttons
are protocol, not physics: `airobots.sim.buttons.SimButtons` acts on them.
Time is the simulator's own integer-ns clock; nothing here reads the wall
clock, so the same inputs give the same outputs bit for bit.

Integration: each period is split into ticks of `tick_ns` (2 ms), at which
the manipulator forces and the force sensor's spring are re-evaluated; each
tick runs `physics_substeps` PyBullet steps (2: physics at 1 kHz). The held
body-axis wrench is turned into world axes before every physics step. So
coarse a tick holds because the pose sensor reads Bullet's staggered state at
the period's instant (`sensors.PoseSensor`), the dampers are velocity motors
(stable at any step), the joint limits an idle arm rests on are soft stops
(body.py), and the stiffest explicit spring (490 rad/s) is stable below
4.1 ms. Why, with figures: docs/performance.md, Simulator.

Frames: the PyBullet world is NWU (z up) and the body FLU; the wire is NED
and FRD. Every conversion goes through `airobots.models.frames`.

Handles for cameras and tools: `client` (the BulletClient), `body_id`,
`LINKS` (link indices: -1 vehicle, `LINKS.sensor` the end-effector tip),
`scene_body_ids`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as pb

from airobots.codecs import (
    CInputs,
    EEForce,
    MInputs,
    MState,
    Omega,
    Packet,
    Pose,
    Wrench,
)
from airobots.codecs.timestamps import PERIOD_NS
from airobots.codecs.timestamps import TICK_NS as TICK_WIRE_NS
from airobots.errors import SimError
from airobots.frozen import fast_init
from airobots.models import aero, frames
from airobots.models.scene import Scene
from airobots.models.vehicle import VehicleParams
from airobots.sim.body import ALL_JOINTS, LINKS, BodyFiles, EeGeometry, load_body
from airobots.sim.manipulator import ZERO_EE_COMMAND, EeCommand, ManipulatorModel
from airobots.sim.quiet_bullet import quiet_client
from airobots.sim.sensors import Gyro, PoseSensor, attitude_ned_and_matrix, turn_quat
from airobots.sim.world import build_scene

Vec3 = tuple[float, float, float]
TICK_NS = 2_000_000  # forces re-applied, sensor spring re-evaluated (see the module doc)
# PyBullet runs ~1e5..1e6 small steps a second: past this a control period takes many
# times real time (--physics-hz 5e8 is a million steps a tick and never ends)
MAX_PHYSICS_HZ = 100_000
ZERO3: Vec3 = (0.0, 0.0, 0.0)
ZERO4 = (0.0, 0.0, 0.0, 0.0)
# A damper whose force would be below this is left off: a velocity motor with a force
# limit costs ~0.85 us a physics step even when it does nothing, and a hovering arm
# rests on its z stop with its sensor still, where the two dampers' forces are
# 1e-9..1e-5 N (at the sensor's 3000 N/m, 0.1 mN is 33 nm of travel).
DAMPER_FLOOR_N = 1e-4  # N
# joints read at every tick: those with soft stops (y, z, tool yaw), then the sensor
SOFT_AND_SENSOR = (LINKS.carriage_y, LINKS.carriage_z, LINKS.platform, LINKS.sensor)


@dataclass(frozen=True, slots=True)
class SimOptions:
    """How the world is stepped; integer ns."""

    period_ns: int = PERIOD_NS  # one control period (one POSE)
    tick_ns: int = TICK_NS
    physics_substeps: int = 2  # PyBullet steps per tick: 1 kHz physics
    fixed_base: bool = False  # test stand: the vehicle is held in place
    manipulator: bool = True  # False: the bare vehicle, a single rigid body
    gui: bool = False  # PyBullet's own window instead of DIRECT

    def __post_init__(self) -> None:
        if self.tick_ns <= 0 or self.period_ns % self.tick_ns:
            raise SimError(f"tick_ns {self.tick_ns} must divide period_ns {self.period_ns}")
        if self.physics_substeps < 1:
            raise SimError(f"physics_substeps must be >= 1, got {self.physics_substeps}")
        _check_physics_rate(self.physics_substeps, self.tick_ns)

    @property
    def ticks_per_period(self) -> int:
        """Ticks in one control period."""
        return self.period_ns // self.tick_ns

    @property
    def physics_step_s(self) -> float:
        """One PyBullet step (s)."""
        return self.tick_ns * 1e-9 / self.physics_substeps

    @property
    def physics_hz(self) -> float:
        """PyBullet steps per second."""
        return 1e9 * self.physics_substeps / self.tick_ns

    @staticmethod
    def substeps_for_hz(physics_hz: int, tick_ns: int = TICK_NS) -> int:
        """`physics_substeps` for a PyBullet step rate (Hz), a multiple of the tick rate."""
        tick_hz = 1_000_000_000 // tick_ns
        if physics_hz < tick_hz or physics_hz % tick_hz:
            raise SimError(f"the physics rate must be a multiple of {tick_hz} Hz, got {physics_hz}")
        substeps = physics_hz // tick_hz
        _check_physics_rate(substeps, tick_ns)
        return substeps


def _check_physics_rate(substeps: int, tick_ns: int) -> None:
    """SimError unless `substeps` PyBullet steps a tick of `tick_ns` is <= MAX_PHYSICS_HZ."""
    if substeps * 1_000_000_000 > MAX_PHYSICS_HZ * tick_ns:
        limit = MAX_PHYSICS_HZ * tick_ns // 1_000_000_000
        raise SimError(
            f"the physics rate must be at most {MAX_PHYSICS_HZ} Hz (physics_substeps <= "
            f"{limit} at the {tick_ns / 1e6:g} ms tick), got "
            f"{substeps * 1e9 / tick_ns:.0f} Hz ({substeps} substeps)"
        )


@fast_init
@dataclass(frozen=True, slots=True)
class VehicleCommand:
    """Held vehicle wrench at the centre of mass, body FRD (N, N m)."""

    force_frd_n: Vec3 = ZERO3
    torque_frd_nm: Vec3 = ZERO3


ENGINE_OFF = VehicleCommand()


@fast_init
@dataclass(frozen=True, slots=True)
class TrueVehicleState:
    """True vehicle state in wire frames: NED world, FRD body, ZYX Euler."""

    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rate_frd_rad_s: Vec3


@fast_init
@dataclass(frozen=True, slots=True)
class EeState:
    """End-effector state relative to the manipulator base (FRD axes) and its measured force."""

    position_base_m: Vec3
    velocity_base_m_s: Vec3
    yaw_rad: float  # about the tool axis
    force_base_n: Vec3  # what the end-effector exerts on what it touches


@fast_init
@dataclass(frozen=True, slots=True)
class SimOutput:
    """One period's output: the three packets and the true states they came from."""

    time_ns: int
    pose: Pose
    omega: Omega
    mstate: MState
    vehicle: TrueVehicleState
    ee: EeState


StepListener = Callable[[int, "Simulator"], None]


@dataclass
class _Held:
    vehicle: VehicleCommand = ENGINE_OFF
    ee: EeCommand = ZERO_EE_COMMAND


def _rotate_t(m: tuple[float, ...], v: Vec3) -> Vec3:
    """m^T @ v."""
    return (
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    )


def _flip(v: Vec3) -> Vec3:
    # the sign flip of frames.ROT_MATRIX, inlined on the hot path (see frames.ned_to_nwu)
    return (v[0], -v[1], -v[2])


class Simulator:
    """The DFMAV and its manipulator in a PyBullet world built from a scene."""

    def __init__(
        self,
        vehicle: VehicleParams,
        scene: Scene,
        options: SimOptions | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.scene = scene
        self.options = options or SimOptions()
        self.manipulator = ManipulatorModel(vehicle.manipulator)
        self.ee_geometry = EeGeometry.from_params(vehicle)
        self.joint_stops = self.ee_geometry.joint_stops()
        stops = self.joint_stops
        # advance()'s constants, looked up once
        self._soft_bounds = (*stops.lower[1:4], *stops.upper[1:4])
        self._soft_damping = stops.damping[1:4]
        self._sensor_k = vehicle.manipulator.sensor_stiffness_n_m
        self._sensor_c = vehicle.manipulator.sensor_damping_n_s_m
        self._damper_scale = float(self.options.physics_substeps)
        self._dampers_set: tuple[float, ...] | None = None  # the damper motors' last setting
        self.has_manipulator = self.options.manipulator
        self._files = BodyFiles(vehicle, self.ee_geometry, self.has_manipulator)
        self.gyro = Gyro(vehicle.gyro, self.options.period_ns)
        self.pose_sensor = PoseSensor(self.options.physics_step_s)
        self.listeners: list[StepListener] = []
        # ee_state() of the current state: telemetry and a MINPUTS command (J^T at the
        # position) both ask for it between two periods; cleared by anything that moves
        self._ee_now: EeState | None = None
        # the joint states ee_state() read: the next period's first tick starts from them
        self._joints_now: tuple[Any, ...] | None = None
        self.time_ns = 0
        self.steps = 0
        self._held = _Held()
        mode = pb.GUI if self.options.gui else pb.DIRECT
        self.client = quiet_client(mode)
        self._cid: int = self.client._client
        self.body_id = -1
        self.scene_body_ids: dict[str, int] = {}
        start = vehicle.start_position_ned_m
        self._start_pos_ned: Vec3 = start
        self._start_yaw_rad = vehicle.start.yaw_rad
        self._build(start, self._start_yaw_rad, landed=vehicle.start.landed)

    # -- world -------------------------------------------------------------

    def _build(self, position_ned_m: Vec3, yaw_rad: float, landed: bool) -> None:
        """(Re)create the whole PyBullet world: the only way to a bit-identical restart.

        A landed vehicle is raised by the hulls' collision margin, which
        Bullet adds around convex shapes, so that it starts resting on its feet.
        """
        c = self.client
        c.resetSimulation()
        self._ee_now = self._joints_now = None
        o = self.options
        # one PyBullet step per stepSimulation call, so that the body wrench can be
        # re-applied (turned into world axes at the current attitude) before every one
        c.setPhysicsEngineParameter(
            fixedTimeStep=o.physics_step_s,
            numSubSteps=1,
            deterministicOverlappingPairs=1,
        )
        g = self.scene.gravity_m_s2
        c.setGravity(0.0, 0.0, -g)
        self.scene_body_ids = build_scene(c, self.scene)
        pos_nwu = frames.ned_to_nwu(position_ned_m)
        quat = frames.nwu_quat_from_attitude_ned(0.0, 0.0, yaw_rad)
        self.body_id = load_body(
            c,
            self._files,
            self.vehicle,
            (float(pos_nwu[0]), float(pos_nwu[1]), float(pos_nwu[2])),
            quat,
            self.options.fixed_base,
        )
        self._dampers_set = None  # a new body: its motors as load_body left them
        if landed:
            margin_m = c.getDynamicsInfo(self.body_id, -1)[11]
            lifted = (float(pos_nwu[0]), float(pos_nwu[1]), float(pos_nwu[2]) + margin_m)
            c.resetBasePositionAndOrientation(self.body_id, lifted, quat)
        self.gyro.reset()

    def reset(self) -> None:
        """Back to the initial state: world rebuilt, commands zeroed.

        The simulation clock keeps running, so wire timestamps stay monotonic.
        """
        self._held = _Held()
        self._build(self._start_pos_ned, self._start_yaw_rad, landed=self.vehicle.start.landed)

    def landing_reset(self) -> None:
        """Put the vehicle back on the floor below where it is, level, at rest, same heading."""
        state = self.vehicle_state()
        x, y, _ = state.position_ned_m
        z = -self.vehicle.body.landed_com_height_m
        self._held.vehicle = ENGINE_OFF
        self._held.ee = ZERO_EE_COMMAND
        self._build((x, y, z), state.yaw_rad, landed=True)

    def set_state(
        self,
        position_ned_m: Vec3,
        roll_rad: float,
        pitch_rad: float,
        yaw_rad: float,
        velocity_ned_m_s: Vec3 = ZERO3,
        rate_frd_rad_s: Vec3 = ZERO3,
    ) -> None:
        """Put the vehicle at a state (NED world, FRD body rates, rad/s); held commands stay.

        For open-loop model checks: a measured state of a real flight, then the
        recorded commands. The manipulator joints keep their state.
        """
        pos_nwu = frames.ned_to_nwu(position_ned_m)
        quat = frames.nwu_quat_from_attitude_ned(roll_rad, pitch_rad, yaw_rad)
        c = self.client
        r_nwu_flu = np.asarray(c.getMatrixFromQuaternion(quat)).reshape(3, 3)
        ang_nwu = r_nwu_flu @ frames.frd_to_flu(rate_frd_rad_s)
        vel_nwu = frames.ned_to_nwu(velocity_ned_m_s)
        ang = (float(ang_nwu[0]), float(ang_nwu[1]), float(ang_nwu[2]))
        vel = (float(vel_nwu[0]), float(vel_nwu[1]), float(vel_nwu[2]))
        # Bullet's positions lead by half a step: store what the pose sensor reads back as given
        pos, quat = self.pose_sensor.to_internal(
            (float(pos_nwu[0]), float(pos_nwu[1]), float(pos_nwu[2])), quat, vel, ang
        )
        c.resetBasePositionAndOrientation(self.body_id, pos, quat)
        c.resetBaseVelocity(self.body_id, vel, ang)
        self._ee_now = self._joints_now = None

    def close(self) -> None:
        """Disconnect PyBullet and delete the generated files."""
        with contextlib.suppress(pb.error):
            self.client.disconnect()
        self._files.close()

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- commands ----------------------------------------------------------

    @property
    def vehicle_command(self) -> VehicleCommand:
        """The held vehicle wrench."""
        return self._held.vehicle

    @property
    def ee_command(self) -> EeCommand:
        """The held manipulator command."""
        return self._held.ee

    def command_wrench(self, force_frd_n: Vec3, torque_frd_nm: Vec3) -> None:
        """Hold a body wrench (FRD, N and N m) at the centre of mass."""
        self._held.vehicle = VehicleCommand(
            (float(force_frd_n[0]), float(force_frd_n[1]), float(force_frd_n[2])),
            (float(torque_frd_nm[0]), float(torque_frd_nm[1]), float(torque_frd_nm[2])),
        )

    def command_servos(self, servos: tuple[int, ...]) -> None:
        """Hold the wrench of CINPUTS counts, through the aerodynamic model (seed eqs. (2)-(3))."""
        force, torque = aero.cinputs_wrench_vec3(servos, self.vehicle)
        self.command_wrench(force, torque)

    def engine_off(self) -> None:
        """Zero wrench: the fan is stopped."""
        self._held.vehicle = ENGINE_OFF

    def command_ee_force(self, force_base_n: Vec3, tau_tool_nm: float = 0.0) -> None:
        """Hold an end-effector force (N, manipulator base frame) and wrist torque (N m)."""
        self._held.ee = self.manipulator.from_ee_force(force_base_n, tau_tool_nm)

    def command_joint_torques(self, tau_nm: tuple[float, float, float, float]) -> None:
        """Hold the force of joint torques (N m): `F = (J^T)^-1 tau` at the current position."""
        pos = self.ee_state().position_base_m
        self._held.ee = self.manipulator.from_joint_torques(tau_nm, pos)

    def apply(self, packet: Packet) -> None:
        """Hold one command packet (WRENCH, CINPUTS, EEFORCE, MINPUTS) until replaced.

        WRENCH buttons are not read here (see `airobots.sim.buttons`). Other
        packet types are a SimError.
        """
        if isinstance(packet, Wrench):
            self.command_wrench(
                (packet.fx_n, packet.fy_n, packet.fz_n),
                (packet.tau_x_nm, packet.tau_y_nm, packet.tau_z_nm),
            )
        elif isinstance(packet, CInputs):
            self.command_servos(packet.servos)
        elif isinstance(packet, EEForce | MInputs) and not self.has_manipulator:
            pass  # a vehicle without its manipulator ignores the manipulator channel
        elif isinstance(packet, EEForce):
            self.command_ee_force((packet.fx_n, packet.fy_n, packet.fz_n), packet.tau_z_nm)
        elif isinstance(packet, MInputs):
            self.command_joint_torques(
                (packet.tau1_nm, packet.tau2_nm, packet.tau3_nm, packet.tau4_nm)
            )
        else:
            raise SimError(
                "the simulator takes WRENCH, CINPUTS, EEFORCE or MINPUTS, "
                f"got {type(packet).__name__}"
            )

    # -- stepping ----------------------------------------------------------

    def step(self, command: Packet | None = None) -> SimOutput:
        """Apply `command` (if any), advance one control period, return its telemetry.

        The same as `advance()`, `notify_listeners()` and `telemetry()` in turn;
        the server calls the three itself, to send each packet as soon as it is
        known.
        """
        if command is not None:
            self.apply(command)
        self.advance()
        self.notify_listeners()
        return self.telemetry()

    def advance(self) -> None:
        """One control period of physics under the held commands; the clock moves on."""
        body = self.body_id
        held = self._held
        f_frd = held.vehicle.force_frd_n
        t_frd = held.vehicle.torque_frd_nm
        f_flu = (f_frd[0], -f_frd[1], -f_frd[2])  # frames.ROT_MATRIX's flip, inlined
        t_flu = (t_frd[0], -t_frd[1], -t_frd[2])
        wrench_on = any(f_frd) or any(t_frd)
        ee = held.ee
        # prismatic joint axes follow the FRD axes of the manipulator base (see body.py)
        f_x, f_y, f_z = ee.force_base_n
        tau = ee.tau_tool_nm
        k_s, c_s, damper_scale = self._sensor_k, self._sensor_c, self._damper_scale
        lo_y, lo_z, lo_yaw, hi_y, hi_z, hi_yaw = self._soft_bounds
        spring = self.joint_stops.spring
        c_y, c_z, c_yaw = self._soft_damping
        floor_n = DAMPER_FLOOR_N
        # pybullet's functions with the client id, not BulletClient's attributes: the
        # wrapper builds a partial on every access and costs 1.5-3 us a call, 5 calls a tick;
        # the id passed by position where the signature allows (a keyword costs ~0.5 us)
        cid = self._cid
        apply_force = pb.applyExternalForce
        apply_torque = pb.applyExternalTorque
        get_joints = pb.getJointStates
        set_joints = pb.setJointMotorControlArray
        step = pb.stepSimulation
        torque_mode = pb.TORQUE_CONTROL
        # LINK_FRAME: PyBullet turns the body-frame wrench into world axes when applied
        link_frame = pb.LINK_FRAME
        manipulator = self.has_manipulator
        substeps = range(self.options.physics_substeps - 1)
        # the state telemetry read (nothing has moved since): the first tick's joint states
        known = self._joints_now
        for _ in range(self.options.ticks_per_period):
            if manipulator:
                # x and the sensor have Bullet limits; y, z and yaw soft stops (body.JointStops)
                if known is None:
                    y, z, yaw, (d, d_rate, *_) = get_joints(body, SOFT_AND_SENSOR, cid)
                else:
                    _, y, z, yaw, (d, d_rate, *_) = known
                    known = None
                q = y[0]
                if q < lo_y or q > hi_y:
                    j_y = f_y + spring(1, q)
                    c = c_y * abs(y[1])
                    damp_y = c if c > floor_n else 0.0
                else:
                    j_y = f_y
                    damp_y = 0.0
                q = z[0]
                if q < lo_z or q > hi_z:
                    j_z = f_z + spring(2, q)
                    c = c_z * abs(z[1])
                    damp_z = c if c > floor_n else 0.0
                else:
                    j_z = f_z
                    damp_z = 0.0
                q = yaw[0]
                if q < lo_yaw or q > hi_yaw:
                    j_yaw = tau + spring(3, q)
                    c = c_yaw * abs(yaw[1])
                    damp_yaw = c if c > floor_n else 0.0
                else:
                    j_yaw = tau
                    damp_yaw = 0.0
                joint_forces = (f_x, j_y, j_z, j_yaw, -k_s * d)
                # dampers as velocity motors: c |v|, never more than stops the joint (module doc)
                c = c_s * abs(d_rate)
                # PyBullet gives a velocity motor the impulse `force * fixedTimeStep`
                # per step; the scale keeps the strength the dampers had when a call
                # was a whole tick (`physics_substeps` steps of fixedTimeStep = tick)
                impulses = (
                    damp_y * damper_scale,
                    damp_z * damper_scale,
                    damp_yaw * damper_scale,
                    (c if c > floor_n else 0.0) * damper_scale,
                )
                set_joints(body, ALL_JOINTS, torque_mode, forces=joint_forces, physicsClientId=cid)
                # a motor keeps its setting: send it only when it changes (a still arm
                # has every damper off, period after period)
                if impulses != self._dampers_set:
                    set_joints(
                        body,
                        SOFT_AND_SENSOR,
                        pb.VELOCITY_CONTROL,
                        targetVelocities=ZERO4,
                        forces=impulses,
                        physicsClientId=cid,
                    )
                    self._dampers_set = impulses
            # PyBullet clears external forces and joint torques after every step: the
            # wrench goes on again before each one, in body axes at the attitude of that
            # step (LINK_FRAME), and the tick's joint forces are held through the tick
            if wrench_on:
                apply_force(body, -1, f_flu, ZERO3, link_frame, cid)
                apply_torque(body, -1, t_flu, link_frame, cid)
            step(cid)
            for _ in substeps:
                if manipulator:
                    set_joints(
                        body, ALL_JOINTS, torque_mode, forces=joint_forces, physicsClientId=cid
                    )
                if wrench_on:
                    apply_force(body, -1, f_flu, ZERO3, link_frame, cid)
                    apply_torque(body, -1, t_flu, link_frame, cid)
                step(cid)
        self._ee_now = self._joints_now = None
        self.time_ns += self.options.period_ns
        self.steps += 1

    def notify_listeners(self) -> None:
        """Call the step listeners (cameras) with the current time."""
        for listener in self.listeners:
            listener(self.time_ns, self)

    # -- state -------------------------------------------------------------

    def vehicle_state(self) -> TrueVehicleState:
        """The vehicle state at the current time, in wire frames (pose read by the pose sensor)."""
        cid = self._cid
        pos_sim, quat_sim = pb.getBasePositionAndOrientation(self.body_id, cid)
        vel, ang = pb.getBaseVelocity(self.body_id, cid)
        pos, quat = self.pose_sensor.read(pos_sim, quat_sim, vel, ang)
        roll, pitch, yaw, m = attitude_ned_and_matrix(quat)
        return TrueVehicleState(
            position_ned_m=_flip(pos),
            velocity_ned_m_s=_flip(vel),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            rate_frd_rad_s=_flip(_rotate_t(m, ang)),
        )

    def ee_state(self) -> EeState:
        """The end-effector relative to the manipulator base, and the sensor's measured force."""
        if self._ee_now is not None:
            return self._ee_now
        home = self.ee_geometry.home_base_m
        if not self.has_manipulator:
            return EeState(home, ZERO3, 0.0, ZERO3)
        joints = pb.getJointStates(self.body_id, ALL_JOINTS, self._cid)
        self._joints_now = joints
        x, y, z, yaw, (d, d_rate, *_) = joints
        # joint positions lead by half a step too: PoseSensor.joint, inlined (100 Hz path)
        h = self.pose_sensor.half_step_s
        vx, vy, vz = x[1], y[1], z[1]
        force = self.manipulator.sensor_force_n(d - d_rate * h, d_rate)
        self._ee_now = EeState(
            (home[0] + (x[0] - vx * h), home[1] + (y[0] - vy * h), home[2] + (z[0] - vz * h)),
            (vx, vy, vz),
            yaw[0] - yaw[1] * h,
            (force, 0.0, 0.0),
        )
        return self._ee_now

    def telemetry(self, on_pose: Callable[[Pose], None] | None = None) -> SimOutput:
        """POSE, OMEGA and MSTATE of the current state, stamped with the simulation time.

        `on_pose` (optional) gets the POSE before the rest is computed.
        """
        v = self.vehicle_state()
        time_ns = self.time_ns
        ticks = time_ns // TICK_WIRE_NS  # ticks_from_ns, inlined
        ts32 = ticks & 0xFFFFFFFF
        x, y, z = v.position_ned_m
        pose = Pose(x, y, z, v.roll_rad, v.pitch_rad, v.yaw_rad, ts32)
        if on_pose is not None:
            on_pose(pose)
        e = self.ee_state()
        omega = self.gyro.measure(v.rate_frd_rad_s, ticks & 0xFFFF)
        px, py, pz = e.position_base_m
        mstate = MState(px, py, pz, e.yaw_rad, e.force_base_n[0], 0.0, 0.0, ts32)
        return SimOutput(time_ns, pose, omega, mstate, v, e)

    def contact_normal_force_n(self, link: int = LINKS.sensor) -> float:
        """Sum of PyBullet's contact normal forces (N) on a link of the vehicle body.

        PyBullet reports a contact impulse divided by the `stepSimulation` time,
        which is one physics step here (the last one), so the report is the force.
        """
        points = self.client.getContactPoints(bodyA=self.body_id, linkIndexA=link)
        return float(sum(p[9] for p in points))

    def total_linear_momentum_nwu(self) -> Vec3:
        """Linear momentum (N s, world NWU) of the vehicle and every manipulator link.

        Bullet updates the velocities at the configuration of the step's
        start and then moves the positions, so the momentum its scheme
        conserves is that of the current velocities at the previous
        configuration (positions and attitude stepped back by h * velocity);
        read at the current configuration it is off by O(h) (1.4e-6 N s after
        0.1 s of a lateral end-effector push at 1 kHz).
        """
        c = self.client
        body = self.body_id
        h = self.options.physics_step_s
        mass_kg = c.getDynamicsInfo(body, -1)[0]
        quat = c.getBasePositionAndOrientation(body)[1]
        vel, ang = c.getBaseVelocity(body)
        total = np.asarray(vel) * mass_kg
        if not self.has_manipulator:
            return (float(total[0]), float(total[1]), float(total[2]))
        r = np.asarray(c.getMatrixFromQuaternion(turn_quat(quat, ang, -h))).reshape(3, 3)
        states = c.getJointStates(body, ALL_JOINTS)
        q = [s[0] - h * s[1] for s in states]
        qd = [s[1] for s in states]
        g = self.ee_geometry
        origin = frames.frd_to_flu(self.vehicle.manipulator.mount_frd_m) + frames.frd_to_flu(
            g.home_base_m
        )
        # link centres of mass and their velocities relative to the vehicle, body FLU: the
        # prismatic axes are FLU +x, -y, -z; the tool turns about +x, on which the discs sit
        x = np.array([1.0, 0.0, 0.0])
        chain = origin + np.array([q[0], -q[1], -q[2]])
        chain_rate = np.array([qd[0], -qd[1], -qd[2]])
        links = (
            (g.carriage_mass_kg, origin + q[0] * x, qd[0] * x),
            (
                g.carriage_mass_kg,
                origin + np.array([q[0], -q[1], 0.0]),
                np.array([qd[0], -qd[1], 0.0]),
            ),
            (g.carriage_mass_kg, chain, chain_rate),
            (g.platform_mass_kg, chain, chain_rate),
            (g.disc_mass_kg, chain + (g.disc_offset_m + q[4]) * x, chain_rate + qd[4] * x),
        )
        first = sum((m * np.asarray(at) for m, at, _ in links), np.zeros(3))
        moving = sum((m * np.asarray(rate) for m, _, rate in links), np.zeros(3))
        total = (
            total
            + sum(m for m, _, _ in links) * np.asarray(vel)
            + np.cross(np.asarray(ang), r @ first)
            + r @ moving
        )
        return (float(total[0]), float(total[1]), float(total[2]))


__all__ = [
    "ENGINE_OFF",
    "PERIOD_NS",
    "EeState",
    "SimOptions",
    "SimOutput",
    "Simulator",
    "StepListener",
    "TrueVehicleState",
    "VehicleCommand",
]
