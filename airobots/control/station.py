"""The ground station's logic, one control period at a time, without sockets.

`StationCore.step(telemetry, pilot)` takes one period's POSE (and OMEGA and
MSTATE when they came) and the pilot's buttons and stick rates, runs the mode
machine, makes the references (sticks in free flight, climb in take-off,
descent in landing, the mission in automatic mode), runs the flight and tool
controllers and returns the packets to send: WRENCH or CINPUTS for the
vehicle, EEFORCE or MINPUTS for the manipulator. `airobots.control.udp`
puts it on the network; tests drive it directly.

Feed-forward into the position loop: the tool's push (its reaction acts on
the vehicle at the tool, so its force and moment), smoothed; while the tool
presses, a PI from the tool's place on its axis to extra push, so the vehicle
keeps the tool mid-travel; with CINPUTS, the vanes' side force that comes with
every torque (aero.py), smoothed, so the slow part of it is not fought by tilt.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from airobots.codecs.packets import (
    CInputs,
    EEForce,
    Joystick,
    MInputs,
    MState,
    Omega,
    Pose,
    Wrench,
)
from airobots.codecs.timestamps import PERIOD_NS, TICK_NS, TimestampUnwrapper
from airobots.control.ee_controller import ToolCommand, ToolController, ToolGoal, ToolReading
from airobots.control.flight_controller import (
    GRAVITY_M_S2,
    BodyCommand,
    FlightController,
    FloatArray,
    Reference,
    VehicleEstimate,
)
from airobots.control.gains import Gains
from airobots.control.modes import Action, FlightMode, ModeMachine, Transition
from airobots.control.sequencer import (
    ACCEL_M_S2,
    Sequencer,
    Setpoint,
    ToolStatus,
    expand_mission,
    planned_path,
    trapezoid,
    trapezoid_duration,
)
from airobots.control.sticks import CENTRED, StickRates, rates_from_joystick
from airobots.errors import ControlError
from airobots.frozen import fast_init
from airobots.models import aero, delta, vec3
from airobots.models.frames import euler_zyx_to_rows, wrap_angle_float
from airobots.models.mission import Mission
from airobots.models.vec3 import Vec3
from airobots.models.vehicle import VehicleParams

if TYPE_CHECKING:
    from airobots.control.haptic import Telemanipulation

PUSH_SMOOTHING_S = 0.15  # time constant of the tool-push feed-forward
SIDE_FORCE_SMOOTHING_S = 0.3  # time constant of the vanes' side-force feed-back (CINPUTS)
MINPUTS_MAX_NM = 3.2767  # MINPUTS: (j - 32768) * 1e-4 N m, j in 0..65535


# a mode's phase name ('free flight'), by identity: an Enum's .value and hash are Python calls
_PHASE_OF_MODE = {id(m): m.value.replace("_", " ") for m in FlightMode}
_LANDING, _FREE_FLIGHT, _TAKE_OFF = FlightMode.LANDING, FlightMode.FREE_FLIGHT, FlightMode.TAKE_OFF
_PRESS = ToolGoal.PRESS


class VehicleOutput(enum.Enum):
    """What the ground station sends the vehicle."""

    WRENCH = "wrench"
    CINPUTS = "cinputs"


class ToolOutput(enum.Enum):
    """What the ground station sends the manipulator."""

    EEFORCE = "eeforce"
    MINPUTS = "minputs"


@fast_init
@dataclass(frozen=True, slots=True)
class ReceivedTelemetry:
    """One control period's telemetry (OMEGA and MSTATE may be missing)."""

    pose: Pose
    omega: Omega | None = None
    mstate: MState | None = None


@fast_init
@dataclass(frozen=True, slots=True)
class PilotInput:
    """What the pilot (a joypad or the mission pilot) asks for this period."""

    buttons: int = 0
    rates: StickRates = CENTRED


def pilot_input(joy: Joystick, gains: Gains) -> PilotInput:
    """What the ground station reads off one JOYSTICK: its buttons and stick rates."""
    return PilotInput(joy.buttons, rates_from_joystick(joy, gains.sticks))


def kick_packets() -> tuple[EEForce, Wrench]:
    """The ground station's lockstep kick: engine-off manipulator and vehicle packets."""
    return EEForce(0.0, 0.0, 0.0, 0.0, 0), Wrench(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0)


