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

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from airobots.models.vehicle import AeroParams, VehicleParams

FloatArray = NDArray[np.float64]

SERVO_COUNT = 9
_ALLOC_MAX_ITERATIONS = 100  # drag is second order in alpha: the fixed point converges fast
_ALLOC_TOL_RAD = 1e-14


def servo_to_inputs(servos: Sequence[int], params: VehicleParams) -> tuple[float, FloatArray]:
    """CINPUTS counts (Servo1..9) -> `(thrust_n, alphas_rad (8,))`.

    `alpha_i = (s_i - centre) / centre * alpha_max`, `T = s_9 / full * T_max` (PROTOCOL.md).
    Raises ValueError if there are not nine counts or one is outside 0..full.
    """
    s = np.asarray(servos, dtype=np.float64)
    sv = params.servo
    if s.shape != (SERVO_COUNT,):
        raise ValueError(f"CINPUTS needs {SERVO_COUNT} servo counts, got shape {s.shape}")
    if np.any(s < 0) or np.any(s > sv.count_full):
        raise ValueError(f"servo counts must lie in 0..{sv.count_full}, got {list(servos)}")
    alphas = (s[:8] - sv.count_centre) / sv.count_centre * sv.alpha_max_rad
    thrust = float(s[8]) / sv.count_full * params.aero.thrust_max_n
    return thrust, alphas


def _round_half_up(x: float) -> int:
    return math.floor(x + 0.5)


def inputs_to_servos(
    thrust_n: float, alphas_rad: ArrayLike, params: VehicleParams
) -> tuple[int, ...]:
    """`(thrust_n, alphas_rad (8,))` -> nine CINPUTS counts, rounded to the nearest
    count and clamped to 0..full (so thrust is clamped to [0, T_max] and every
    vane to +-alpha_max)."""
    a = np.asarray(alphas_rad, dtype=np.float64)
    if a.shape != (8,):
        raise ValueError(f"expected 8 vane angles, got shape {a.shape}")
    sv = params.servo
    counts = [
        min(
            max(_round_half_up(sv.count_centre * (1.0 + float(ai) / sv.alpha_max_rad)), 0),
            sv.count_full,
        )
        for ai in a
    ]
    fan = _round_half_up(thrust_n / params.aero.thrust_max_n * sv.count_full)
    counts.append(min(max(fan, 0), sv.count_full))
    return tuple(counts)


@dataclass(frozen=True, slots=True)
class _VaneMaps:
    """Per-vehicle constant matrices, computed once per AeroParams."""

    positions: FloatArray  # r_i (8, 3)
    lift_force: FloatArray  # (3, 8), per unit T * alpha
    lift_torque: FloatArray  # (3, 8), per unit T * alpha
    drag_torque: FloatArray  # (3, 8), per unit drag d_i: r_i x e_z
    lift_torque_pinv: FloatArray  # (8, 3)
    null: FloatArray  # (8, k), null space of lift_torque
    lateral_pinv: FloatArray  # (k, 2), fits lateral lift force within that null space


@functools.lru_cache(maxsize=16)
def _maps(aero: AeroParams) -> _VaneMaps:
    r = aero.vane_positions_frd_m
    t = aero.vane_lift_dirs_frd
    k_l = aero.vane_lift_slope_per_rad
    lift_torque = np.cross(r, k_l * t).T
    tol = 1e-9 * k_l * max(aero.vane_radius_m, 1.0)
    null = _null_space(lift_torque)
    lift_force = (k_l * t).T
    maps = _VaneMaps(
        positions=r,
        lift_force=lift_force,
        lift_torque=lift_torque,
        drag_torque=np.cross(r, np.array([0.0, 0.0, 1.0])).T,
        lift_torque_pinv=_pinv(lift_torque, tol),
        null=null,
        lateral_pinv=_pinv(lift_force[:2] @ null, tol),
    )
    for arr in (maps.positions, maps.lift_force, maps.lift_torque, maps.drag_torque):
        arr.setflags(write=False)
    return maps


def _drag_wrench(
    thrust_n: float, a: FloatArray, params: VehicleParams
) -> tuple[FloatArray, FloatArray]:
    d = params.aero.vane_drag_coeff_per_rad2 * thrust_n * a * a  # (8,) along +z
    force = np.array([0.0, 0.0, float(d.sum())])
    return force, _maps(params.aero).drag_torque @ d


