"""Kinematics and statics of the three-arm delta manipulator (seed equations (4)-(5)).

A classic Clavel delta. Manipulator base frame: origin at the base centre,
axes parallel to the body's FRD axes; the robot extends along +x (forward).

- Arm i (i = 1, 2, 3) lies at angle `phi_i = 0, 120, 240 deg` about +x,
  measured from +y toward +z: radial unit `e_i = (0, cos phi_i, sin phi_i)`.
- Its shoulder joint sits at `B_i = R_b e_i`; joint angle `q_i` turns the
  upper arm (length L_a) about the tangent `x_hat x e_i`: `q_i = 0` has it in the
  base plane pointing outward, `q_i > 0` tilts it toward +x. Elbow:
  `E_i = B_i + L_a (cos q_i e_i + sin q_i x_hat)`.
- The parallelogram lower arm (length L_b) joins the elbow to the platform
  joint `P_i = p + R_p e_i`, `p` = end-effector (platform centre) position.
  The platform stays parallel to the base.

Constraint `|P_i - E_i| = L_b`; with `s_i = P_i - E_i` and
`D_ii = s_i . dE_i/dq_i`, differentiating gives `A xdot = D qdot`, A's rows
the `s_i`. Hence the Jacobian `J = A^-1 D` (`xdot = J qdot`),
`qdot = J^-1 xdot = D^-1 A xdot` (equation (5)), and from virtual work
(`tau . qdot = F . xdot`) `tau = J^T F` and `F = (J^T)^-1 tau = A^T D^-1 tau`
(equation (4)): F is the force the end-effector exerts on what it touches
when the joints apply the torques tau.

Joint 4 is a wrist: a direct torque about the tool axis, the platform
normal, which is +x of the base frame (`TOOL_AXIS_BASE`). PROTOCOL.md calls it
"about the end-effector's z axis": the end-effector's own z axis is this
tool axis. It does not enter the delta's kinematics.

Singularities: `D_ii = 0` (a lower arm perpendicular to its elbow's motion,
the workspace boundary) makes `F` from tau and `qdot` from xdot undefined;
`A` singular (the three lower arms coplanar) makes `J` and `tau` from F
undefined. Both raise `DeltaSingularError`; a position outside the reachable
set raises `DeltaUnreachableError` from `inverse_kinematics` (test first with
`is_reachable`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from airobots.errors import ConfigError
from airobots.models import vec3
from airobots.models.frames import wrap_angle_float
from airobots.models.vec3 import Mat3, Vec3


class ManipulatorTable(Protocol):
    """The `[manipulator]` dimensions the geometry is built from (a vehicle's
    `ManipulatorParams`); a protocol, so that vehicle imports delta and not back."""

    @property
    def base_radius_m(self) -> float: ...
    @property
    def platform_radius_m(self) -> float: ...
    @property
    def upper_arm_m(self) -> float: ...
    @property
    def lower_arm_m(self) -> float: ...
    @property
    def joint_min_rad(self) -> float: ...
    @property
    def joint_max_rad(self) -> float: ...
    @property
    def workspace_x_min_m(self) -> float: ...
    @property
    def workspace_x_max_m(self) -> float: ...
    @property
    def workspace_radius_m(self) -> float: ...
    @property
    def home_base_m(self) -> tuple[float, float, float]: ...


FloatArray = NDArray[np.float64]

ARM_ANGLES_RAD = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
TOOL_AXIS_BASE = (1.0, 0.0, 0.0)
_X = np.array([1.0, 0.0, 0.0])
_E = np.array([[0.0, math.cos(a), math.sin(a)] for a in ARM_ANGLES_RAD])  # radial e_i, rows
_T = np.cross(_X, _E)  # tangential t_i = x_hat x e_i, rows
# Near a singular configuration the forward kinematics is only sqrt(eps) precise: the
# spheres' intersection height is sqrt(h2), and h2's few-ulp rounding error (whose sign
# depends on the CPU's float kernels) becomes sqrt(eps) ~ 1.5e-8 of the arm length. A test
# for singular A or D finer than that noise floor passes or not by the last bit, so the
# threshold (relative to the arm lengths) sits well above it: 64 sqrt(eps) ~ 1e-6.
_SINGULAR_REL = 64.0 * math.sqrt(sys.float_info.epsilon)


class DeltaUnreachableError(ConfigError):
    """A position or joint configuration the delta cannot take."""


class DeltaSingularError(ConfigError):
    """The delta is at (or numerically at) a singular configuration."""


@dataclass(frozen=True, slots=True)
class DeltaGeometry:
    """Delta dimensions (m), joint limits (rad), workspace cylinder and home (m, base frame)."""

    base_radius_m: float
    platform_radius_m: float
    upper_arm_m: float
    lower_arm_m: float
    joint_min_rad: float
    joint_max_rad: float
    workspace_x_min_m: float
    workspace_x_max_m: float
    workspace_radius_m: float
    home_base_m: tuple[float, float, float]

    @classmethod
    def from_params(
        cls, params: ManipulatorTable, source: str = "the vehicle file"
    ) -> DeltaGeometry:
        """Geometry from the `[manipulator]` table; checks that the workspace
        cylinder and the home position are reachable (ConfigError otherwise)."""
        geom = cls(
            base_radius_m=params.base_radius_m,
            platform_radius_m=params.platform_radius_m,
            upper_arm_m=params.upper_arm_m,
            lower_arm_m=params.lower_arm_m,
            joint_min_rad=params.joint_min_rad,
            joint_max_rad=params.joint_max_rad,
            workspace_x_min_m=params.workspace_x_min_m,
            workspace_x_max_m=params.workspace_x_max_m,
            workspace_radius_m=params.workspace_radius_m,
            home_base_m=params.home_base_m,
        )
        for p in workspace_boundary_points(geom):
            if not is_reachable(p, geom):
                raise ConfigError(
                    f"'manipulator.workspace_*' in {source}: the workspace cylinder point "
                    f"{np.round(p, 4).tolist()} m is not reachable by the delta "
                    f"(workspace_x_min_m = {params.workspace_x_min_m!r}, "
                    f"workspace_x_max_m = {params.workspace_x_max_m!r}, "
                    f"workspace_radius_m = {params.workspace_radius_m!r})"
                )
        if not in_workspace(geom.home_base_m, geom):
            raise ConfigError(
                f"'manipulator.home_base_m' in {source} must lie in the workspace cylinder, "
                f"got {list(geom.home_base_m)}"
            )
        return geom

    @property
    def offset_m(self) -> float:
        """R_b - R_p: the base radius seen from the platform centre, m."""
        return self.base_radius_m - self.platform_radius_m


def _vec3(v: ArrayLike, what: str) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{what} must be a 3-vector, got shape {a.shape}")
    return a


def elbow_positions(q_rad: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """Elbow positions E_i (3, 3 rows), base frame, m, for joint angles q (rad)."""
    q = _vec3(q_rad, "q_rad")
    c = np.cos(q)[:, None]
    s = np.sin(q)[:, None]
    return geom.base_radius_m * _E + geom.upper_arm_m * (c * _E + s * _X)


def shoulder_positions(geom: DeltaGeometry) -> FloatArray:
    """Shoulder joint positions B_i (3, 3 rows), base frame, m."""
    return geom.base_radius_m * _E


def platform_joint_positions(p_base_m: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """Platform joint positions P_i (3, 3 rows), base frame, m, for the end-effector at p."""
    return _vec3(p_base_m, "p_base_m") + geom.platform_radius_m * _E


def forward_kinematics(q_rad: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """End-effector position p (3,) in the base frame, m, from joint angles q (3,), rad.

    Intersection of the three spheres of radius L_b about `E_i - R_p e_i`, the
    solution farther along +x. Raises DeltaUnreachableError if they do not meet.
    """
    centres = elbow_positions(q_rad, geom) - geom.platform_radius_m * _E
    c1, c2, c3 = centres
    d12 = c2 - c1
    d = float(np.linalg.norm(d12))
    ex = d12 / d
    d13 = c3 - c1
    i = float(ex @ d13)
    ey_raw = d13 - i * ex
    j = float(np.linalg.norm(ey_raw))
    if d < 1e-12 or j < 1e-12:
        raise DeltaSingularError(f"delta elbows are collinear at q = {np.asarray(q_rad).tolist()}")
    ey = ey_raw / j
    ez = np.cross(ex, ey)
    x = d / 2.0  # equal radii
    y = (i * i + j * j) / (2.0 * j) - (i / j) * x
    h2 = geom.lower_arm_m**2 - x * x - y * y
    if -1e-12 * geom.lower_arm_m**2 < h2 < 0.0:
        h2 = 0.0  # rounding at the boundary: the spheres touch
    if h2 < 0.0:
        raise DeltaUnreachableError(
            f"delta lower arms cannot meet at q = {np.asarray(q_rad).tolist()} rad"
        )
    h = math.sqrt(h2)
    base = c1 + x * ex + y * ey
    # ez is +-x_hat for a symmetric delta; take the branch extending along +x
    sign = 1.0 if ez[0] >= 0.0 else -1.0
    return np.asarray(base + sign * h * ez)


def _ik_arm(p: FloatArray, arm: int, geom: DeltaGeometry) -> float | None:
    rel = p - geom.offset_m * _E[arm]
    a = float(rel @ _E[arm])
    b = float(rel @ _X)
    c = float(rel @ _T[arm])
    la, lb = geom.upper_arm_m, geom.lower_arm_m
    k = (a * a + b * b + c * c + la * la - lb * lb) / (2.0 * la)
    rho = math.hypot(a, b)
    if rho == 0.0 or abs(k) > rho:
        return None
    # of the two elbow solutions, the one bent outward (the delta's working mode)
    q = math.atan2(b, a) - math.acos(k / rho)
    return wrap_angle_float(q)


def _ik(p: FloatArray, geom: DeltaGeometry) -> FloatArray | None:
    qs = [_ik_arm(p, arm, geom) for arm in range(3)]
    if any(q is None for q in qs):
        return None
    return np.array(qs, dtype=np.float64)


def _within_limits(q: FloatArray, geom: DeltaGeometry) -> bool:
    return bool(np.all(q >= geom.joint_min_rad) and np.all(q <= geom.joint_max_rad))


def is_reachable(p_base_m: ArrayLike, geom: DeltaGeometry) -> bool:
    """True if the end-effector can be at p (base frame, m) within the joint limits."""
    q = _ik(_vec3(p_base_m, "p_base_m"), geom)
    return q is not None and _within_limits(q, geom)


def inverse_kinematics(p_base_m: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """Joint angles q (3,), rad, that put the end-effector at p (3,), base frame, m.

    Raises DeltaUnreachableError outside the reachable set or the joint limits.
    """
    p = _vec3(p_base_m, "p_base_m")
    q = _ik(p, geom)
    if q is None:
        raise DeltaUnreachableError(f"delta cannot reach {p.tolist()} m (base frame)")
    if not _within_limits(q, geom):
        raise DeltaUnreachableError(
            f"delta reaches {p.tolist()} m only with q = {q.tolist()} rad, outside "
            f"[{geom.joint_min_rad}, {geom.joint_max_rad}]"
        )
    return q


def _a_d(q_rad: ArrayLike, geom: DeltaGeometry) -> tuple[FloatArray, FloatArray]:
    """A (rows s_i = P_i - E_i) and the diagonal of D (s_i . dE_i/dq_i)."""
    q = _vec3(q_rad, "q_rad")
    p = forward_kinematics(q, geom)
    s = platform_joint_positions(p, geom) - elbow_positions(q, geom)
    de_dq = geom.upper_arm_m * (-np.sin(q)[:, None] * _E + np.cos(q)[:, None] * _X)
    d = np.einsum("ij,ij->i", s, de_dq)
    return s, d


def _check_d(d: FloatArray, q_rad: ArrayLike, geom: DeltaGeometry) -> None:
    scale = geom.upper_arm_m * geom.lower_arm_m
    if np.any(np.abs(d) < _SINGULAR_REL * scale):
        raise DeltaSingularError(
            f"delta at a serial singularity (an arm fully stretched or folded) "
            f"at q = {np.asarray(q_rad).tolist()} rad"
        )


def _check_a(a: FloatArray, q_rad: ArrayLike, geom: DeltaGeometry) -> None:
    if abs(float(np.linalg.det(a))) < _SINGULAR_REL * geom.lower_arm_m**3:
        raise DeltaSingularError(
            f"delta at a parallel singularity (lower arms coplanar) "
            f"at q = {np.asarray(q_rad).tolist()} rad"
        )


def jacobian(q_rad: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """J (3, 3) with `xdot = J qdot`: end-effector velocity (m/s) from joint rates (rad/s)."""
    a, d = _a_d(q_rad, geom)
    _check_a(a, q_rad, geom)
    return np.asarray(np.linalg.solve(a, np.diag(d)))


def joint_rates(q_rad: ArrayLike, xdot_base_m_s: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """Joint rates qdot (3,), rad/s, for an end-effector velocity (m/s, base frame):
    `qdot = J^-1 xdot = D^-1 A xdot` (seed equation (5))."""
    a, d = _a_d(q_rad, geom)
    _check_d(d, q_rad, geom)
    return np.asarray((a @ _vec3(xdot_base_m_s, "xdot_base_m_s")) / d)


def force_from_torques(q_rad: ArrayLike, tau_nm: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """End-effector force F (3,), N, base frame, from joint torques tau (3,), N m:
    `F = (J^T)^-1 tau = A^T D^-1 tau` (seed equation (4))."""
    a, d = _a_d(q_rad, geom)
    _check_d(d, q_rad, geom)
    return np.asarray(a.T @ (_vec3(tau_nm, "tau_nm") / d))


def torques_from_force(q_rad: ArrayLike, force_n: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """Joint torques tau (3,), N m, that make the end-effector exert F (3,), N, base
    frame: `tau = J^T F`."""
    return np.asarray(jacobian(q_rad, geom).T @ _vec3(force_n, "force_n"))


def in_workspace(p_base_m: ArrayLike, geom: DeltaGeometry, tol_m: float = 1e-12) -> bool:
    """True if p (base frame, m) lies in the workspace cylinder (x along the tool axis)."""
    p = _vec3(p_base_m, "p_base_m")
    return bool(
        geom.workspace_x_min_m - tol_m <= p[0] <= geom.workspace_x_max_m + tol_m
        and math.hypot(p[1], p[2]) <= geom.workspace_radius_m + tol_m
    )


def clamp_to_workspace(p_base_m: ArrayLike, geom: DeltaGeometry) -> FloatArray:
    """The point of the workspace cylinder nearest to p (base frame, m)."""
    p = _vec3(p_base_m, "p_base_m").copy()
    p[0] = min(max(p[0], geom.workspace_x_min_m), geom.workspace_x_max_m)
    r = math.hypot(p[1], p[2])
    if r > geom.workspace_radius_m:
        p[1:] *= geom.workspace_radius_m / r
    return p


def workspace_boundary_points(
    geom: DeltaGeometry, n_around: int = 24, n_along: int = 7
) -> FloatArray:
    """Sample points (N, 3), m, on the workspace cylinder's surface, caps and axis."""
    xs = np.linspace(geom.workspace_x_min_m, geom.workspace_x_max_m, n_along)
    angles = np.linspace(0.0, 2.0 * math.pi, n_around, endpoint=False)
    pts: list[tuple[float, float, float]] = []
    for x in xs:
        pts.append((float(x), 0.0, 0.0))
        for frac in (0.5, 1.0):
            r = frac * geom.workspace_radius_m
            pts.extend((float(x), r * math.cos(a), r * math.sin(a)) for a in angles)
    return np.array(pts)


