"""The counter-based random streams: distributions, independence, and index purity."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from simulators.packing.noise import Stream, sawtooth, smooth_gaussian

N = 1_000_000


def test_normal_stream_is_standard_normal() -> None:
    z = Stream(7, (1, 0, 0, 1612900)).normal_range(0, N)
    se = 1.0 / np.sqrt(N)
    assert abs(z.mean()) < 5 * se
    assert abs(z.std() - 1.0) < 5 * se / np.sqrt(2.0)
    assert stats.kstest(z, "norm").pvalue > 1e-4
    # The ziggurat's tail (beyond r = 3.654) and wedges: tail masses as the normal's.
    for k in (2.0, 3.0, 3.654, 4.0):
        p = 2 * stats.norm.sf(k)
        assert abs(np.mean(np.abs(z) > k) - p) < 5 * np.sqrt(p * (1 - p) / N)


def test_uniform_stream_is_uniform_and_distinct_from_the_normal_one() -> None:
    s = Stream(7, (1, 1, 0))
    u = s.uniform_at(np.arange(N))
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-4
    assert abs(np.corrcoef(u[:1000], s.normal_at(np.arange(1000)))[0, 1]) < 0.15


def test_neighbours_and_different_keys_are_uncorrelated() -> None:
    a = Stream(0, (1, 0, 0)).normal_range(0, N)
    b = Stream(0, (1, 0, 1)).normal_range(0, N)  # next realization
    c = Stream(1, (1, 0, 0)).normal_range(0, N)  # next seed
    lim = 5.0 / np.sqrt(N)
    for lag in (1, 2, 8192):
        assert abs(np.corrcoef(a[:-lag], a[lag:])[0, 1]) < lim
    assert abs(np.corrcoef(a, b)[0, 1]) < lim
    assert abs(np.corrcoef(a, c)[0, 1]) < lim


@settings(max_examples=50, deadline=None)
@given(first=st.integers(-10**12, 10**12), count=st.integers(0, 3000),
       offset=st.integers(0, 3000), length=st.integers(0, 3000))
def test_value_k_depends_on_k_alone(first: int, count: int, offset: int, length: int) -> None:
    s = Stream(3, (2, 0, 5))
    whole = s.normal_range(first, count + offset + length)
    part = s.normal_range(first + offset, length)
    np.testing.assert_array_equal(part, whole[offset:offset + length])
    idx = np.arange(first, first + count + offset + length)[::-1]
    np.testing.assert_array_equal(s.normal_at(idx), whole[::-1])
    out = np.full(length, 2.0)
    s.add_normal_range(out, first + offset, 3.0)
    np.testing.assert_allclose(out, 2.0 + 3.0 * part, rtol=1e-15, atol=1e-15)


def test_bad_seed_or_key_rejected() -> None:
    with pytest.raises(ValueError):
        Stream(-1, ())
    with pytest.raises(ValueError):
        Stream(0, (1, -2))


def test_fluctuation_shapes_depend_on_x_alone() -> None:
    s = Stream(0, (1, 1, 0))
    x = np.linspace(0.0, 0.05, 20001)
    saw = sawtooth(s, x, 1e-3)
    np.testing.assert_array_equal(sawtooth(s, x[::-1], 1e-3), saw[::-1])
    np.testing.assert_array_equal(sawtooth(s, x[5000:5100], 1e-3), saw[5000:5100])
    # Loading at 1 per spacing between slips, mean ~0, drops at slips.
    assert np.allclose(np.diff(saw)[np.diff(saw) > 0], np.diff(x)[0] / 1e-3)
    assert abs(saw.mean()) < 0.1
    g = smooth_gaussian(Stream(0, (1, 2, 0)), np.linspace(0.0, 2000.0, 400001), 1.0)
    assert abs(g.std() - 1.0) < 0.06 and abs(g.mean()) < 0.1
    assert np.max(np.abs(np.diff(g))) < 0.1  # continuous at this sampling
