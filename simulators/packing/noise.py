"""Stateless seeded randomness: value k of a stream depends only on (seed, key, k).

Counter-based: value k is a pure function of a 64-bit hash of (seed, key) and of k, so
any sub-span, in any order, yields the same values as a longer request, and the
simulated DAQ can ask for samples as it pleases. The uniform bits are SplitMix64's
output for state h + (k + 1) * gamma (Steele, Lea & Flood 2014), whose stream passes
BigCrush; a normal value is drawn from them by Marsaglia & Tsang's ziggurat (256
layers, 52-bit mantissas, the layout of numpy's): one 64-bit draw per value 99 % of the
time, and the rare wedge or tail rejections draw from a sub-stream of the same k.
Kernels are compiled with numba (cached on disk). On top of the streams, two
fluctuation shapes in the pull's travel x: a stick-slip sawtooth and a smooth Gaussian.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .params import PackingModelError

__all__ = ["Stream", "sawtooth", "smooth_gaussian"]

_MASK = (1 << 64) - 1
_GAMMA_INT = 0x9E3779B97F4A7C15
_G = np.uint64(_GAMMA_INT)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_SUB = np.uint64(0xD1B54A32D192ED03)  # salt of the rejection sub-streams
_ONE = np.uint64(1)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_S8, _S1 = np.uint64(8), np.uint64(1)
_LOW8 = np.uint64(0xFF)
_LOW52 = np.uint64(0x000FFFFFFFFFFFFF)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53


def _mix_py(z: int) -> int:
    z &= _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


@functools.lru_cache(maxsize=4096)  # a DAQ read builds its streams anew: hash them once
def _key_hash(seed: int, key: tuple[int, ...], normal: bool) -> np.uint64:
    """64-bit hash of (seed, key, kind of values): each stream's counter offset."""
    h = 0x243F6A8885A308D3 ^ (1 if normal else 2)
    for value in (seed, len(key), *key):
        chunks = [value & _MASK]
        value >>= 64
        while value:  # integers wider than 64 bits: every bit counts
            chunks.append(value & _MASK)
            value >>= 64
        for c in chunks:
            h = _mix_py((h + _GAMMA_INT) ^ c)
        h = _mix_py(h + len(chunks))
    return np.uint64(h)


def _ziggurat_tables() -> tuple[NDArray[np.uint64], NDArray[np.float64], NDArray[np.float64]]:
    """Marsaglia & Tsang's tables for 256 layers of equal area v, tail from r."""
    r, v, m1 = 3.6541528853610088, 0.00492867323399, 2.0**52
    ki = np.zeros(256, np.uint64)
    wi = np.zeros(256)
    fi = np.zeros(256)
    dn = tn = r
    q = v / math.exp(-0.5 * dn * dn)
    ki[0] = np.uint64((dn / q) * m1)
    wi[0], wi[255] = q / m1, dn / m1
    fi[0], fi[255] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(254, 0, -1):
        dn = math.sqrt(-2.0 * math.log(v / dn + math.exp(-0.5 * dn * dn)))
        ki[i + 1] = np.uint64((dn / tn) * m1)
        tn = dn
        fi[i] = math.exp(-0.5 * dn * dn)
        wi[i] = dn / m1
    return ki, wi, fi


_KI, _WI, _FI = _ziggurat_tables()
_R = 3.6541528853610088
_INV_R = 1.0 / _R


@njit(inline="always", cache=True)
def _mix(z: np.uint64) -> np.uint64:  # SplitMix64's output function
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(inline="always", cache=True)
def _bits(h: np.uint64, k: np.int64) -> np.uint64:
    return _mix(h + (np.uint64(k) + _ONE) * _G)


@njit(inline="always", cache=True)
def _unit(bits: np.uint64) -> float:
    return float(bits >> _S11) * _TO_UNIT


@njit(cache=True, nogil=True)
def _normal(h: np.uint64, k: np.int64) -> float:
    """Value k of the N(0, 1) stream with hash h."""
    r = _bits(h, k)
    sub = np.uint64(0)
    j = np.uint64(0)
    while True:
        idx = r & _LOW8
        r >>= _S8
        negative = (r & _S1) != 0
        rabs = (r >> _S1) & _LOW52
        x = float(rabs) * _WI[idx]
        if negative:
            x = -x
        if rabs < _KI[idx]:
            return x
        # Rejections (0.7 %): further draws from sample k's own sub-stream.
        if j == 0:
            sub = _mix(_bits(h ^ _SUB, k))
        if idx == 0:  # the tail beyond r
            while True:
                j += _ONE
                xx = -_INV_R * math.log1p(-_unit(_mix(sub + j * _G)))
                j += _ONE
                yy = -math.log1p(-_unit(_mix(sub + j * _G)))
                if yy + yy > xx * xx:
                    return -(_R + xx) if negative else _R + xx
        j += _ONE
        u = _unit(_mix(sub + j * _G))
        if (_FI[idx - 1] - _FI[idx]) * u + _FI[idx] < math.exp(-0.5 * x * x):
            return x
        j += _ONE
        r = _mix(sub + j * _G)


@njit(cache=True, nogil=True)
def _add_normal_range(out: NDArray[np.float64], h: np.uint64, first: int, scale: float
                      ) -> None:
    for i in range(out.size):
        out[i] += scale * _normal(h, first + i)


@njit(cache=True, nogil=True)
def _normal_at(h: np.uint64, index: NDArray[np.int64], out: NDArray[np.float64]) -> None:
    for i in range(index.size):
        out[i] = _normal(h, index[i])


@njit(cache=True, nogil=True)
def _uniform_at(h: np.uint64, index: NDArray[np.int64], out: NDArray[np.float64]) -> None:
    for i in range(index.size):
        out[i] = _unit(_bits(h, index[i]))