def body_wrench(
    thrust_n: float, alphas_rad: ArrayLike, params: VehicleParams
) -> tuple[FloatArray, FloatArray]:
    """Aerodynamic `(force_frd_n (3,), torque_frd_nm (3,))` about the CoM from the fan
    thrust in N and the eight vane angles in rad (the seed's equations (2)-(3))."""
    a = np.asarray(alphas_rad, dtype=np.float64)
    if a.shape != (8,):
        raise ValueError(f"expected 8 vane angles, got shape {a.shape}")
    maps = _maps(params.aero)
    drag_f, drag_t = _drag_wrench(thrust_n, a, params)
    force = np.array([0.0, 0.0, -thrust_n]) + thrust_n * (maps.lift_force @ a) + drag_f
    torque = thrust_n * (maps.lift_torque @ a) + drag_t
    torque[2] += params.aero.fan_torque_per_thrust_m * thrust_n
    return force, torque


def cinputs_wrench(servos: Sequence[int], params: VehicleParams) -> tuple[FloatArray, FloatArray]:
    """`(force_frd_n, torque_frd_nm)` of nine CINPUTS servo counts."""
    thrust, alphas = servo_to_inputs(servos, params)
    return body_wrench(thrust, alphas, params)


def _pinv(m: FloatArray, atol: float) -> FloatArray:
    """Pseudo-inverse dropping singular values below `atol` (absolute, so that a
    map that is zero up to rounding inverts to zero rather than to noise)."""
    u, s, vt = np.linalg.svd(m, full_matrices=False)
    inv = np.where(s > atol, 1.0 / np.where(s > atol, s, 1.0), 0.0)
    return np.asarray((vt.T * inv) @ u.T)


def allocate(
    force_frd_n: ArrayLike, torque_frd_nm: ArrayLike, params: VehicleParams
) -> tuple[float, FloatArray]:
    """Inverse of `body_wrench`: `(thrust_n, alphas_rad (8,))` for a wanted wrench.

    Thrust comes from -F_z, corrected for the vanes' drag; the vane angles are
    the minimum-norm least-squares solution of the linear lift map for the
    torque (drag torque and fan reaction torque subtracted), then, in the
    torque map's null space, as much of the lateral force as fits (with the
    default coplanar vanes: none, see the module docstring). Thrust is clamped
    to [0, T_max]; if a vane would pass +-alpha_max, all angles are scaled
    down together, which keeps the torque's direction. Zero thrust leaves
    the vanes neutral (no slipstream, no authority).
    """
    f = np.asarray(force_frd_n, dtype=np.float64).reshape(3)
    tau = np.asarray(torque_frd_nm, dtype=np.float64).reshape(3)
    t_max = params.aero.thrust_max_n
    a_max = params.servo.alpha_max_rad
    k_d = params.aero.vane_drag_coeff_per_rad2
    maps = _maps(params.aero)
    alphas = np.zeros(8)
    thrust = 0.0
    for _ in range(_ALLOC_MAX_ITERATIONS):
        loss = 1.0 - k_d * float(np.sum(alphas * alphas))
        thrust = min(max(-f[2] / loss if loss > 0.0 else t_max, 0.0), t_max)
        if thrust <= 0.0:
            return 0.0, np.zeros(8)
        _, drag_t = _drag_wrench(thrust, alphas, params)
        tau_lift = tau - drag_t
        tau_lift[2] -= params.aero.fan_torque_per_thrust_m * thrust
        # lift = T * map @ alpha: solve for alpha at this thrust
        a = maps.lift_torque_pinv @ tau_lift / thrust
        if maps.null.shape[1] > 0:
            residual = f[:2] - thrust * (maps.lift_force[:2] @ a)
            a = a + maps.null @ (maps.lateral_pinv @ residual) / thrust
        peak = float(np.max(np.abs(a)))
        if peak > a_max:
            a = a * (a_max / peak)
        converged = float(np.max(np.abs(a - alphas))) <= _ALLOC_TOL_RAD
        alphas = a
        if converged:
            break
    return thrust, alphas


def _null_space(m: FloatArray, rtol: float = 1e-9) -> FloatArray:
    """Orthonormal basis (n, k) of the null space of `m` (rows, n)."""
    _, s, vt = np.linalg.svd(m)
    rank = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0.0 else 0
    return np.asarray(vt[rank:].T)


def hover_servos(params: VehicleParams) -> tuple[int, ...]:
    """CINPUTS counts that hold the vehicle in hover: neutral vanes, T = m g."""
    return inputs_to_servos(params.hover_thrust_n, np.zeros(8), params)