@dataclass(frozen=True, slots=True)
class StationConfig:
    """Output kinds and the take-off and landing profile."""

    vehicle_output: VehicleOutput = VehicleOutput.WRENCH
    tool_output: ToolOutput = ToolOutput.EEFORCE
    takeoff_altitude_m: float = 1.0
    climb_speed_mps: float = 0.4
    descent_speed_mps: float = 0.3
    period_ns: int = PERIOD_NS

    @classmethod
    def for_mission(
        cls,
        mission: Mission | None,
        vehicle_output: VehicleOutput = VehicleOutput.WRENCH,
        tool_output: ToolOutput = ToolOutput.EEFORCE,
    ) -> StationConfig:
        """These outputs with `mission`'s take-off and landing profile (None: the defaults)."""
        if mission is None:
            return cls(vehicle_output=vehicle_output, tool_output=tool_output)
        return cls(
            vehicle_output=vehicle_output,
            tool_output=tool_output,
            takeoff_altitude_m=mission.takeoff_altitude_m,
            climb_speed_mps=mission.climb_speed_mps,
            descent_speed_mps=mission.descent_speed_mps,
        )


@fast_init
@dataclass(frozen=True, slots=True)
class StationStep:
    """Everything one period decided: the packets to send and why."""

    time_ns: int
    vehicle_packet: Wrench | CInputs
    tool_packet: EEForce | MInputs
    mode: FlightMode
    phase: str
    reference: Reference
    state: VehicleEstimate
    body: BodyCommand
    tool: ToolCommand
    transition: Transition | None
    takeoff_done: bool
    mission_done: bool


class VerticalProfile:
    """A climb or descent along z (NED, m) at a trapezoidal speed profile."""

    def __init__(self, start_z_m: float, target_z_m: float, speed_mps: float) -> None:
        self.start_z_m, self.target_z_m, self.speed_mps = start_z_m, target_z_m, speed_mps
        self.elapsed_s = 0.0

    def advance(self, dt_s: float) -> tuple[float, float, float]:
        """Move on by `dt_s`; returns (z m, vz m/s, az m/s^2), NED."""
        self.elapsed_s += dt_s
        span = self.target_z_m - self.start_z_m
        s, v, a = trapezoid(abs(span), self.speed_mps, ACCEL_M_S2, self.elapsed_s)
        if s >= abs(span):
            return self.target_z_m, 0.0, 0.0
        sign = 1.0 if span >= 0 else -1.0
        return self.start_z_m + sign * s, sign * v, sign * a

    @property
    def done(self) -> bool:
        """True once the profile has reached its target."""
        span = abs(self.target_z_m - self.start_z_m)
        return self.elapsed_s >= trapezoid_duration(span, self.speed_mps, ACCEL_M_S2)


