"""models.vec3: plain-float 3-vector maths agrees with numpy's (to rounding)."""

from __future__ import annotations

import numpy as np
import pytest

from airobots.models import vec3
from airobots.models.frames import euler_zyx_to_matrix, euler_zyx_to_rows


def test_products_and_the_skew_vee_match_numpy() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        m, n = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        va, vb, mm, mn = vec3.vec(a), vec3.vec(b), vec3.mat(m), vec3.mat(n)
        assert vec3.cross(va, vb) == pytest.approx(np.cross(a, b), rel=1e-12, abs=1e-15)
        assert vec3.dot(va, vb) == pytest.approx(float(a @ b), rel=1e-12, abs=1e-15)
        assert vec3.norm(va) == pytest.approx(float(np.linalg.norm(a)), rel=1e-14)
        assert vec3.mat_vec(mm, va) == pytest.approx(m @ a, rel=1e-12, abs=1e-14)
        assert vec3.mat_t_vec(mm, va) == pytest.approx(m.T @ a, rel=1e-12, abs=1e-14)
        assert np.allclose(vec3.mat_t_mat(mm, mn), m.T @ n, rtol=1e-12, atol=1e-14)
        d = m.T @ n - n.T @ m
        assert vec3.skew_vee(mm, mn) == pytest.approx([d[2, 1], d[0, 2], d[1, 0]], abs=1e-13)
        assert vec3.column(mm, 1) == tuple(m[:, 1])
        assert np.array_equal(vec3.from_columns(va, vb, va), np.column_stack([a, b, a]))


def test_the_row_rotation_is_the_array_rotation() -> None:
    rows = euler_zyx_to_rows(0.3, -0.2, 2.5)
    assert np.array_equal(np.array(rows), euler_zyx_to_matrix(0.3, -0.2, 2.5))
    assert vec3.clip(5.0, -1.0, 1.0) == 1.0 and vec3.clip(-5.0, -1.0, 1.0) == -1.0
