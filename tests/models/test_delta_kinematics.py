"""Delta manipulator kinematics and statics: closed forms, round trips, virtual work."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from airobots.errors import ConfigError
from airobots.models import delta as dl
from airobots.models.vehicle import load_vehicle

G = dl.DeltaGeometry.from_params(load_vehicle().manipulator)
RB, RP, LA, LB = G.base_radius_m, G.platform_radius_m, G.upper_arm_m, G.lower_arm_m


def _symmetric_x(q: float) -> float:
    """Platform distance along +x with all three joints at q (hand geometry)."""
    radial_gap = RB + LA * math.cos(q) - RP
    return LA * math.sin(q) + math.sqrt(LB**2 - radial_gap**2)


def _workspace_grid() -> np.ndarray:
    pts = []
    for x in np.linspace(G.workspace_x_min_m, G.workspace_x_max_m, 6):
        for r in np.linspace(0.0, G.workspace_radius_m, 3):
            for a in np.linspace(0.0, 2 * math.pi, 7, endpoint=False):
                pts.append((x, r * math.cos(a), r * math.sin(a)))
    return np.array(pts)


@pytest.mark.parametrize("q", [0.0, 0.3, -0.2, 0.9])
def test_symmetric_forward_kinematics_closed_form(q: float) -> None:
    p = dl.forward_kinematics([q, q, q], G)
    assert p == pytest.approx([_symmetric_x(q), 0.0, 0.0], abs=1e-12)


def test_arm_layout() -> None:
    b = dl.shoulder_positions(G)
    assert b[0] == pytest.approx([0.0, RB, 0.0])
    assert b[1] == pytest.approx([0.0, -RB / 2, RB * math.sqrt(3) / 2])
    e = dl.elbow_positions([math.pi / 2, 0.0, 0.0], G)
    # joint 1 at 90 deg: the upper arm points straight along +x
    assert e[0] == pytest.approx([LA, RB, 0.0])
    q = dl.inverse_kinematics([0.15, 0.01, -0.02], G)
    lower = dl.platform_joint_positions([0.15, 0.01, -0.02], G) - dl.elbow_positions(q, G)
    assert np.linalg.norm(lower, axis=1) == pytest.approx([LB] * 3, abs=1e-12)


def test_fk_of_ik_over_the_workspace() -> None:
    for p in _workspace_grid():
        assert dl.is_reachable(p, G)
        q = dl.inverse_kinematics(p, G)
        assert np.all(q >= G.joint_min_rad) and np.all(q <= G.joint_max_rad)
        assert np.max(np.abs(dl.forward_kinematics(q, G) - p)) < 1e-9


def test_ik_of_fk_in_joint_space() -> None:
    rng = np.random.default_rng(1)
    for q in rng.uniform(-0.3, 1.0, size=(40, 3)):
        p = dl.forward_kinematics(q, G)
        assert dl.inverse_kinematics(p, G) == pytest.approx(q, abs=1e-9)


def test_jacobian_against_finite_differences() -> None:
    h = 1e-6
    for p in _workspace_grid()[::5]:
        q = dl.inverse_kinematics(p, G)
        jac = dl.jacobian(q, G)
        fd = np.zeros((3, 3))
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = h
            fd[:, k] = (dl.forward_kinematics(q + dq, G) - dl.forward_kinematics(q - dq, G)) / (
                2 * h
            )
        assert np.allclose(jac, fd, atol=1e-8)


def test_virtual_work_and_inverses() -> None:
    rng = np.random.default_rng(2)
    for p in _workspace_grid()[::4]:
        q = dl.inverse_kinematics(p, G)
        tau = rng.normal(size=3)
        qdot = rng.normal(size=3)
        force = dl.force_from_torques(q, tau, G)
        xdot = dl.jacobian(q, G) @ qdot
        assert float(tau @ qdot) == pytest.approx(float(force @ xdot), rel=1e-10, abs=1e-12)
        assert dl.torques_from_force(q, force, G) == pytest.approx(tau, abs=1e-10)
        assert dl.joint_rates(q, xdot, G) == pytest.approx(qdot, abs=1e-10)


def test_equal_torques_at_zero_push_along_the_tool_axis() -> None:
    # q = 0: each horizontal upper arm turns tau into tau / L_a at the elbow; the
    # three lower arms' radial parts cancel, leaving F = 3 tau / L_a along +x
    force = dl.force_from_torques([0.0, 0.0, 0.0], [0.01, 0.01, 0.01], G)
    assert force == pytest.approx([3 * 0.01 / LA, 0.0, 0.0], abs=1e-12)
    assert dl.TOOL_AXIS_BASE == (1.0, 0.0, 0.0)


def test_unreachable_positions() -> None:
    for p in ([0.5, 0.0, 0.0], [0.1, 0.3, 0.0], [0.0, 0.0, 0.3]):
        assert not dl.is_reachable(p, G)
        with pytest.raises(dl.DeltaUnreachableError, match="cannot reach"):
            dl.inverse_kinematics(p, G)
    # geometrically reachable, but only past the joint limits (arms folded back)
    folded = dl.forward_kinematics([-1.2, -1.2, -1.2], G)
    assert not dl.is_reachable(folded, G)
    with pytest.raises(dl.DeltaUnreachableError, match="outside"):
        dl.inverse_kinematics(folded, G)
    # lower arms shorter than the elbows' circumradius (0.12 m at q = 0) cannot meet
    short = dl.DeltaGeometry(RB, RP, LA, 0.05, -1.0, 1.0, 0.1, 0.2, 0.01, (0.15, 0.0, 0.0))
    with pytest.raises(dl.DeltaUnreachableError, match="cannot meet"):
        dl.forward_kinematics([0.0, 0.0, 0.0], short)
    assert issubclass(dl.DeltaUnreachableError, ConfigError)


def test_singular_configurations_raise() -> None:
    # all three lower arms straight along the platform direction: the constraint's
    # normals s_i have no x component; A is singular and D is zero
    flat = dl.DeltaGeometry(0.5, 0.25, 0.25, 0.5, -1.0, 1.0, 0.1, 0.2, 0.01, (0.15, 0.0, 0.0))
    # the three spheres only touch there: the platform's height along x is sqrt(h2) with
    # h2 = Lb^2 - x^2 - y^2 exactly 0, so a rounding error of a few ulps of Lb^2 in h2
    # (its sign is the CPU's float kernels') comes out as up to sqrt(8 eps) Lb (~2e-8 m)
    # along +x, never behind the base; off-axis there is no square root, only rounding
    tangency_m = math.sqrt(8 * sys.float_info.epsilon) * flat.lower_arm_m
    p = dl.forward_kinematics([0.0, 0.0, 0.0], flat)
    assert 0.0 <= p[0] <= tangency_m
    assert p[1:] == pytest.approx([0.0, 0.0], abs=64 * sys.float_info.epsilon * flat.lower_arm_m)
    with pytest.raises(dl.DeltaSingularError, match="parallel singularity"):
        dl.jacobian([0.0, 0.0, 0.0], flat)
    with pytest.raises(dl.DeltaSingularError, match="serial singularity"):
        dl.force_from_torques([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], flat)


def test_stretched_arms_are_the_reach_limit() -> None:
    wide = dl.DeltaGeometry(RB, RP, LA, LB, -3.0, 3.0, 0.1, 0.2, 0.01, (0.15, 0.0, 0.0))
    # all three arms straight out: the platform at sqrt((La+Lb)^2 - (Rb-Rp)^2) along +x
    x_max = math.sqrt((LA + LB) ** 2 - (RB - RP) ** 2)
    assert dl.is_reachable([x_max - 1e-9, 0.0, 0.0], wide)
    assert not dl.is_reachable([x_max + 1e-9, 0.0, 0.0], wide)
    q_stretched = math.atan2(x_max, -(RB - RP))
    assert dl.inverse_kinematics([x_max - 1e-12, 0.0, 0.0], wide) == pytest.approx(
        [q_stretched] * 3, abs=1e-5
    )
    # approaching it, a small end-effector speed needs ever larger joint rates
    xdot = [1e-3, 0.0, 0.0]
    slow = dl.joint_rates(dl.inverse_kinematics([0.15, 0.0, 0.0], wide), xdot, wide)
    near = dl.joint_rates(dl.inverse_kinematics([x_max - 1e-10, 0.0, 0.0], wide), xdot, wide)
    assert np.linalg.norm(near) > 100 * np.linalg.norm(slow)
    with pytest.raises(dl.DeltaSingularError, match="serial singularity"):
        dl.force_from_torques([q_stretched] * 3, [0.1, 0.1, 0.1], wide)


def test_workspace_limits_and_clamp() -> None:
    assert dl.in_workspace(G.home_base_m, G)
    assert dl.home_joint_angles(G) == pytest.approx(dl.inverse_kinematics(G.home_base_m, G))
    inside = np.array([0.15, 0.01, 0.0])
    assert dl.clamp_to_workspace(inside, G) == pytest.approx(inside)
    out = dl.clamp_to_workspace([1.0, 3.0, 4.0], G)
    r = G.workspace_radius_m
    assert out == pytest.approx([G.workspace_x_max_m, 0.6 * r, 0.8 * r])
    assert dl.in_workspace(out, G) and dl.is_reachable(out, G)
    assert not dl.in_workspace([0.0, 0.0, 0.0], G)
    assert dl.clamp_to_workspace([0.0, 0.0, 0.0], G)[0] == G.workspace_x_min_m


def test_the_float_path_matches_the_numpy_maths() -> None:
    # the 100 Hz path (MINPUTS in the ground station and the simulator) on plain floats:
    # the same tau = J^T F and F = (J^T)^-1 tau as the array functions, to rounding
    geom = dl.DeltaGeometry.from_params(load_vehicle().manipulator)
    rng = np.random.default_rng(7)
    for _ in range(50):
        r = geom.workspace_radius_m * math.sqrt(rng.uniform(0.0, 1.0))
        a = rng.uniform(0.0, 2.0 * math.pi)
        x = rng.uniform(geom.workspace_x_min_m, geom.workspace_x_max_m)
        p = (x, r * math.cos(a), r * math.sin(a))
        f = tuple(rng.uniform(-3.0, 3.0, 3))
        q = dl.inverse_kinematics(p, geom)
        tau = dl.torques_at_position(p, f, geom)
        assert tau == pytest.approx(dl.torques_from_force(q, f, geom), rel=1e-9, abs=1e-12)
        back = dl.force_at_position(p, tau, geom)
        assert back == pytest.approx(f, rel=1e-9, abs=1e-12)
        assert dl.clamp_to_workspace_float(p, geom) == pytest.approx(
            dl.clamp_to_workspace(p, geom), abs=0.0
        )