class StationCore:
    """Modes, references and controllers; one `step` per control period."""

    def __init__(
        self,
        vehicle: VehicleParams,
        gains: Gains,
        mission: Mission | None = None,
        config: StationConfig | None = None,
    ) -> None:
        if config is None:
            config = StationConfig.for_mission(mission)
        self.vehicle = vehicle
        self.gains = gains
        self.mission = mission
        self.config = config
        self.flight = FlightController(
            gains.position,
            gains.attitude,
            vehicle.body.mass_kg,
            vehicle.body.inertia_kg_m2,
            vehicle.aero.thrust_max_n,
        )
        self.tool = ToolController(gains.manipulator, vehicle.manipulator)
        self.geometry = delta.DeltaGeometry.from_params(vehicle.manipulator)
        m = vehicle.manipulator
        tip = vec3.add(
            vec3.add(vec3.vec(m.mount_frd_m), vec3.vec(m.home_base_m)), (m.ee_radius_m, 0.0, 0.0)
        )
        self.tool_tip_frd_m: Vec3 = tip
        self.mount_frd_m: Vec3 = vec3.vec(m.mount_frd_m)
        segments = expand_mission(mission, tip, gains.manipulator.approach_gap_m) if mission else []
        self.sequencer = Sequencer(segments)
        self.modes = ModeMachine()
        self._pose_clock = TimestampUnwrapper(32)
        # set by airobots.control.haptic_io: in free flight a haptic handle drives the tool
        self.teleop: Telemanipulation | None = None
        self._reset_state()

    def _reset_state(self) -> None:
        self.modes.reset()
        self.flight.reset()
        self.tool.reset()
        self.gyro_bias_rad_s: Vec3 = vec3.ZERO
        self.ref_pos_ned_m: Vec3 | None = None
        self.ref_yaw_rad = 0.0
        self.ref_vel_ned_mps: Vec3 = vec3.ZERO
        self.ground_z_ned_m: float | None = None
        self.home_ned_m: Vec3 | None = None
        self._last_pos: Vec3 | None = None
        self._last_rot: vec3.Mat3 | None = None
        self._last_time_ns: int | None = None
        self._touchdown_s = 0.0
        self._takeoff_target_z: float | None = None
        self._vertical: VerticalProfile | None = None
        m = self.vehicle.manipulator
        # start from the tool's weight, which the vehicle carries from the first period
        self._push_base_n: Vec3 = (0.0, 0.0, -m.ee_mass_kg * GRAVITY_M_S2)
        self._side_force_frd_n: Vec3 = vec3.ZERO
        self._centre_integral_n = 0.0
        self._dt_s = self.config.period_ns / 1e9
        self._mission_started = False
        self._gyro_raw: Vec3 = vec3.ZERO
        self._last_tool_reading = self._home_reading()

    # --- estimation -------------------------------------------------------

    def _estimate(self, tel: ReceivedTelemetry, time_ns: int) -> tuple[VehicleEstimate, float]:
        p = tel.pose
        pos = (p.x_m, p.y_m, p.z_m)
        rot = euler_zyx_to_rows(p.roll_rad, p.pitch_rad, p.yaw_rad)
        dt = self.config.period_ns / 1e9
        if self._last_time_ns is not None and time_ns > self._last_time_ns:
            dt = (time_ns - self._last_time_ns) / 1e9
        last = self._last_pos
        vel = vec3.ZERO
        if last is not None:
            vel = ((pos[0] - last[0]) / dt, (pos[1] - last[1]) / dt, (pos[2] - last[2]) / dt)
        if tel.omega is not None:
            scale = self.vehicle.gyro.omega_fs_rad_s / 512.0
            o = tel.omega
            raw = ((o.vx - 512) * scale, (o.vy - 512) * scale, (o.vz - 512) * scale)
            self._gyro_raw = raw
            omega = vec3.sub(raw, self.gyro_bias_rad_s)
        elif self._last_rot is not None:
            e = vec3.skew_vee(self._last_rot, rot)
            omega = (e[0] / (2.0 * dt), e[1] / (2.0 * dt), e[2] / (2.0 * dt))
            self._gyro_raw = omega
        else:
            omega = vec3.ZERO
            self._gyro_raw = omega
        self._last_pos, self._last_rot, self._last_time_ns = pos, rot, time_ns
        return VehicleEstimate(pos, vel, rot, omega), dt

    def _home_reading(self) -> ToolReading:
        """The tool at rest: what is assumed before and between MSTATEs."""
        return ToolReading(vec3.vec(self.vehicle.manipulator.home_base_m), vec3.ZERO, 0.0)

    # --- modes and references -------------------------------------------

    def _hold_here(self, state: VehicleEstimate, yaw: float) -> None:
        self.ref_pos_ned_m = state.pos_ned_m
        self.ref_yaw_rad = yaw
        self.ref_vel_ned_mps = vec3.ZERO

    def _apply(self, transition: Transition | None, state: VehicleEstimate, yaw: float) -> None:
        if transition is None:
            return
        for action in transition.actions:
            if action is Action.GLOBAL_RESET:
                clock = self._pose_clock
                self._reset_state()
                self._pose_clock = clock
                self._hold_here(state, yaw)
            elif action in (Action.RESET_REFERENCES, Action.HOLD_HERE):
                self._hold_here(state, yaw)
            elif action is Action.IMU_RESET:
                self.gyro_bias_rad_s = self._gyro_raw
            elif action is Action.START_TAKE_OFF:
                self._hold_here(state, yaw)
                self.ground_z_ned_m = float(state.pos_ned_m[2])
                if self.home_ned_m is None:
                    self.home_ned_m = state.pos_ned_m
                self._takeoff_target_z = self.ground_z_ned_m - self.config.takeoff_altitude_m
                self._vertical = VerticalProfile(
                    self.ground_z_ned_m, self._takeoff_target_z, self.config.climb_speed_mps
                )
                self.flight.reset()
            elif action is Action.START_LANDING and self.ground_z_ned_m is not None:
                assert self.ref_pos_ned_m is not None
                self._vertical = VerticalProfile(
                    float(self.ref_pos_ned_m[2]), self.ground_z_ned_m, self.config.descent_speed_mps
                )
        if transition.after is FlightMode.IDLE and transition.before is FlightMode.ENGINE_OFF:
            self.ground_z_ned_m = float(state.pos_ned_m[2])
        if transition.after is FlightMode.AUTO and self.mission is not None:
            assert self.ref_pos_ned_m is not None
            if not self._mission_started:
                self.sequencer.restart(self.ref_pos_ned_m, self.ref_yaw_rad)
                self._mission_started = True
            else:
                self.sequencer.resume(self.ref_pos_ned_m, self.ref_yaw_rad)

    def _touched_down(self, state: VehicleEstimate, dt: float) -> bool:
        if self.modes.mode is not FlightMode.LANDING or self.ground_z_ned_m is None:
            self._touchdown_s = 0.0
            return False
        g = self.gains.ground
        assert self.ref_pos_ned_m is not None
        down = (
            self._vertical is not None
            and self._vertical.done
            and abs(state.pos_ned_m[2] - self.ground_z_ned_m) < g.touchdown_height_m
            and abs(state.vel_ned_mps[2]) < g.touchdown_speed_mps
        )
        self._touchdown_s = self._touchdown_s + dt if down else 0.0
        return self._touchdown_s >= g.touchdown_time_s

    def _references(self, state: VehicleEstimate, pilot: PilotInput, dt: float) -> Setpoint:
        mode = self.modes.mode
        assert self.ref_pos_ned_m is not None
        hold = ToolGoal.HOME
        phase = _PHASE_OF_MODE[id(mode)]
        if mode in (FlightMode.TAKE_OFF, FlightMode.LANDING) and self._vertical is not None:
            z, vz, az = self._vertical.advance(dt)
            self.ref_pos_ned_m = (self.ref_pos_ned_m[0], self.ref_pos_ned_m[1], z)
            self.ref_vel_ned_mps = (0.0, 0.0, vz)
            ref = Reference(
                self.ref_pos_ned_m, self.ref_vel_ned_mps, (0.0, 0.0, az), self.ref_yaw_rad
            )
            return Setpoint(ref, hold, 0.0, phase)
        if mode is FlightMode.AUTO and self.sequencer.segments:
            reading = self._last_tool_reading
            status = ToolStatus(self.tool.in_contact, float(reading.force_base_n[0]))
            sp = self.sequencer.update(dt, status)
            self.ref_pos_ned_m = sp.reference.pos_ned_m
            self.ref_yaw_rad = sp.reference.yaw_rad
            self.ref_vel_ned_mps = sp.reference.vel_ned_mps
            return sp
        if mode in (FlightMode.FREE_FLIGHT, FlightMode.AUTO):
            vel = pilot.rates.velocity_ned_mps(self.ref_yaw_rad)
            self.ref_pos_ned_m = vec3.add(self.ref_pos_ned_m, vec3.scale(vel, dt))
            self.ref_yaw_rad = wrap_angle_float(self.ref_yaw_rad + pilot.rates.yaw_rate_rad_s * dt)
            self.ref_vel_ned_mps = vel
            return Setpoint(self._ref(), hold, 0.0, phase)
        # on the ground: the references follow the vehicle
        self.ref_vel_ned_mps = vec3.ZERO
        return Setpoint(self._ref(), hold, 0.0, phase)

    def _centring_force_n(self, pressing: bool, dt: float) -> float:
        """Extra forward push (N, along the tool axis) that keeps the tool mid-way along
        its travel while it presses: the tool's position on its axis measures how far
        the vehicle is from the wall, so this is a PI on that distance through the push
        (the position loop alone is too soft for the tool's few centimetres of travel)."""
        m = self.vehicle.manipulator
        g = self.gains.manipulator
        if not pressing:
            # unwind once the tool is home
            step = min(abs(self._centre_integral_n), g.centring_unwind_n_s * dt)
            self._centre_integral_n -= step if self._centre_integral_n > 0 else -step
            return self._centre_integral_n
        middle = 0.5 * (m.workspace_x_min_m + m.workspace_x_max_m)
        error = float(self._last_tool_reading.pos_base_m[0]) - middle  # > 0: too far off
        limit = g.centring_limit_n
        self._centre_integral_n = min(
            max(self._centre_integral_n + g.centring_integral_n_m_s * error * dt, -limit), limit
        )
        return min(max(self._centre_integral_n + g.centring_stiffness_n_m * error, -limit), limit)

    def _ref(self) -> Reference:
        assert self.ref_pos_ned_m is not None
        return Reference(self.ref_pos_ned_m, self.ref_vel_ned_mps, vec3.ZERO, self.ref_yaw_rad)

    # --- one period -------------------------------------------------------

    def step(self, tel: ReceivedTelemetry, pilot: PilotInput) -> StationStep:
        """One control period: telemetry and pilot input in, packets out."""
        # the small helpers of this 100 Hz path are written out here with their
        # attributes in locals (the same operations in the same order)
        pose = tel.pose
        time_ns = self._pose_clock.unwrap_ns(pose.timestamp)
        state, dt = self._estimate(tel, time_ns)
        self._dt_s = dt
        yaw = pose.yaw_rad
        if self.ref_pos_ned_m is None:
            self._hold_here(state, yaw)
        m = tel.mstate
        if m is None:
            reading = self._home_reading()
        else:
            reading = ToolReading((m.px_m, m.py_m, m.pz_m), (m.fx_n, m.fy_n, m.fz_n), m.yaw_rad)
        self._last_tool_reading = reading
        modes = self.modes
        if modes.mode is _LANDING:
            touched = self._touched_down(state, dt)
        else:  # _touched_down's first branch
            self._touchdown_s = 0.0
            touched = False
        transition = modes.update(pilot.buttons, touched)
        if transition is not None:
            self._apply(transition, state, yaw)
        mode = modes.mode
        airborne = mode.airborne
        if not airborne:
            self._hold_here(state, yaw)
            self.flight.reset()
        setpoint = self._references(state, pilot, dt)
        rot = state.rot_ned_frd
        r2 = rot[2]
        gravity_base = (r2[0] * GRAVITY_M_S2, r2[1] * GRAVITY_M_S2, r2[2] * GRAVITY_M_S2)
        tool_cmd = self.tool.update(
            reading, setpoint.tool_goal, setpoint.force_goal_n, gravity_base, dt
        )
        # a haptic handle drives the tool in free flight (airobots.control.haptic)
        teleop = self.teleop if mode is _FREE_FLIGHT else None
        teleop = teleop if teleop is not None and teleop.active else None
        if teleop is not None:
            tool_cmd = teleop.command(reading, tool_cmd, gravity_base, dt)
        if airborne:
            # the tool's push comes back on the vehicle, at the tool: make that force
            # and its moment about the CoM on top of the rest. Smoothed: the tool's
            # own fast PD transients average out, and fed through the vanes (which
            # make a side force with every torque) they would shake the vehicle.
            k = dt / (dt + PUSH_SMOOTHING_S)
            push, tool_f = self._push_base_n, tool_cmd.force_base_n
            p0 = push[0] + k * (tool_f[0] - push[0])
            p1 = push[1] + k * (tool_f[1] - push[1])
            p2 = push[2] + k * (tool_f[2] - push[2])
            self._push_base_n = (p0, p1, p2)
            pressing = (setpoint.tool_goal is _PRESS or teleop is not None) and (
                tool_cmd.in_contact
            )
            centring = self._centring_force_n(pressing, dt)
            side = self._side_force_frd_n
            # rot @ ((push + (centring, 0, 0)) - side)
            v0, v1, v2 = (p0 + centring) - side[0], (p1 + 0.0) - side[1], (p2 + 0.0) - side[2]
            r0, r1 = rot[0], rot[1]
            push_ned = (
                r0[0] * v0 + r0[1] * v1 + r0[2] * v2,
                r1[0] * v0 + r1[1] * v1 + r1[2] * v2,
                r2[0] * v0 + r2[1] * v1 + r2[2] * v2,
            )
            mount, at = self.mount_frd_m, vec3.vec(reading.pos_base_m)
            l0, l1, l2 = mount[0] + at[0], mount[1] + at[1], mount[2] + at[2]
            moment_frd = (l1 * p2 - l2 * p1, l2 * p0 - l0 * p2, l0 * p1 - l1 * p0)
            body = self.flight.update(state, setpoint.reference, dt, push_ned, moment_frd)
        else:
            idle = self.gains.ground.idle_thrust_fraction if mode.engine_on else 0.0
            body = BodyCommand(idle * self.vehicle.hover_thrust_n, vec3.ZERO, vec3.IDENTITY)
        ticks = (time_ns // TICK_NS) % (1 << 32)  # ticks_from_ns(time_ns, 32)
        vehicle_packet = self._vehicle_packet(body, pilot.buttons, ticks)
        tool_packet = self._tool_packet(tool_cmd, ticks)
        takeoff_done = (
            mode is _TAKE_OFF
            and self._takeoff_target_z is not None
            and self.ref_pos_ned_m is not None
            and self._vertical is not None
            and self._vertical.done
            and abs(state.pos_ned_m[2] - self._takeoff_target_z)
            < self.gains.ground.takeoff_tolerance_m
            and abs(state.vel_ned_mps[2]) < 0.1
        )
        return StationStep(
            time_ns,
            vehicle_packet,
            tool_packet,
            mode,
            setpoint.phase,
            setpoint.reference,
            state,
            body,
            tool_cmd,
            transition,
            bool(takeoff_done),
            self.sequencer.done and self._mission_started,
        )

    def _vehicle_packet(self, body: BodyCommand, buttons: int, ticks: int) -> Wrench | CInputs:
        if self.config.vehicle_output is VehicleOutput.WRENCH:
            f = body.force_frd_n
            t = body.torque_frd_nm
            return Wrench(
                float(f[0]),
                float(f[1]),
                float(f[2]),
                float(t[0]),
                float(t[1]),
                float(t[2]),
                buttons,
                ticks,
            )
        thrust, alphas = aero.allocate_floats(body.force_frd_n, body.torque_frd_nm, self.vehicle)
        servos = aero.inputs_to_servos(thrust, alphas, self.vehicle)
        # the vanes' side force that comes with the torque (aero.py): expected, slowly
        # varying part fed back into the position loop next period
        force, _ = aero.cinputs_wrench_vec3(servos, self.vehicle)
        k = self._dt_s / (self._dt_s + SIDE_FORCE_SMOOTHING_S)
        old = self._side_force_frd_n
        self._side_force_frd_n = (
            old[0] + k * (force[0] - old[0]),
            old[1] + k * (force[1] - old[1]),
            old[2] + k * (0.0 - old[2]),
        )
        # nine ints from inputs_to_servos: what from_servos would check and convert
        return CInputs(*servos, ticks & 0xFFFF)  # type: ignore[call-arg]

    def _tool_packet(self, cmd: ToolCommand, ticks: int) -> EEForce | MInputs:
        f = cmd.force_base_n
        if self.config.tool_output is ToolOutput.EEFORCE:
            return EEForce(float(f[0]), float(f[1]), float(f[2]), cmd.tau_tool_nm, ticks)
        p = delta.clamp_to_workspace_float(self._last_tool_reading.pos_base_m, self.geometry)
        try:
            tau = delta.torques_at_position(p, f, self.geometry)
        except delta.DeltaSingularError as err:
            raise ControlError(f"cannot map the tool force to joint torques: {err}") from err
        lim = MINPUTS_MAX_NM
        return MInputs(
            min(max(tau[0], -lim), lim),  # vec3.clip, inlined
            min(max(tau[1], -lim), lim),
            min(max(tau[2], -lim), lim),
            min(max(cmd.tau_tool_nm, -lim), lim),
            ticks & 0xFFFF,
        )

    def planned_path_ned_m(self) -> FloatArray:
        """The mission's planned CoM path (N, 3), NED, m, from where the take-off started."""
        if self.mission is None:
            return np.zeros((0, 3))
        home = self.home_ned_m
        if home is None:
            home = vec3.vec(self.vehicle.start_position_ned_m)
        return planned_path(
            self.sequencer.segments, home, self.config.takeoff_altitude_m, self.mission.land
        )
