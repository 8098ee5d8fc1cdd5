"""The DFMAV's aerodynamic wrench: the seed's equations (2)-(3), and its inverse.

Model, body frame FRD at the centre of mass:

- The fan gives thrust `T` along -z (up), on the duct axis through the CoM.
- Vane i (i = 1..8) sits at azimuth `psi_i` about the duct axis (default
  `(i-1) * 45 deg`, from +x toward +y), at
  `r_i = (R_v cos psi_i, R_v sin psi_i, h_v)`, `h_v > 0`: the vanes sit at the
  duct exit, below the CoM.
- Its lift is tangential and scales with the thrust, because the vane works
  in the fan's slipstream (dynamic pressure ~ T / A_duct):
  `f_i = k_L * T * alpha_i * t_i`, `t_i = (-sin psi_i, cos psi_i, 0)`.
- Its drag reduces the thrust: `d_i = k_D * T * alpha_i^2`, along +z.
- Force  `F   = (0, 0, -T) + sum_i (f_i + d_i e_z)`
- Torque `tau = sum_i r_i x (f_i + d_i e_z) + (0, 0, c_fan * T)`, where the
  fan reaction torque coefficient `c_fan` is 0 by default (counter-rotating
  stator vanes cancel it).

Consequences (checked by hand in the tests): neutral vanes give pure thrust;
opposite vanes i, i+4 at equal alpha give a pure yaw torque `2 R_v k_L T alpha`
(and a drag `2 k_D T alpha^2` along +z); all eight at equal alpha give the yaw
torque `8 R_v k_L T alpha`.

What the vanes cannot do: since every lift force lies in the duct's exit
plane, `h_v` below the CoM, the lift part of the wrench always satisfies
`tau_x = -h_v F_y` and `tau_y = h_v F_x`. A roll or pitch torque therefore
comes with a lateral force, and a lateral force cannot be made without a
roll/pitch torque: a vane-steered ducted fan translates by tilting, like a
helicopter. `allocate` honours the torque first and returns whatever lateral
force follows.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from airobots.models import vec3
from airobots.models.vec3 import Vec3
from airobots.models.vehicle import AeroParams, VehicleParams

FloatArray = NDArray[np.float64]

SERVO_COUNT = 9
_ALLOC_MAX_ITERATIONS = 100  # drag is second order in alpha: the fixed point converges fast
_ALLOC_TOL_RAD = 1e-14


def servo_to_inputs(servos: Sequence[int], params: VehicleParams) -> tuple[float, FloatArray]:
    """CINPUTS counts (Servo1..9) -> `(thrust_n, alphas_rad (8,))`.

    Raises ValueError if there are not nine counts or one is outside 0..full.
    """
    thrust, alphas = servo_inputs(servos, params)
    return thrust, np.array(alphas)


def servo_inputs(servos: Sequence[int], params: VehicleParams) -> tuple[float, tuple[float, ...]]:
    """`servo_to_inputs` on plain floats, for the 100 Hz path (see _VaneMaps).

    `alpha_i = (s_i - centre) / centre * alpha_max`, `T = s_9 / full * T_max` (PROTOCOL.md).
    Raises ValueError if there are not nine counts or one is outside 0..full.
    """
    sv = params.servo
    if len(servos) != SERVO_COUNT:
        raise ValueError(f"CINPUTS needs {SERVO_COUNT} servo counts, got {len(servos)}")
    full = sv.count_full
    if min(servos) < 0 or max(servos) > full:
        raise ValueError(f"servo counts must lie in 0..{full}, got {list(servos)}")
    centre, a_max = float(sv.count_centre), sv.alpha_max_rad
    s0, s1, s2, s3, s4, s5, s6, s7, s8 = (float(c) for c in servos)
    alphas = (
        (s0 - centre) / centre * a_max,
        (s1 - centre) / centre * a_max,
        (s2 - centre) / centre * a_max,
        (s3 - centre) / centre * a_max,
        (s4 - centre) / centre * a_max,
        (s5 - centre) / centre * a_max,
        (s6 - centre) / centre * a_max,
        (s7 - centre) / centre * a_max,
    )
    return s8 / full * params.aero.thrust_max_n, alphas


def _round_half_up(x: float) -> int:
    return math.floor(x + 0.5)


def _eight(alphas_rad: ArrayLike) -> tuple[float, ...]:
    a = np.asarray(alphas_rad, dtype=np.float64)
    if a.shape != (8,):
        raise ValueError(f"expected 8 vane angles, got shape {a.shape}")
    return tuple(float(x) for x in a)


def inputs_to_servos(
    thrust_n: float, alphas_rad: ArrayLike, params: VehicleParams
) -> tuple[int, ...]:
    """`(thrust_n, alphas_rad (8,))` -> nine CINPUTS counts, rounded to the nearest
    count and clamped to 0..full (so thrust is clamped to [0, T_max] and every
    vane to +-alpha_max)."""
    a = alphas_rad if type(alphas_rad) is tuple and len(alphas_rad) == 8 else _eight(alphas_rad)
    sv = params.servo
    centre, a_max, full, floor = sv.count_centre, sv.alpha_max_rad, sv.count_full, math.floor
    # _round_half_up inlined
    counts = [min(max(floor(centre * (1.0 + float(ai) / a_max) + 0.5), 0), full) for ai in a]
    fan = _round_half_up(thrust_n / params.aero.thrust_max_n * full)
    counts.append(min(max(fan, 0), full))
    return tuple(counts)


Rows = tuple[tuple[float, ...], ...]


@dataclass(frozen=True, slots=True)
class _VaneMaps:
    """Per-vehicle constant matrices, computed once per AeroParams.

    The 100 Hz paths use the row tuples (`*_rows`): plain-float sums in a fixed
    order, so the wrench's bits do not depend on the CPU's BLAS kernel.
    """

    positions: FloatArray  # r_i (8, 3)
    lift_force: FloatArray  # (3, 8), per unit T * alpha
    lift_torque: FloatArray  # (3, 8), per unit T * alpha
    drag_torque: FloatArray  # (3, 8), per unit drag d_i: r_i x e_z
    lift_torque_pinv: FloatArray  # (8, 3)
    null: FloatArray  # (8, k), null space of lift_torque
    lateral_pinv: FloatArray  # (k, 2), fits lateral lift force within that null space
    lift_force_rows: Rows
    lift_torque_rows: Rows
    drag_torque_rows: Rows
    pinv_rows: Rows
    lateral_rows: Rows | None  # (null @ lateral_pinv) (8, 2); None when it is zero


def _row_tuples(m: FloatArray) -> Rows:
    return tuple(tuple(float(x) for x in row) for row in m)


def _full_row_rank_pinv(m: FloatArray, atol: float) -> FloatArray | None:
    """m^T (m m^T)^-1 for a (3, n) map of full row rank, in plain floats (None otherwise).

    The same matrix as the SVD pseudo-inverse, computed in a fixed order, so it
    is the same to the bit on any CPU (LAPACK's SVD is not).
    """
    _, s, _ = np.linalg.svd(m)  # only to decide the rank, far from the tolerance
    if m.shape[0] != 3 or s.size < 3 or s[2] <= atol:
        return None
    rows = _row_tuples(m)
    g = [
        [sum(a * b for a, b in zip(rows[i], rows[j], strict=True)) for j in range(3)]
        for i in range(3)
    ]
    cof = [
        [
            g[(i + 1) % 3][(j + 1) % 3] * g[(i + 2) % 3][(j + 2) % 3]
            - g[(i + 1) % 3][(j + 2) % 3] * g[(i + 2) % 3][(j + 1) % 3]
            for j in range(3)
        ]
        for i in range(3)
    ]
    det = g[0][0] * cof[0][0] + g[0][1] * cof[0][1] + g[0][2] * cof[0][2]
    inv = [[cof[j][i] / det for j in range(3)] for i in range(3)]  # adjugate / det
    n = m.shape[1]
    return np.array(
        [[sum(rows[k][c] * inv[k][j] for k in range(3)) for j in range(3)] for c in range(n)]
    )


@functools.lru_cache(maxsize=16)
def _maps(aero: AeroParams) -> _VaneMaps:
    r = aero.vane_positions_frd_m
    t = aero.vane_lift_dirs_frd
    k_l = aero.vane_lift_slope_per_rad
    lift_torque = np.cross(r, k_l * t).T
    tol = 1e-9 * k_l * max(aero.vane_radius_m, 1.0)
    null = _null_space(lift_torque)
    lift_force = (k_l * t).T
    pinv = _full_row_rank_pinv(lift_torque, tol)
    lateral = _pinv(lift_force[:2] @ null, tol)
    maps = _VaneMaps(
        positions=r,
        lift_force=lift_force,
        lift_torque=lift_torque,
        drag_torque=np.cross(r, np.array([0.0, 0.0, 1.0])).T,
        lift_torque_pinv=_pinv(lift_torque, tol) if pinv is None else pinv,
        null=null,
        lateral_pinv=lateral,
        lift_force_rows=(),
        lift_torque_rows=(),
        drag_torque_rows=(),
        pinv_rows=(),
        lateral_rows=None,
    )
    lateral_map = null @ lateral if null.shape[1] > 0 else np.zeros((8, 2))
    maps = dataclasses.replace(
        maps,
        lift_force_rows=_row_tuples(maps.lift_force),
        lift_torque_rows=_row_tuples(maps.lift_torque),
        drag_torque_rows=_row_tuples(maps.drag_torque),
        pinv_rows=_row_tuples(maps.lift_torque_pinv),
        # coplanar vanes (the default): exactly zero, the lateral fit is skipped
        lateral_rows=_row_tuples(lateral_map) if np.any(lateral_map) else None,
    )
    for arr in (maps.positions, maps.lift_force, maps.lift_torque, maps.drag_torque):
        arr.setflags(write=False)
    return maps


_LAST_MAPS: list[tuple[AeroParams, _VaneMaps]] = []  # the last vehicle's, by identity


def _maps_of(aero: AeroParams) -> _VaneMaps:
    """`_maps(aero)` without hashing the whole AeroParams a call (the 100 Hz path asks for
    the same vehicle's maps every period; `_maps`' cache hashes every field)."""
    for last_aero, maps in _LAST_MAPS[-1:]:  # one read: threads share it
        if last_aero is aero:
            return maps
    maps = _maps(aero)
    _LAST_MAPS[:] = [(aero, maps)]
    return maps


def _row_dot(row: tuple[float, ...], v: Sequence[float]) -> float:
    """Sum of row[i] * v[i], left to right."""
    if len(row) == 8 and len(v) == 8:  # the vanes: the same sum, written out
        r0, r1, r2, r3, r4, r5, r6, r7 = row
        v0, v1, v2, v3, v4, v5, v6, v7 = v
        return 0.0 + r0 * v0 + r1 * v1 + r2 * v2 + r3 * v3 + r4 * v4 + r5 * v5 + r6 * v6 + r7 * v7
    total = 0.0
    for a, b in zip(row, v, strict=True):
        total += a * b
    return total


def body_wrench(
    thrust_n: float, alphas_rad: ArrayLike, params: VehicleParams
) -> tuple[FloatArray, FloatArray]:
    """Aerodynamic `(force_frd_n (3,), torque_frd_nm (3,))` about the CoM from the fan
    thrust in N and the eight vane angles in rad (the seed's equations (2)-(3))."""
    force, torque = body_wrench_vec3(thrust_n, alphas_rad, params)
    return np.array(force), np.array(torque)


def body_wrench_vec3(
    thrust_n: float, alphas_rad: ArrayLike, params: VehicleParams
) -> tuple[Vec3, Vec3]:
    """`body_wrench` as 3-tuples of plain floats, for the 100 Hz path.

    Every sum is over the eight vanes left to right from 0.0 (written out: a
    loop or `_row_dot` a row was most of the call); the drag's force is along z
    only, so x and y add its 0.0 (which keeps a -0.0 from the lift at +0.0).
    """
    a = alphas_rad if type(alphas_rad) is tuple and len(alphas_rad) == 8 else _eight(alphas_rad)
    maps = _maps_of(params.aero)
    x0, x1, x2, x3, x4, x5, x6, x7 = a
    k = params.aero.vane_drag_coeff_per_rad2 * thrust_n
    d0, d1, d2, d3 = k * x0 * x0, k * x1 * x1, k * x2 * x2, k * x3 * x3  # along +z
    d4, d5, d6, d7 = k * x4 * x4, k * x5 * x5, k * x6 * x6, k * x7 * x7
    drag_z = 0.0 + d0 + d1 + d2 + d3 + d4 + d5 + d6 + d7
    lf, lt, dt = maps.lift_force_rows, maps.lift_torque_rows, maps.drag_torque_rows

    def lift(r: tuple[float, ...]) -> float:
        return (
            0.0
            + r[0] * x0
            + r[1] * x1
            + r[2] * x2
            + r[3] * x3
            + r[4] * x4
            + r[5] * x5
            + r[6] * x6
            + r[7] * x7
        )

    def drag(r: tuple[float, ...]) -> float:
        return (
            0.0
            + r[0] * d0
            + r[1] * d1
            + r[2] * d2
            + r[3] * d3
            + r[4] * d4
            + r[5] * d5
            + r[6] * d6
            + r[7] * d7
        )

    force = (
        thrust_n * lift(lf[0]) + 0.0,
        thrust_n * lift(lf[1]) + 0.0,
        (-thrust_n + thrust_n * lift(lf[2])) + drag_z,
    )
    torque = (
        thrust_n * lift(lt[0]) + drag(dt[0]),
        thrust_n * lift(lt[1]) + drag(dt[1]),
        thrust_n * lift(lt[2]) + drag(dt[2]) + params.aero.fan_torque_per_thrust_m * thrust_n,
    )
    return force, torque


def cinputs_wrench(servos: Sequence[int], params: VehicleParams) -> tuple[FloatArray, FloatArray]:
    """`(force_frd_n (3,), torque_frd_nm (3,))` of nine CINPUTS servo counts."""
    force, torque = cinputs_wrench_vec3(servos, params)
    return np.array(force), np.array(torque)


# the last CINPUTS wrench: in one process the station (for its side-force estimate) and
# the simulator ask for the same packet's wrench in turn
_LAST_CINPUTS: list[tuple[tuple[int, ...], VehicleParams, tuple[Vec3, Vec3]]] = []


def cinputs_wrench_vec3(servos: Sequence[int], params: VehicleParams) -> tuple[Vec3, Vec3]:
    """`cinputs_wrench` as 3-tuples of plain floats, for the 100 Hz path."""
    key = tuple(servos)
    for last_key, last_params, wrench in _LAST_CINPUTS[-1:]:  # one read: threads share it
        if last_params is params and last_key == key:
            return wrench
    thrust, alphas = servo_inputs(servos, params)
    wrench = body_wrench_vec3(thrust, alphas, params)
    _LAST_CINPUTS[:] = [(key, params, wrench)]
    return wrench


def _pinv(m: FloatArray, atol: float) -> FloatArray:
    """Pseudo-inverse dropping singular values below `atol` (absolute, so that a
    map that is zero up to rounding inverts to zero rather than to noise)."""
    u, s, vt = np.linalg.svd(m, full_matrices=False)
    inv = np.where(s > atol, 1.0 / np.where(s > atol, s, 1.0), 0.0)
    return np.asarray((vt.T * inv) @ u.T)


def allocate(
    force_frd_n: ArrayLike, torque_frd_nm: ArrayLike, params: VehicleParams
) -> tuple[float, FloatArray]:
    """`allocate_floats` with the vane angles as an array (8,)."""
    thrust, alphas = allocate_floats(force_frd_n, torque_frd_nm, params)
    return thrust, np.array(alphas)


def allocate_floats(
    force_frd_n: ArrayLike, torque_frd_nm: ArrayLike, params: VehicleParams
) -> tuple[float, tuple[float, ...]]:
    """Inverse of `body_wrench`: `(thrust_n, alphas_rad (8,))` for a wanted wrench.

    Thrust comes from -F_z, corrected for the vanes' drag; the vane angles are
    the minimum-norm least-squares solution of the linear lift map for the
    torque (drag torque and fan reaction torque subtracted), then, in the
    torque map's null space, as much of the lateral force as fits (with the
    default coplanar vanes: none, see the module docstring). Thrust is clamped
    to [0, T_max]; if a vane would pass +-alpha_max, all angles are scaled
    down together, which keeps the torque's direction. Zero thrust leaves
    the vanes neutral (no slipstream, no authority). Plain floats (see _VaneMaps).
    """
    f = vec3.vec(force_frd_n) if type(force_frd_n) is tuple else vec3.vec(np.ravel(force_frd_n))
    tau = (
        vec3.vec(torque_frd_nm)
        if type(torque_frd_nm) is tuple
        else vec3.vec(np.ravel(torque_frd_nm))
    )
    t_max = params.aero.thrust_max_n
    a_max = params.servo.alpha_max_rad
    k_d = params.aero.vane_drag_coeff_per_rad2
    fan = params.aero.fan_torque_per_thrust_m
    maps = _maps_of(params.aero)
    pinv, lateral, lf = maps.pinv_rows, maps.lateral_rows, maps.lift_force_rows
    if lateral is None:  # coplanar vanes (the default): the same iteration, written out
        return _allocate_coplanar(f[2], tau, t_max, a_max, k_d, fan, maps)
    t0, t1, t2 = tau
    # the eight vanes' drag-torque rows, as locals for the sums written out below
    drag_x, drag_y, drag_z = maps.drag_torque_rows
    p0, p1, p2, p3, p4, p5, p6, p7 = drag_x
    q0, q1, q2, q3, q4, q5, q6, q7 = drag_y
    r0, r1, r2, r3, r4, r5, r6, r7 = drag_z
    alphas: tuple[float, ...] = (0.0,) * 8
    thrust = 0.0
    for _ in range(_ALLOC_MAX_ITERATIONS):
        # every sum left to right from 0.0, as the loops and _row_dot they replace
        x0, x1, x2, x3, x4, x5, x6, x7 = alphas
        sq = 0.0 + x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3 + x4 * x4 + x5 * x5 + x6 * x6 + x7 * x7
        loss = 1.0 - k_d * sq
        thrust = min(max(-f[2] / loss if loss > 0.0 else t_max, 0.0), t_max)
        if thrust <= 0.0:
            return 0.0, (0.0,) * 8
        # the drag torque of _drag_wrench, inlined (its force is not needed here)
        k = k_d * thrust
        d0, d1, d2, d3 = k * x0 * x0, k * x1 * x1, k * x2 * x2, k * x3 * x3
        d4, d5, d6, d7 = k * x4 * x4, k * x5 * x5, k * x6 * x6, k * x7 * x7
        l0 = t0 - (
            0.0 + p0 * d0 + p1 * d1 + p2 * d2 + p3 * d3 + p4 * d4 + p5 * d5 + p6 * d6 + p7 * d7
        )
        l1 = t1 - (
            0.0 + q0 * d0 + q1 * d1 + q2 * d2 + q3 * d3 + q4 * d4 + q5 * d5 + q6 * d6 + q7 * d7
        )
        l2 = (
            t2
            - (0.0 + r0 * d0 + r1 * d1 + r2 * d2 + r3 * d3 + r4 * d4 + r5 * d5 + r6 * d6 + r7 * d7)
            - fan * thrust
        )
        # lift = T * map @ alpha: solve for alpha at this thrust (_row_dot, written out)
        a = [(0.0 + r[0] * l0 + r[1] * l1 + r[2] * l2) / thrust for r in pinv]
        if lateral is not None:
            residual = (
                f[0] - thrust * _row_dot(lf[0], a),
                f[1] - thrust * _row_dot(lf[1], a),
            )
            a = [x + _row_dot(row, residual) / thrust for x, row in zip(a, lateral, strict=True)]
        peak = max(map(abs, a))
        if peak > a_max:
            k = a_max / peak
            a = [x * k for x in a]
        converged = max(map(abs, map(operator.sub, a, alphas))) <= _ALLOC_TOL_RAD
        alphas = tuple(a)
        if converged:
            break
    return thrust, alphas


def _allocate_coplanar(
    fz: float, tau: Vec3, t_max: float, a_max: float, k_d: float, fan: float, maps: _VaneMaps
) -> tuple[float, tuple[float, ...]]:
    """`allocate_floats`' fixed point without the lateral fit (no null space to fill),
    every loop and `map` of it written out for the eight vanes: the same operations on
    the same values in the same order, so the same bits, in a third of the time (the
    iteration runs ~8 times a CINPUTS period)."""
    t0, t1, t2 = tau
    p0, p1, p2, p3, p4, p5, p6, p7 = maps.drag_torque_rows[0]
    q0, q1, q2, q3, q4, q5, q6, q7 = maps.drag_torque_rows[1]
    r0, r1, r2, r3, r4, r5, r6, r7 = maps.drag_torque_rows[2]
    (u00, u01, u02), (u10, u11, u12), (u20, u21, u22), (u30, u31, u32) = maps.pinv_rows[:4]
    (u40, u41, u42), (u50, u51, u52), (u60, u61, u62), (u70, u71, u72) = maps.pinv_rows[4:]
    tol, neg_tol = _ALLOC_TOL_RAD, -_ALLOC_TOL_RAD
    x0 = x1 = x2 = x3 = x4 = x5 = x6 = x7 = 0.0
    thrust = 0.0
    for n in range(_ALLOC_MAX_ITERATIONS):
        if n == 0:
            # from neutral vanes: no drag, so the sums below are exactly 0.0, loss is
            # exactly 1.0, and t - 0.0 is t (also for -0.0)
            thrust = min(max(-fz / 1.0, 0.0), t_max)
            if thrust <= 0.0:
                return 0.0, (0.0,) * 8
            l0, l1, l2 = t0, t1, t2 - fan * thrust
        else:
            sq = 0.0 + x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3 + x4 * x4 + x5 * x5 + x6 * x6
            sq += x7 * x7
            loss = 1.0 - k_d * sq
            thrust = min(max(-fz / loss if loss > 0.0 else t_max, 0.0), t_max)
            if thrust <= 0.0:
                return 0.0, (0.0,) * 8
            k = k_d * thrust
            d0, d1, d2, d3 = k * x0 * x0, k * x1 * x1, k * x2 * x2, k * x3 * x3
            d4, d5, d6, d7 = k * x4 * x4, k * x5 * x5, k * x6 * x6, k * x7 * x7
            l0 = t0 - (
                0.0 + p0 * d0 + p1 * d1 + p2 * d2 + p3 * d3 + p4 * d4 + p5 * d5 + p6 * d6 + p7 * d7
            )
            l1 = t1 - (
                0.0 + q0 * d0 + q1 * d1 + q2 * d2 + q3 * d3 + q4 * d4 + q5 * d5 + q6 * d6 + q7 * d7
            )
            l2 = (
                t2
                - (
                    0.0
                    + r0 * d0
                    + r1 * d1
                    + r2 * d2
                    + r3 * d3
                    + r4 * d4
                    + r5 * d5
                    + r6 * d6
                    + r7 * d7
                )
                - fan * thrust
            )
        a0 = (0.0 + u00 * l0 + u01 * l1 + u02 * l2) / thrust
        a1 = (0.0 + u10 * l0 + u11 * l1 + u12 * l2) / thrust
        a2 = (0.0 + u20 * l0 + u21 * l1 + u22 * l2) / thrust
        a3 = (0.0 + u30 * l0 + u31 * l1 + u32 * l2) / thrust
        a4 = (0.0 + u40 * l0 + u41 * l1 + u42 * l2) / thrust
        a5 = (0.0 + u50 * l0 + u51 * l1 + u52 * l2) / thrust
        a6 = (0.0 + u60 * l0 + u61 * l1 + u62 * l2) / thrust
        a7 = (0.0 + u70 * l0 + u71 * l1 + u72 * l2) / thrust
        # max(map(abs, a)) > a_max, by comparisons (the peak is needed only then)
        if not (
            -a_max <= a0 <= a_max
            and -a_max <= a1 <= a_max
            and -a_max <= a2 <= a_max
            and -a_max <= a3 <= a_max
            and -a_max <= a4 <= a_max
            and -a_max <= a5 <= a_max
            and -a_max <= a6 <= a_max
            and -a_max <= a7 <= a_max
        ):
            peak = max(abs(a0), abs(a1), abs(a2), abs(a3), abs(a4), abs(a5), abs(a6), abs(a7))
            if peak > a_max:
                k = a_max / peak
                a0, a1, a2, a3, a4 = a0 * k, a1 * k, a2 * k, a3 * k, a4 * k
                a5, a6, a7 = a5 * k, a6 * k, a7 * k
        # max(|a - x|) <= tol, by comparisons
        converged = (
            neg_tol <= a0 - x0 <= tol
            and neg_tol <= a1 - x1 <= tol
            and neg_tol <= a2 - x2 <= tol
            and neg_tol <= a3 - x3 <= tol
            and neg_tol <= a4 - x4 <= tol
            and neg_tol <= a5 - x5 <= tol
            and neg_tol <= a6 - x6 <= tol
            and neg_tol <= a7 - x7 <= tol
        )
        x0, x1, x2, x3, x4, x5, x6, x7 = a0, a1, a2, a3, a4, a5, a6, a7
        if converged:
            break
    return thrust, (x0, x1, x2, x3, x4, x5, x6, x7)


def _null_space(m: FloatArray, rtol: float = 1e-9) -> FloatArray:
    """Orthonormal basis (n, k) of the null space of `m` (rows, n)."""
    _, s, vt = np.linalg.svd(m)
    rank = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0.0 else 0
    return np.asarray(vt[rank:].T)


def hover_servos(params: VehicleParams) -> tuple[int, ...]:
    """CINPUTS counts that hold the vehicle in hover: neutral vanes, T = m g."""
    return inputs_to_servos(params.hover_thrust_n, (0.0,) * 8, params)
