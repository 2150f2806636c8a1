"""Stateless seeded randomness: value k of a stream depends only on (seed, key, k).

Values come in blocks; block b is drawn from its own numpy Generator seeded by
SeedSequence((seed, *key, b)). A request touching samples n0..n1 builds only the blocks
it covers, so any sub-span, in any order, yields the same values as a longer request:
the simulated DAQ can ask for blocks as it pleases. On top of the streams, two
fluctuation shapes in the pull's travel x: a stick-slip sawtooth and a smooth Gaussian.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

from .params import PackingModelError

__all__ = ["Stream", "sawtooth", "smooth_gaussian"]


def _zigzag(b: NDArray[np.int64]) -> NDArray[np.int64]:
    # SeedSequence wants non-negative entropy; fold negative block numbers in.
    return np.where(b >= 0, 2 * b, -2 * b - 1)


@functools.lru_cache(maxsize=256)
def _block(seed: int, key: tuple[int, ...], b: int, size: int, normal: bool
           ) -> NDArray[np.float64]:
    # Memoised: a DAQ asking for 1 s blocks reuses the random block it sits in.
    entropy = (seed, *key, int(_zigzag(np.int64(b))))
    gen = np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy)))
    values = gen.standard_normal(size) if normal else gen.random(size)
    values.flags.writeable = False
    return values


class Stream:
    """An infinite, indexable sequence of N(0, 1) or U[0, 1) values."""

    def __init__(self, seed: int, key: tuple[int, ...], *, block: int = 8192) -> None:
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise PackingModelError(f"seed must be a non-negative integer, got {seed!r}")
        if any(k < 0 for k in key):
            raise PackingModelError(f"stream key must be non-negative integers, got {key!r}")
        self.seed = int(seed)
        self.key = tuple(int(k) for k in key)
        self.block = int(block)

    def _draw(self, b: int, normal: bool) -> NDArray[np.float64]:
        return _block(self.seed, self.key, int(b), self.block, normal)

    def _range(self, first: int, count: int, normal: bool) -> NDArray[np.float64]:
        if count <= 0:
            return np.empty(0)
        b0, b1 = first // self.block, (first + count - 1) // self.block
        parts = [self._draw(b, normal) for b in range(b0, b1 + 1)]
        start = first - b0 * self.block
        return np.concatenate(parts)[start : start + count]

    def _at(self, index: NDArray[np.int64], normal: bool) -> NDArray[np.float64]:
        idx = np.asarray(index, dtype=np.int64)
        if idx.size == 0:
            return np.empty(idx.shape)
        lo, hi = int(idx.min()), int(idx.max())
        if hi - lo + 1 <= 4 * idx.size + self.block:
            return self._range(lo, hi - lo + 1, normal)[idx - lo]
        # Sparse indices (e.g. fast pulls sampled slowly): build only the blocks touched.
        blocks = np.unique(idx // self.block)
        table = np.stack([self._draw(int(b), normal) for b in blocks])
        return table[np.searchsorted(blocks, idx // self.block), idx % self.block]

    def normal_range(self, first: int, count: int) -> NDArray[np.float64]:
        """Values first .. first + count - 1 of the N(0, 1) stream."""
        return self._range(int(first), int(count), True)

    def add_normal_range(self, out: NDArray[np.float64], first: int, scale: float) -> None:
        """out += scale * values first .. first + out.size - 1, block by block (no copy)."""
        pos, n = 0, out.size
        while pos < n:
            b, off = divmod(first + pos, self.block)
            take = min(self.block - off, n - pos)
            out[pos : pos + take] += scale * self._draw(b, True)[off : off + take]
            pos += take

    def normal_at(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """N(0, 1) values at arbitrary integer indices."""
        return self._at(index, True)

    def uniform_at(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """U[0, 1) values at arbitrary integer indices."""
        return self._at(index, False)


def _slip_positions(
    stream: Stream, cells: NDArray[np.int64], spacing: float
) -> NDArray[np.float64]:
    return (cells + 0.1 + 0.8 * stream.uniform_at(cells)) * spacing


def sawtooth(stream: Stream, x: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """Stick-slip sawtooth in travel ``x`` [m], in units of ``spacing``.

    Slip j sits at x = (j + 0.1 + 0.8 u_j) * spacing, one per cell of length spacing, so
    slips are 0.2 .. 1.8 spacings apart. Between two slips the force loads linearly at a
    constant rate (1 per spacing) and drops at the slip by the load gathered since the
    last one; each loading ramp has zero mean, so the sawtooth does not bias the mean.
    """
    if x.size == 0:
        return np.empty(0)
    lo = int(np.floor(x.min() / spacing)) - 1
    hi = int(np.floor(x.max() / spacing)) + 1
    if hi - lo + 1 <= 4 * x.size + 1024:
        cells = np.arange(lo, hi + 1, dtype=np.int64)
    else:  # far more slips than samples: only those around a sample matter
        c = np.floor(x / spacing).astype(np.int64)
        cells = np.unique(np.concatenate([c - 1, c, c + 1]))
    slips = _slip_positions(stream, cells, spacing)
    # (x - last) - (next - last) / 2 = x - mid: one gather per sample.
    mid = 0.5 * (slips[:-1] + slips[1:])
    out = x - mid[np.searchsorted(slips[1:], x, side="right")]
    out *= 1.0 / spacing
    return out


def smooth_gaussian(stream: Stream, x: NDArray[np.float64], length: float) -> NDArray[np.float64]:
    """Continuous, unit-variance Gaussian fluctuation of correlation length ~``length``.

    Independent N(0, 1) knots every ``length`` of travel, linearly interpolated and
    renormalised so the variance is 1 everywhere, not only at the knots.
    """
    pos = x / length
    knot = np.floor(pos).astype(np.int64)
    s = pos - knot
    g0 = stream.normal_at(knot)
    g1 = stream.normal_at(knot + 1)
    return ((1.0 - s) * g0 + s * g1) / np.sqrt((1.0 - s) ** 2 + s * s)