def home_joint_angles(geom: DeltaGeometry) -> FloatArray:
    """Joint angles (rad) of the home (rest) position."""
    return inverse_kinematics(geom.home_base_m, geom)


# --- the 100 Hz path on plain floats --------------------------------------------
# MINPUTS from the ground station and back into a force in the simulator: the
# same maths as above in a fixed order with `math`, so the bits that reach the
# wire do not depend on numpy's SIMD kernels or the CPU's BLAS (models/vec3.py).

_E_ROWS: tuple[Vec3, ...] = tuple(vec3.vec(e) for e in _E)
_T_ROWS: tuple[Vec3, ...] = tuple(vec3.vec(t) for t in _T)
_ARMS = tuple(zip(_E_ROWS, _T_ROWS, strict=True))


def clamp_to_workspace_float(p_base_m: Sequence[float], geom: DeltaGeometry) -> Vec3:
    """`clamp_to_workspace` on floats: the workspace cylinder's point nearest to p (m)."""
    x = min(max(float(p_base_m[0]), geom.workspace_x_min_m), geom.workspace_x_max_m)
    y, z = float(p_base_m[1]), float(p_base_m[2])
    r = math.hypot(y, z)
    if r > geom.workspace_radius_m:
        k = geom.workspace_radius_m / r
        y, z = y * k, z * k
    return (x, y, z)