class Stream:
    """An infinite, indexable sequence of N(0, 1) or U[0, 1) values.

    ``block`` is accepted for compatibility and ignored: values are per index.
    """

    def __init__(self, seed: int, key: tuple[int, ...], *, block: int = 8192) -> None:
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise PackingModelError(f"seed must be a non-negative integer, got {seed!r}")
        if any(k < 0 for k in key):
            raise PackingModelError(f"stream key must be non-negative integers, got {key!r}")
        self.seed = int(seed)
        self.key = tuple(int(k) for k in key)
        self.block = int(block)
        self.normal_hash = _key_hash(self.seed, self.key, True)
        self.uniform_hash = _key_hash(self.seed, self.key, False)

    def normal_range(self, first: int, count: int) -> NDArray[np.float64]:
        """Values first .. first + count - 1 of the N(0, 1) stream."""
        out = np.zeros(max(0, int(count)))
        _add_normal_range(out, self.normal_hash, int(first), 1.0)
        return out

    def add_normal_range(self, out: NDArray[np.float64], first: int, scale: float) -> None:
        """out += scale * values first .. first + out.size - 1 (no temporaries)."""
        _add_normal_range(out, self.normal_hash, int(first), float(scale))

    def normal_at(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """N(0, 1) values at arbitrary integer indices."""
        idx = np.asarray(index, dtype=np.int64)
        out = np.empty(idx.shape)
        _normal_at(self.normal_hash, idx.reshape(-1), out.reshape(-1))
        return out

    def uniform_at(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """U[0, 1) values at arbitrary integer indices."""
        idx = np.asarray(index, dtype=np.int64)
        out = np.empty(idx.shape)
        _uniform_at(self.uniform_hash, idx.reshape(-1), out.reshape(-1))
        return out


@njit(inline="always", cache=True)
def _slip(h: np.uint64, cell: np.int64, spacing: float) -> float:
    # Slip j sits at (j + 0.1 + 0.8 u_j) * spacing: inside its own cell, 0.2 .. 1.8 apart.
    return (cell + 0.1 + 0.8 * _unit(_bits(h, cell))) * spacing


@njit(cache=True, nogil=True)
def saw_mid(h: np.uint64, x: float, spacing: float, cell: np.int64, p_prev: float,
            p_here: float, p_next: float) -> tuple[np.int64, float, float, float, float]:
    """The midpoint of the two slips around travel ``x``, for the sawtooth
    (x - last) - (next - last) / 2 = x - mid; the slips of ``x``'s cell are recomputed
    only when x leaves the cell given (the new cell and slips are returned)."""
    c = np.int64(math.floor(x / spacing))
    if c != cell:
        cell = c
        p_prev = _slip(h, c - 1, spacing)
        p_here = _slip(h, c, spacing)
        p_next = _slip(h, c + 1, spacing)
    mid = 0.5 * (p_here + p_next) if x >= p_here else 0.5 * (p_prev + p_here)
    return cell, p_prev, p_here, p_next, mid


@njit(cache=True, nogil=True)
def _sawtooth(h: np.uint64, x: NDArray[np.float64], spacing: float, scale: float,
              out: NDArray[np.float64]) -> None:
    """out += scale * sawtooth(x); the slips around the last sample are remembered."""
    inv = 1.0 / spacing
    cell = np.int64(-(2**62))
    p_prev = p_here = p_next = 0.0
    for i in range(x.size):
        xi = x[i]
        cell, p_prev, p_here, p_next, mid = saw_mid(h, xi, spacing, cell, p_prev, p_here,
                                                    p_next)
        out[i] += scale * ((xi - mid) * inv)


@njit(cache=True, nogil=True)
def _smooth_gaussian(h: np.uint64, x: NDArray[np.float64], length: float, scale: float,
                     out: NDArray[np.float64]) -> None:
    """out += scale * smooth_gaussian(x); the knots around the last sample are remembered."""
    knot = np.int64(-(2**62))
    g0 = g1 = 0.0
    for i in range(x.size):
        pos = x[i] / length
        k = np.int64(math.floor(pos))
        if k != knot:
            g0 = g1 if k == knot + 1 else _normal(h, k)
            g1 = _normal(h, k + 1)
            knot = k
        s = pos - k
        out[i] += scale * (((1.0 - s) * g0 + s * g1) / math.sqrt((1.0 - s) ** 2 + s * s))


def sawtooth(stream: Stream, x: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """Stick-slip sawtooth in travel ``x`` [m], in units of ``spacing``.

    Slip j sits at x = (j + 0.1 + 0.8 u_j) * spacing, one per cell of length spacing, so
    slips are 0.2 .. 1.8 spacings apart. Between two slips the force loads linearly at a
    constant rate (1 per spacing) and drops at the slip by the load gathered since the
    last one; each loading ramp has zero mean, so the sawtooth does not bias the mean.
    """
    xs = np.ascontiguousarray(x, dtype=np.float64)
    out = np.zeros(xs.shape)
    _sawtooth(stream.uniform_hash, xs.reshape(-1), float(spacing), 1.0, out.reshape(-1))
    return out


def smooth_gaussian(stream: Stream, x: NDArray[np.float64], length: float) -> NDArray[np.float64]:
    """Continuous, unit-variance Gaussian fluctuation of correlation length ~``length``.

    Independent N(0, 1) knots every ``length`` of travel, linearly interpolated and
    renormalised so the variance is 1 everywhere, not only at the knots.
    """
    xs = np.ascontiguousarray(x, dtype=np.float64)
    out = np.zeros(xs.shape)
    _smooth_gaussian(stream.normal_hash, xs.reshape(-1), float(length), 1.0,
                     out.reshape(-1))
    return out
