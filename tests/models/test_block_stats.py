"""Running sums in blocks: numpy's own figures up to a block, the same figures however the
values arrive, and the right ones (against exact sums) beyond a block."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from airobots.models.block_stats import BLOCK, BlockStats, ExactSum


def _pieces(x: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    cuts = np.sort(rng.integers(0, len(x) + 1, size=rng.integers(0, 12)))
    return np.split(x, cuts)


def _fed(x: np.ndarray, pieces: list[np.ndarray], width: int = 0, block: int = 64) -> BlockStats:
    out = BlockStats(width, block)
    for p in pieces:
        out.add(p)
    assert out.n == len(x)
    return out


@pytest.mark.parametrize("n", [1, 2, 7, 63, 64])
def test_up_to_a_block_the_figures_are_numpys_to_the_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    x = rng.normal(1.5, 0.3, n)
    s = _fed(x, _pieces(x, rng))
    assert s.sum() == x.sum() and s.mean() == x.mean() and s.std() == x.std()
    assert s.rms() == np.sqrt(np.mean(x**2))
    assert (s.max(), s.min()) == (x.max(), x.min())
    rows = rng.normal(0.0, 0.2, (n, 3))
    r = _fed(rows, _pieces(rows, rng), width=3)
    assert np.array_equal(r.rms(), np.sqrt(np.mean(rows**2, axis=0)))


@pytest.mark.parametrize("seed", range(12))
def test_beyond_a_block_the_pieces_do_not_matter_and_the_sums_are_right(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(65, 2000))
    x = rng.normal(rng.uniform(-3, 3), rng.uniform(1e-3, 2.0), n) * 10.0 ** rng.integers(-3, 4)
    whole = _fed(x, [x])
    split = _fed(x, _pieces(x, rng))
    for figure in ("sum", "mean", "rms", "std", "max", "min"):
        assert getattr(split, figure)() == getattr(whole, figure)(), figure
    exact = sum((Fraction(v) for v in x), Fraction(0))
    # each block pairwise (a few roundings of its magnitude), the blocks added exactly
    scale = float(np.abs(x).sum())
    assert whole.sum() == pytest.approx(float(exact), rel=0, abs=1e-15 * scale)
    mean = exact / n
    var = sum(((Fraction(v) - mean) ** 2 for v in x), Fraction(0)) / n
    assert whole.mean() == pytest.approx(float(mean), rel=0, abs=1e-15 * scale / n)
    assert whole.std() == pytest.approx(math.sqrt(var), rel=1e-12)
    assert whole.rms() == pytest.approx(math.sqrt(np.mean(x**2)), rel=1e-14)
    assert (whole.max(), whole.min()) == (x.max(), x.min())


def test_rows_beyond_a_block() -> None:
    rng = np.random.default_rng(7)
    rows = rng.normal(0.0, 0.2, (1000, 3))
    r = _fed(rows, _pieces(rows, rng), width=3)
    assert np.array_equal(r.rms(), _fed(rows, [rows], width=3).rms())
    assert r.rms() == pytest.approx(np.sqrt(np.mean(rows**2, axis=0)), rel=1e-13)
    assert r.sum() == pytest.approx(rows.sum(axis=0), rel=1e-12)


def test_no_values_nan_and_infinity() -> None:
    empty = BlockStats()
    assert empty.n == 0 and empty.sum() == 0.0
    assert all(math.isnan(float(f())) for f in (empty.mean, empty.rms, empty.std))
    assert math.isnan(empty.max()) and math.isnan(empty.min())
    for block in (4, 64):
        x = np.arange(10.0)
        x[6] = np.nan
        s = _fed(x, [x[:3], x[3:]], block=block)
        assert math.isnan(float(s.mean())) and math.isnan(s.max()) and math.isnan(s.min())
        y = np.ones(10)
        y[8] = np.inf
        t = _fed(y, [y], block=block)
        assert t.sum() == np.inf and t.mean() == np.inf and t.max() == np.inf


def test_exact_sum_cancels_what_float_addition_loses() -> None:
    acc = ExactSum()
    for v in (1e16, 1.0, -1e16, 1.0, 1e-300):
        acc.add(v)
    assert acc.value() == 2.0  # plain float addition gives 1.0 (or 0.0)
    other = acc.plus(np.inf)
    assert other.value() == np.inf and acc.value() == 2.0
    assert math.isnan(other.plus(-np.inf).value())


def test_sums_past_float_range_overflow_as_numpys() -> None:
    x = np.zeros(2 * BLOCK)
    x[0] = x[BLOCK] = 1e308  # each block's sum fits; their sum does not
    stats = BlockStats()
    with np.errstate(over="ignore"):
        stats.add(x)
        assert stats.sum() == np.sum(x) == math.inf
        assert stats.mean() == math.inf
    x[BLOCK] = -1e308
    stats = BlockStats()
    stats.add(x)
    assert stats.sum() == np.sum(x) == 0.0