def _ik_float(p: Vec3, geom: DeltaGeometry) -> Vec3:
    """Joint angles (rad) for p (m, base frame); DeltaUnreachableError as `inverse_kinematics`."""
    la, lb, off = geom.upper_arm_m, geom.lower_arm_m, geom.offset_m
    q_min, q_max = geom.joint_min_rad, geom.joint_max_rad
    p0, p1, p2 = p
    la2, lb2, two_la = la * la, lb * lb, 2.0 * la  # the same products as inline
    hypot, atan2, acos, pi, two_pi = math.hypot, math.atan2, math.acos, math.pi, 2.0 * math.pi
    qs: list[float] = []
    for e, t in _ARMS:  # the three arms; vec3.dot written out
        r0, r1, r2 = p0 - off * e[0], p1 - off * e[1], p2 - off * e[2]
        a = r0 * e[0] + r1 * e[1] + r2 * e[2]
        c = r0 * t[0] + r1 * t[1] + r2 * t[2]
        k = (a * a + r0 * r0 + c * c + la2 - lb2) / two_la  # left to right, as before
        rho = hypot(a, r0)
        if rho == 0.0 or abs(k) > rho:
            raise DeltaUnreachableError(f"delta cannot reach {list(p)} m (base frame)")
        q = atan2(r0, a) - acos(k / rho)
        q = (q + pi) % two_pi - pi
        if not q_min <= q <= q_max:
            raise DeltaUnreachableError(
                f"delta reaches {list(p)} m only with q_{len(qs) + 1} = {q} rad, outside "
                f"[{q_min}, {q_max}]"
            )
        qs.append(q)
    return (qs[0], qs[1], qs[2])


