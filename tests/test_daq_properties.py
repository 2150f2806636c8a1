"""Properties of the lid calibration curve and of the modules' rate coercion."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nidaqmx._stubs import nidaqmx_pb2 as pb

from drivers.daq import LidCurve
from simulators.daq import MODELS, coerce_rate
from simulators.daq.ni import NiFault
from simulators.daq.source import sine
from simulators.daq.wire import ReadReply


@st.composite
def curves(draw):
    n = draw(st.integers(2, 12))
    steps = st.floats(1e-3, 5.0)
    dv = draw(st.lists(steps, min_size=n - 1, max_size=n - 1))
    dh = draw(st.lists(st.floats(1e-5, 1e-2), min_size=n - 1, max_size=n - 1))
    v0 = draw(st.floats(-10.0, 0.0))
    sign = draw(st.sampled_from([1.0, -1.0]))
    volts = v0 + np.concatenate([[0.0], np.cumsum(dv)])
    metres = 0.05 + sign * np.concatenate([[0.0], np.cumsum(dh)])
    return LidCurve.from_points(volts, metres)


@settings(max_examples=200, deadline=None)
@given(curves(), st.lists(st.floats(0.0, 1.0), min_size=2, max_size=50))
def test_lid_curve_is_monotone_and_inverts(curve, fractions):
    lo, hi = curve.volts[0], curve.volts[-1]
    v = np.sort(lo + (hi - lo) * np.asarray(fractions))
    h = curve.height(v)
    d = np.diff(h)
    assert np.all(d >= -1e-15) if curve.metres[-1] > curve.metres[0] else np.all(d <= 1e-15)
    span_v = hi - lo
    np.testing.assert_allclose(curve.volts_at(h), v, atol=1e-9 * max(1.0, span_v))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(MODELS)), st.floats(1.0, 1e5))
def test_coerced_rate_is_allowed_and_never_below_the_request(product, requested):
    model = MODELS[product]
    if requested > model.max_rate:
        with pytest.raises(NiFault):
            coerce_rate(model, requested)
        return
    actual = coerce_rate(model, requested)
    divisor = model.base_rate / actual
    assert divisor == pytest.approx(round(divisor), abs=1e-6)
    if model.max_divisor:
        assert 1 <= round(divisor) <= model.max_divisor
    slowest = model.base_rate / model.max_divisor if model.max_divisor else 0.0
    assert actual >= min(requested, model.max_rate) * (1 - 1e-12) or actual == slowest
    # The next slower allowed rate would be below the request: this is the closest above.
    if round(divisor) < (model.max_divisor or 10**12):
        assert model.base_rate / (round(divisor) + 1) < requested * (1 + 1e-12)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 10**11), st.integers(0, 2100), st.floats(0.0, 0.5))
def test_fast_sine_matches_an_exact_phase_reference(first, count, r):
    exact = Fraction(r)
    step = max(1, count // 40)  # exact phases are slow: check every step-th sample
    idx = list(range(0, count, step))
    ref = [math.sin(2 * math.pi * float(exact * (first + i) % 1)) for i in idx]
    got = sine(first, count, r)
    assert got.shape == (count,)
    np.testing.assert_allclose(got[idx], ref, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(allow_nan=False), max_size=300), st.integers(0, 2**31 - 1))
def test_hand_encoded_read_reply_parses_as_protobuf(values, samps):
    reply = ReadReply(len(values), samps)
    reply.values[:] = values
    msg = pb.ReadAnalogF64Response.FromString(reply.encode())
    assert list(msg.read_array) == values
    assert (msg.samps_per_chan_read, msg.status) == (samps, 0)
