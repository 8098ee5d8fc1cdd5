"""3-vectors and 3x3 matrices on plain Python floats, for the 100 Hz paths.

The simulator and the ground station work on a handful of 3-vectors per
period. numpy costs microseconds per call on arrays that small, and it
dispatches by CPU: `@`, `dot` and `norm` go to BLAS (OpenBLAS picks its
kernel by CPU) and float64 transcendentals to SIMD kernels (SVML on
AVX-512), so the last bit of a result can depend on the machine. These
functions are IEEE-754 arithmetic in a fixed order (and `math`), so the same
inputs give the same bits on any x86-64 CPU.

`Vec3` is a tuple (x, y, z); `Mat3` a tuple of three row tuples, so `m[i][j]`
is row i, column j (a (3, 3) numpy array indexes the same way and is
accepted wherever a `Mat3` is read).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

VecLike = Sequence[float] | NDArray[np.float64]  # a 3-vector given from outside
MatLike = Sequence[Sequence[float]] | NDArray[np.float64]

ZERO: Vec3 = (0.0, 0.0, 0.0)
E3: Vec3 = (0.0, 0.0, 1.0)
IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def vec(v: VecLike | Any) -> Vec3:
    """Any 3-sequence (tuple, list, numpy array) as a tuple of Python floats."""
    if type(v) is tuple:  # already one: the hot path passes tuples through
        return v
    return (float(v[0]), float(v[1]), float(v[2]))


def mat(m: MatLike | Any) -> Mat3:
    """Any 3x3 (nested sequences, numpy array) as a tuple of row tuples of floats."""
    if type(m) is tuple and type(m[0]) is tuple:
        return m
    return (vec(m[0]), vec(m[1]), vec(m[2]))


def add(a: Vec3, b: Vec3) -> Vec3:
    """a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec3, b: Vec3) -> Vec3:
    """a - b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a: Vec3, k: float) -> Vec3:
    """k a."""
    return (a[0] * k, a[1] * k, a[2] * k)


def dot(a: Vec3, b: Vec3) -> float:
    """a . b, summed x, y, z in that order."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec3, b: Vec3) -> Vec3:
    """a x b."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def norm(a: Vec3) -> float:
    """|a| (sqrt is correctly rounded in IEEE-754)."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def mat_vec(m: Mat3, v: Vec3) -> Vec3:
    """m @ v."""
    r0, r1, r2 = m
    return (
        r0[0] * v[0] + r0[1] * v[1] + r0[2] * v[2],
        r1[0] * v[0] + r1[1] * v[1] + r1[2] * v[2],
        r2[0] * v[0] + r2[1] * v[1] + r2[2] * v[2],
    )


def mat_t_vec(m: Mat3, v: Vec3) -> Vec3:
    """m^T @ v."""
    r0, r1, r2 = m
    return (
        r0[0] * v[0] + r1[0] * v[1] + r2[0] * v[2],
        r0[1] * v[0] + r1[1] * v[1] + r2[1] * v[2],
        r0[2] * v[0] + r1[2] * v[1] + r2[2] * v[2],
    )


def column(m: Mat3, j: int) -> Vec3:
    """Column j of m."""
    return (m[0][j], m[1][j], m[2][j])


def from_columns(a: Vec3, b: Vec3, c: Vec3) -> Mat3:
    """The matrix whose columns are a, b, c."""
    return ((a[0], b[0], c[0]), (a[1], b[1], c[1]), (a[2], b[2], c[2]))


def mat_t_mat(a: Mat3, b: Mat3) -> Mat3:
    """a^T @ b."""
    rows = []
    for i in range(3):
        a0, a1, a2 = a[0][i], a[1][i], a[2][i]
        rows.append(
            (
                a0 * b[0][0] + a1 * b[1][0] + a2 * b[2][0],
                a0 * b[0][1] + a1 * b[1][1] + a2 * b[2][1],
                a0 * b[0][2] + a1 * b[1][2] + a2 * b[2][2],
            )
        )
    return (rows[0], rows[1], rows[2])


def skew_vee(a: Mat3, b: Mat3) -> Vec3:
    """vee(a^T b - b^T a): the vector of that skew-symmetric difference.

    The common core of the SO(3) attitude error and of a rotation's rate
    from two samples; only the three entries the vee reads are computed.
    """

    # entry (i, j) is (a^T b)[i][j] - (b^T a)[i][j]; written out for (2, 1), (0, 2), (1, 0)
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (
        (a0[2] * b0[1] + a1[2] * b1[1] + a2[2] * b2[1])
        - (b0[2] * a0[1] + b1[2] * a1[1] + b2[2] * a2[1]),
        (a0[0] * b0[2] + a1[0] * b1[2] + a2[0] * b2[2])
        - (b0[0] * a0[2] + b1[0] * a1[2] + b2[0] * a2[2]),
        (a0[1] * b0[0] + a1[1] * b1[0] + a2[1] * b2[0])
        - (b0[1] * a0[0] + b1[1] * a1[0] + b2[1] * a2[0]),
    )


def clip(x: float, lo: float, hi: float) -> float:
    """x limited to [lo, hi] (lo wins if the bounds cross, like numpy.clip)."""
    return min(max(x, lo), hi)