def _a_d_float(q: Vec3, geom: DeltaGeometry) -> tuple[Mat3, Vec3]:
    """`_a_d` on floats: A's rows s_i and D's diagonal, p from the forward kinematics.

    The three arms and vec3's sub, scale, norm, dot and cross written out (the same
    operations in the same order): this runs twice a period on the MINPUTS path,
    station and simulator, and the loops and tuples were most of its time.
    """
    rb, rp, la = geom.base_radius_m, geom.platform_radius_m, geom.upper_arm_m
    (e10, e11, e12), (e20, e21, e22), (e30, e31, e32) = _E_ROWS
    q1, q2, q3 = q
    cos, sin = math.cos, math.sin
    co1, si1, co2, si2, co3, si3 = cos(q1), sin(q1), cos(q2), sin(q2), cos(q3), sin(q3)
    # the elbows, and the centres c_i of the spheres the platform's corners lie on
    el10, el11, el12 = la * si1, rb * e11 + la * (co1 * e11), rb * e12 + la * (co1 * e12)
    el20, el21, el22 = la * si2, rb * e21 + la * (co2 * e21), rb * e22 + la * (co2 * e22)
    el30, el31, el32 = la * si3, rb * e31 + la * (co3 * e31), rb * e32 + la * (co3 * e32)
    c10, c11, c12 = el10 - e10 * rp, el11 - e11 * rp, el12 - e12 * rp
    c20, c21, c22 = el20 - e20 * rp, el21 - e21 * rp, el22 - e22 * rp
    c30, c31, c32 = el30 - e30 * rp, el31 - e31 * rp, el32 - e32 * rp
    d0, d1, d2 = c20 - c10, c21 - c11, c22 - c12
    d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if d >= 1e-12:
        k = 1.0 / d
        ex0, ex1, ex2 = d0 * k, d1 * k, d2 * k
    else:
        ex0, ex1, ex2 = d0, d1, d2
    f0, f1, f2 = c30 - c10, c31 - c11, c32 - c12
    i = ex0 * f0 + ex1 * f1 + ex2 * f2
    g0, g1, g2 = f0 - ex0 * i, f1 - ex1 * i, f2 - ex2 * i
    j = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if d < 1e-12 or j < 1e-12:
        raise DeltaSingularError(f"delta elbows are collinear at q = {list(q)}")
    k = 1.0 / j
    ey0, ey1, ey2 = g0 * k, g1 * k, g2 * k
    ez0, ez1, ez2 = ex1 * ey2 - ex2 * ey1, ex2 * ey0 - ex0 * ey2, ex0 * ey1 - ex1 * ey0
    x = d / 2.0
    y = (i * i + j * j) / (2.0 * j) - (i / j) * x
    h2 = geom.lower_arm_m**2 - x * x - y * y
    if -1e-12 * geom.lower_arm_m**2 < h2 < 0.0:
        h2 = 0.0
    if h2 < 0.0:
        raise DeltaUnreachableError(f"delta lower arms cannot meet at q = {list(q)} rad")
    h = math.sqrt(h2) if ez0 >= 0.0 else -math.sqrt(h2)
    p0 = ((c10 + ex0 * x) + ey0 * y) + ez0 * h
    p1 = ((c11 + ex1 * x) + ey1 * y) + ez1 * h
    p2 = ((c12 + ex2 * x) + ey2 * y) + ez2 * h
    # s_i = corner - elbow; D_ii = s_i . L_a (-sin q e_i + cos q x)
    s1 = ((p0 + e10 * rp) - el10, (p1 + e11 * rp) - el11, (p2 + e12 * rp) - el12)
    s2 = ((p0 + e20 * rp) - el20, (p1 + e21 * rp) - el21, (p2 + e22 * rp) - el22)
    s3 = ((p0 + e30 * rp) - el30, (p1 + e31 * rp) - el31, (p2 + e32 * rp) - el32)
    diag = (
        s1[0] * (la * co1) + s1[1] * (la * (-si1 * e11)) + s1[2] * (la * (-si1 * e12)),
        s2[0] * (la * co2) + s2[1] * (la * (-si2 * e21)) + s2[2] * (la * (-si2 * e22)),
        s3[0] * (la * co3) + s3[1] * (la * (-si3 * e31)) + s3[2] * (la * (-si3 * e32)),
    )
    return (s1, s2, s3), diag


