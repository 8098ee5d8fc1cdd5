"""Sum, mean, RMS, standard deviation and extremes of a long sequence of float64 values, in
memory that does not grow with it (issue 20: `compare` over hours of flight).

The values are taken in blocks of BLOCK counted from the sequence's first value: each block
is summed by numpy (its pairwise sum), the block sums are added exactly (Shewchuk's
partials, rounded once by `math.fsum`) and the blocks' squared deviations merged pairwise
(Chan, Golub and LeVeque). So the figures do not depend on how the values arrive (one array
or many pieces: a whole-array report and a streamed one agree to the last bit), a sequence
of at most BLOCK values gets numpy's own figures (`x.mean()`, `x.std()`, ...) to the last
bit, and a longer one can differ from numpy's whole-array sums in the last digits (it is at
least as accurate: pairwise within a block, exact across blocks).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BLOCK = 16384  # values summed at once by numpy: 128 KiB of float64 a column (a row: x width)
# the summed blocks: exact sums and sums of squares a column, count, mean, squared deviations
_Summed = tuple[list["ExactSum"], list["ExactSum"], int, "FloatArray", "FloatArray"]


class ExactSum:
    """A running float sum kept exactly (non-overlapping partials, a few floats) and rounded
    once when read; infinities and NaN kept aside as IEEE addition combines them."""

    def __init__(self) -> None:
        self._partials: list[float] = []
        self._special = 0.0  # the non-finite terms' IEEE sum

    def add(self, x: float) -> None:
        """Add one term."""
        if not math.isfinite(x):
            self._special += x
            return
        partials, i = self._partials, 0
        for y in partials:
            if abs(x) < abs(y):
                x, y = y, x
            hi = x + y
            if not math.isfinite(hi):  # past float range: IEEE's infinity, as numpy's sum
                self._special += hi
                self._partials = []
                return
            lo = y - (hi - x)
            if lo:
                partials[i] = lo
                i += 1
            x = hi
        partials[i:] = [x]

    def plus(self, x: float) -> ExactSum:
        """A copy with `x` added."""
        out = ExactSum()
        out._partials, out._special = list(self._partials), self._special
        out.add(x)
        return out

    def value(self) -> float:
        """The sum of every term added, correctly rounded (non-finite terms: their IEEE sum)."""
        if self._special:  # inf, -inf or NaN (NaN is true too)
            return self._special
        try:
            return math.fsum(self._partials)
        except (OverflowError, ValueError):  # beyond float range: numpy's overflow instead
            return float(np.sum(self._partials))


class BlockStats:
    """Running figures of float64 values (rows of `width`, 0: scalars) added in pieces; the
    last BLOCK values at most are held (a block is summed when the next value comes)."""

    def __init__(self, width: int = 0, block: int | None = None) -> None:
        self._shape: tuple[int, ...] = () if width == 0 else (width,)
        self._block = block or BLOCK
        self._buf = np.empty((0, *self._shape), np.float64)
        self._k = 0  # values in the buffer
        self.n = 0  # values added
        columns = max(width, 1)
        self._sums = [ExactSum() for _ in range(columns)]  # of the summed blocks
        self._squares = [ExactSum() for _ in range(columns)]
        self._summed = 0  # values in the summed blocks
        self._mean = np.zeros(self._shape)  # theirs, for the deviations
        self._m2 = np.zeros(self._shape)  # their squared deviations from it
        self._max: np.float64 | None = None
        self._min: np.float64 | None = None

    def add(self, values: npt.ArrayLike) -> None:
        """The next values, in sequence order."""
        v = np.asarray(values, dtype=np.float64).reshape(-1, *self._shape)
        if not len(v):
            return
        if self._shape == ():  # np.maximum keeps NaN as max() does
            hi, lo = v.max(), v.min()
            self._max = hi if self._max is None else np.maximum(self._max, hi)
            self._min = lo if self._min is None else np.minimum(self._min, lo)
        i = 0
        while i < len(v):
            if self._k == self._block:  # full, and more comes: sum it
                self._fold(self._buf)
                self._k = 0
            take = min(self._block - self._k, len(v) - i)
            if self._k + take > len(self._buf):
                size = min(max(2 * len(self._buf), self._k + take, 1024), self._block)
                grown = np.empty((size, *self._shape))
                grown[: self._k] = self._buf[: self._k]
                self._buf = grown
            self._buf[self._k : self._k + take] = v[i : i + take]
            self._k += take
            i += take
        self.n += len(v)

    def _merged(self, x: FloatArray) -> _Summed:
        """The summed blocks' state with the block `x` added (the state itself left alone)."""
        n_b = len(x)
        s = np.sum(x, axis=0)
        mean_b = s / n_b
        with np.errstate(invalid="ignore"):  # inf - inf: NaN, as np.std gives it
            m2_b = np.sum((x - mean_b) ** 2, axis=0)
        sums = [a.plus(float(t)) for a, t in zip(self._sums, np.reshape(s, -1), strict=True)]
        sq = np.reshape(np.sum(x * x, axis=0), -1)
        squares = [a.plus(float(t)) for a, t in zip(self._squares, sq, strict=True)]
        if not self._summed:
            return sums, squares, n_b, mean_b, m2_b
        total = self._summed + n_b
        delta = mean_b - self._mean
        mean = self._mean + delta * (n_b / total)
        m2 = self._m2 + m2_b + delta * delta * (self._summed * n_b / total)
        return sums, squares, total, mean, m2

    def _fold(self, x: FloatArray) -> None:
        self._sums, self._squares, self._summed, self._mean, self._m2 = self._merged(x)

    def _figures(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Sum, sum of squares and squared deviations of every value (n > 0, one block summed)."""
        sums, squares, _, _, m2 = self._merged(self._buf[: self._k])
        shape = self._shape
        total = np.array([s.value() for s in sums]).reshape(shape)
        return total, np.array([q.value() for q in squares]).reshape(shape), m2

    def _whole(self) -> FloatArray | None:
        """The values themselves while they fit one block (numpy's own figures), else None."""
        return self._buf[: self._k] if self._summed == 0 else None

    def sum(self) -> FloatArray:
        """Sum (a float64 per column); 0 without values."""
        if not self.n:
            return np.zeros(self._shape)
        x = self._whole()
        return np.sum(x, axis=0) if x is not None else self._figures()[0]

    def mean(self) -> FloatArray:
        """Mean (per column); NaN without values."""
        if not self.n:
            return np.full(self._shape, np.nan)
        x = self._whole()
        return np.mean(x, axis=0) if x is not None else self._figures()[0] / self.n

    def rms(self) -> FloatArray:
        """Root mean square (per column); NaN without values."""
        if not self.n:
            return np.full(self._shape, np.nan)
        x = self._whole()
        if x is not None:
            return np.sqrt(np.mean(x**2, axis=0))
        return np.sqrt(self._figures()[1] / self.n)

    def std(self) -> FloatArray:
        """Standard deviation, ddof 0 (per column); NaN without values."""
        if not self.n:
            return np.full(self._shape, np.nan)
        x = self._whole()
        return np.std(x, axis=0) if x is not None else np.sqrt(self._figures()[2] / self.n)

    def max(self) -> float:
        """Largest value (scalars only); NaN without values or when one is NaN."""
        return float("nan") if self._max is None else float(self._max)

    def min(self) -> float:
        """Smallest value (scalars only); NaN without values or when one is NaN."""
        return float("nan") if self._min is None else float(self._min)
