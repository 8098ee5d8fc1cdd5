"""The DFMAV aerodynamic wrench against hand calculations, and its inverse."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from airobots.models.aero import (
    allocate,
    allocate_floats,
    body_wrench,
    cinputs_wrench,
    hover_servos,
    inputs_to_servos,
    servo_to_inputs,
)
from airobots.models.vehicle import VehicleParams, load_vehicle

P = load_vehicle()
K_L = P.aero.vane_lift_slope_per_rad
K_D = P.aero.vane_drag_coeff_per_rad2
R_V = P.aero.vane_radius_m
H_V = P.aero.vane_z_frd_m
A_MAX = P.servo.alpha_max_rad
T_MAX = P.aero.thrust_max_n


def test_servo_counts_to_inputs() -> None:
    thrust, alphas = servo_to_inputs([2048] * 8 + [4096], P)
    assert thrust == T_MAX and np.all(alphas == 0.0)
    thrust, alphas = servo_to_inputs([4096, 0, 3072, 1024, 2048, 2048, 2048, 2048, 2048], P)
    assert thrust == T_MAX / 2
    assert alphas[:4].tolist() == [A_MAX, -A_MAX, A_MAX / 2, -A_MAX / 2]
    with pytest.raises(ValueError, match="9 servo counts"):
        servo_to_inputs([2048] * 8, P)
    with pytest.raises(ValueError, match=r"0\.\.4096"):
        servo_to_inputs([2048] * 8 + [5000], P)


def test_inputs_to_servos_rounds_and_clamps() -> None:
    alphas = np.array([0.0, A_MAX, -A_MAX, 1.0, -1.0, A_MAX / 2048 * 0.6, 0.1, -0.1])
    counts = inputs_to_servos(17.6, alphas, P)
    assert counts[:6] == (2048, 4096, 0, 4096, 0, 2049)
    assert counts[8] == round(17.6 / T_MAX * 4096)
    assert inputs_to_servos(100.0, np.zeros(8), P)[8] == 4096
    assert inputs_to_servos(-5.0, np.zeros(8), P)[8] == 0
    thrust, back = servo_to_inputs(counts, P)
    # one count of resolution
    assert abs(thrust - 17.6) <= T_MAX / 4096 / 2
    assert abs(back[6] - 0.1) <= A_MAX / 2048 / 2


def test_hover_servos() -> None:
    counts = hover_servos(P)
    assert counts[:8] == (2048,) * 8
    assert counts[8] == round(1.8 * 9.81 / 30.0 * 4096)


def test_neutral_vanes_give_pure_thrust() -> None:
    force, torque = body_wrench(17.6, np.zeros(8), P)
    assert force.tolist() == [0.0, 0.0, -17.6]
    assert np.allclose(torque, 0.0, atol=1e-15)


@pytest.mark.parametrize("i", [0, 1, 2, 3])
def test_opposite_vanes_give_pure_yaw(i: int) -> None:
    t, a = 18.0, 0.2
    alphas = np.zeros(8)
    alphas[[i, i + 4]] = a
    force, torque = body_wrench(t, alphas, P)
    assert np.allclose(force, [0.0, 0.0, -t + 2 * K_D * t * a * a], atol=1e-14)
    assert np.allclose(torque, [0.0, 0.0, 2 * R_V * K_L * t * a], atol=1e-14)


def test_all_vanes_equal_give_pure_yaw() -> None:
    t, a = 20.0, -0.3
    force, torque = body_wrench(t, np.full(8, a), P)
    assert np.allclose(force, [0.0, 0.0, -t + 8 * K_D * t * a * a], atol=1e-14)
    assert np.allclose(torque, [0.0, 0.0, 8 * R_V * K_L * t * a], atol=1e-14)


def test_single_vane_by_hand() -> None:
    # vane 1 at psi = 0: r = (R, 0, h), lift along +y, drag along +z
    t, a = 15.0, 0.25
    alphas = np.zeros(8)
    alphas[0] = a
    lift = K_L * t * a
    drag = K_D * t * a * a
    force, torque = body_wrench(t, alphas, P)
    assert np.allclose(force, [0.0, lift, -t + drag], atol=1e-14)
    # r x (0, lift, drag) = (0*drag - h*lift, h*0 - R*drag, R*lift - 0)
    assert np.allclose(torque, [-H_V * lift, -R_V * drag, R_V * lift], atol=1e-14)


def test_pitch_torque_comes_with_a_lateral_force() -> None:
    # vanes 3 (psi 90, lift along -x) at +a and 7 (psi 270, lift along +x) at -a
    t, a = 17.0, 0.2
    alphas = np.zeros(8)
    alphas[2], alphas[6] = a, -a
    force, torque = body_wrench(t, alphas, P)
    lift = K_L * t * a
    assert np.allclose(force, [-2 * lift, 0.0, -t + 2 * K_D * t * a * a], atol=1e-14)
    assert np.allclose(torque, [0.0, -2 * H_V * lift, 0.0], atol=1e-14)
    assert math.isclose(torque[1], H_V * force[0])


def test_fan_reaction_torque() -> None:
    p = load_vehicle(overrides={"aero.fan_torque_per_thrust_m": 0.01})
    _, torque = body_wrench(20.0, np.zeros(8), p)
    assert np.allclose(torque, [0.0, 0.0, 0.2])


def test_cinputs_wrench_matches_the_inputs() -> None:
    counts = [2100, 2000, 2048, 3000, 1500, 2048, 2500, 2048, 2600]
    thrust, alphas = servo_to_inputs(counts, P)
    f1, t1 = cinputs_wrench(counts, P)
    f2, t2 = body_wrench(thrust, alphas, P)
    assert np.array_equal(f1, f2) and np.array_equal(t1, t2)
    assert thrust == 2600 / 4096 * T_MAX


def test_allocate_hover_and_yaw() -> None:
    thrust, alphas = allocate([0.0, 0.0, -17.6], [0.0, 0.0, 0.0], P)
    assert thrust == pytest.approx(17.6) and np.allclose(alphas, 0.0)
    thrust, alphas = allocate([0.0, 0.0, -17.6], [0.0, 0.0, 0.3], P)
    force, torque = body_wrench(thrust, alphas, P)
    assert np.allclose(torque, [0.0, 0.0, 0.3], atol=1e-9)
    assert force[2] == pytest.approx(-17.6, abs=1e-9)
    # pure yaw needs no lateral force: the minimum-norm solution is symmetric
    assert np.allclose(force[:2], 0.0, atol=1e-12)
    assert np.allclose(alphas, 0.3 / (8 * R_V * K_L * thrust), rtol=1e-3)


def _reachable_targets() -> st.SearchStrategy[tuple[float, float, float, float]]:
    # within the vanes' authority at these thrusts (no saturation)
    small = st.floats(-0.1, 0.1, allow_nan=False)
    return st.tuples(st.floats(12.0, 25.0), small, small, small)


@settings(max_examples=100, deadline=None)
@given(_reachable_targets())
def test_allocate_reproduces_torque_and_thrust(target: tuple[float, float, float, float]) -> None:
    fz_up, tx, ty, tz = target
    thrust, alphas = allocate([0.3, -0.2, -fz_up], [tx, ty, tz], P)
    assert np.max(np.abs(alphas)) <= A_MAX + 1e-15
    force, torque = body_wrench(thrust, alphas, P)
    assert np.allclose(torque, [tx, ty, tz], atol=1e-8)
    assert force[2] == pytest.approx(-fz_up, abs=1e-8)


def test_allocate_saturates() -> None:
    thrust, alphas = allocate([0.0, 0.0, -17.6], [0.0, 0.0, 50.0], P)
    assert np.max(np.abs(alphas)) == pytest.approx(A_MAX)
    _, torque = body_wrench(thrust, alphas, P)
    # the torque keeps its direction
    assert torque[2] > 0.0 and np.allclose(torque[:2], 0.0, atol=1e-9)
    thrust, _ = allocate([0.0, 0.0, -100.0], [0.0, 0.0, 0.0], P)
    assert thrust == T_MAX
    thrust, alphas = allocate([0.0, 0.0, 5.0], [0.1, 0.0, 0.2], P)
    assert thrust == 0.0 and np.all(alphas == 0.0)


def test_allocate_with_a_vehicle_without_drag() -> None:
    p: VehicleParams = load_vehicle(overrides={"aero.vane_drag_coeff_per_rad2": 0.0})
    thrust, alphas = allocate([0.0, 0.0, -16.0], [0.02, -0.04, 0.1], p)
    assert thrust == 16.0
    force, torque = body_wrench(thrust, alphas, p)
    assert np.allclose(torque, [0.02, -0.04, 0.1], atol=1e-12)
    # no drag: the lateral force is exactly the lift's, tied to roll/pitch torque
    assert np.allclose(force[:2], [-0.04 / H_V, -0.02 / H_V], atol=1e-12)


def _allocate_loop(force, torque, params):
    """The allocation's fixed point as it was written before its coplanar case was
    written out (lists, `map`, `max`): the reference the fast path must equal bit for bit."""
    import operator

    from airobots.models import aero

    f, tau = tuple(float(x) for x in force), tuple(float(x) for x in torque)
    t_max, a_max = params.aero.thrust_max_n, params.servo.alpha_max_rad
    k_d, fan = params.aero.vane_drag_coeff_per_rad2, params.aero.fan_torque_per_thrust_m
    maps = aero._maps_of(params.aero)
    alphas = (0.0,) * 8
    thrust = 0.0
    for _ in range(100):
        sq = 0.0
        for x in alphas:
            sq += x * x
        loss = 1.0 - k_d * sq
        thrust = min(max(-f[2] / loss if loss > 0.0 else t_max, 0.0), t_max)
        if thrust <= 0.0:
            return 0.0, (0.0,) * 8
        d = [k_d * thrust * x * x for x in alphas]
        drag = [aero._row_dot(row, d) for row in maps.drag_torque_rows]
        lift = (tau[0] - drag[0], tau[1] - drag[1], tau[2] - drag[2] - fan * thrust)
        a = [aero._row_dot(r, lift) / thrust for r in maps.pinv_rows]
        peak = max(map(abs, a))
        if peak > a_max:
            a = [x * (a_max / peak) for x in a]
        converged = max(map(abs, map(operator.sub, a, alphas))) <= 1e-14
        alphas = tuple(a)
        if converged:
            break
    return thrust, alphas


# no thrust of (0, 1e-12) N: below ~3e-306 N the vane solve (torque / thrust) overflows to
# inf and then nan, where the loop's `max` answers by the order of its nans and the written
# out comparisons do not (Hypothesis found -1.1e-308); the two agree above it
@settings(max_examples=300, deadline=None)
@given(
    st.tuples(
        *(st.floats(-3.0, 3.0),) * 2,
        st.floats(-40.0, 5.0).filter(lambda z: not 0.0 < abs(z) < 1e-12),
    ),
    st.tuples(*(st.floats(-0.6, 0.6),) * 3),
)
def test_the_written_out_allocation_is_the_loop_bit_for_bit(force, torque) -> None:
    # P, the default vehicle loaded once (frozen): a load per example was most of the time
    # repr: every bit that shows (-0.0 against 0.0 too), and a nan equals a nan
    assert repr(allocate_floats(force, torque, P)) == repr(_allocate_loop(force, torque, P))