def _det3(a: Mat3) -> float:
    """a[0] . (a[1] x a[2]), vec3's dot and cross written out."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    return (
        a00 * (a11 * a22 - a12 * a21)
        + a01 * (a12 * a20 - a10 * a22)
        + a02 * (a10 * a21 - a11 * a20)
    )


def torques_at_position(
    p_base_m: Sequence[float], force_n: Sequence[float], geom: DeltaGeometry
) -> Vec3:
    """Joint torques (N m) that make the end-effector at p (m) exert F (N): `tau = J^T F`.

    `torques_from_force(inverse_kinematics(p), F)` on plain floats:
    `tau = D A^-T F`, A^-T F by Cramer's rule.
    """
    q = _ik_float(vec3.vec(p_base_m), geom)
    a, d = _a_d_float(q, geom)
    det = _det3(a)
    if abs(det) < _SINGULAR_REL * geom.lower_arm_m**3:
        raise DeltaSingularError(
            f"delta at a parallel singularity (lower arms coplanar) at q = {list(q)} rad"
        )
    f = vec3.vec(force_n)
    # A^T y = F: y_k = det(A^T with column k := F) / det = (row k of A replaced by F)
    y0 = _det3((f, a[1], a[2])) / det
    y1 = _det3((a[0], f, a[2])) / det
    y2 = _det3((a[0], a[1], f)) / det
    return (d[0] * y0, d[1] * y1, d[2] * y2)


def force_at_position(
    p_base_m: Sequence[float], tau_nm: Sequence[float], geom: DeltaGeometry
) -> Vec3:
    """End-effector force (N) of joint torques (N m) at p (m): `F = A^T D^-1 tau`.

    `force_from_torques(inverse_kinematics(p), tau)` on plain floats.
    """
    q = _ik_float(vec3.vec(p_base_m), geom)
    a, d = _a_d_float(q, geom)
    scale = geom.upper_arm_m * geom.lower_arm_m
    if any(abs(x) < _SINGULAR_REL * scale for x in d):
        raise DeltaSingularError(
            f"delta at a serial singularity (an arm fully stretched or folded) at q = {list(q)} rad"
        )
    w = (float(tau_nm[0]) / d[0], float(tau_nm[1]) / d[1], float(tau_nm[2]) / d[2])
    return vec3.mat_t_vec(a, w)
