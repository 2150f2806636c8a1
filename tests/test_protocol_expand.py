"""Expansion into units: counts, stable unique ids, orders (hypothesis properties)."""

from __future__ import annotations

import collections
import re
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from labrig import filled_lab_path

from rig.config import load_rig_config
from rig.protocol import loads_protocol
from rig.protocol.expand import sweep_order

ROOT = Path(__file__).resolve().parents[1]
LAB = load_rig_config(filled_lab_path())
VELOCITIES = ["1 um/s", "3.3 um/s", "10 um/s", "33 um/s", "1 mm/s"]
VIBRATIONS = ["0 %", "50 %", "100 %", "3 Vpp"]
FAST = settings(derandomize=True, max_examples=40, deadline=None)


def _protocol(nv: int, nvib: int, repeats: int, order: str, tares: int,
              seed: int | None) -> str:
    lines = ["protocol: p", *([f"seed: {seed}"] if seed is not None else []), "steps:"]
    lines += ["  - tare: {}"] * tares
    lines += ["  - sweep:",
              f"      over: {{velocity: [{', '.join(VELOCITIES[:nv])}], "
              f"vibration: [{', '.join(VIBRATIONS[:nvib])}]}}",
              f"      repeats: {repeats}", f"      order: {order}", "      each:",
              "        - prepare: {vibration: 100 %, duration: 1 min}",
              "        - pull: {distance: 1 mm, return: true}"]
    lines += ["  - home"] * (tares % 2)
    return "\n".join(lines) + "\n"


plans = st.tuples(st.integers(1, 5), st.integers(1, 4), st.integers(1, 4),
                  st.sampled_from(["sequential", "shuffled", "interleaved"]),
                  st.integers(0, 3), st.integers(0, 2**63 - 1))


@FAST
@given(plans)
def test_units_count_ids_and_orders(args):
    nv, nvib, repeats, order, tares, seed = args
    text = _protocol(nv, nvib, repeats, order, tares, seed)
    a = loads_protocol(text, "p.yaml", rig=LAB)
    b = loads_protocol(text, "p.yaml", rig=LAB)
    n_sweep = nv * nvib * repeats
    assert len(a.units) == n_sweep + tares + tares % 2
    ids = [u.id for u in a.units]
    assert len(set(ids)) == len(ids)
    assert ids == [u.id for u in b.units]  # same text and seed: same ids, same order
    assert all(re.fullmatch(r"u\d{4}-[a-z0-9-]+", i) for i in ids)
    # The ids do not depend on the order: a sequential version has the same set.
    seq = loads_protocol(text.replace(f"order: {order}", "order: sequential"), "p.yaml",
                         rig=LAB)
    assert sorted(ids) == sorted(u.id for u in seq.units)
    assert [u.id for u in seq.units] == sorted(u.id for u in seq.units)
    combos = collections.Counter((u.params["velocity_m_s"], u.params["vibration"])
                                 for u in a.units if "sweep" in u.params)
    assert len(combos) == nv * nvib and set(combos.values()) == {repeats}


@FAST
@given(st.integers(1, 30), st.integers(1, 6), st.integers(0, 2**32))
def test_shuffled_is_the_seeded_permutation(n, repeats, seed):
    got = sweep_order(n, repeats, "shuffled", seed)
    canonical = [(p, r) for p in range(n) for r in range(repeats)]
    assert sorted(got) == canonical
    perm = np.random.Generator(np.random.PCG64(seed)).permutation(n * repeats)
    assert got == [canonical[i] for i in perm]


@FAST
@given(st.integers(1, 30), st.integers(1, 4).map(lambda k: 2 * k))
def test_interleaved_decorrelates_linear_drift(n, repeats):
    order = sweep_order(n, repeats, "interleaved", None)
    assert sorted(order) == [(p, r) for p in range(n) for r in range(repeats)]
    mean_time = collections.defaultdict(list)
    for t, (p, _) in enumerate(order):
        mean_time[p].append(t)
    means = [np.mean(mean_time[p]) for p in range(n)]
    assert np.allclose(means, means[0])  # every point sits at the same mean time
    # and each pass visits every point once
    for r in range(repeats):
        assert sorted(p for p, rr in order if rr == r) == list(range(n))


def test_sequential_repeats_a_point_back_to_back():
    assert sweep_order(2, 3, "sequential", None) == [(0, 0), (0, 1), (0, 2),
                                                      (1, 0), (1, 1), (1, 2)]
    assert sweep_order(3, 2, "interleaved", None) == [(0, 0), (1, 0), (2, 0),
                                                       (2, 1), (1, 1), (0, 1)]


def test_seed_is_drawn_recorded_and_reusable():
    text = _protocol(3, 2, 2, "shuffled", 0, None)
    first = loads_protocol(text, "p.yaml", rig=LAB)
    assert isinstance(first.seed, int)
    again = loads_protocol(text, "p.yaml", rig=LAB, seed=first.seed)
    assert [u.id for u in again.units] == [u.id for u in first.units]
    other = loads_protocol(text, "p.yaml", rig=LAB, seed=first.seed + 1)
    assert sorted(u.id for u in other.units) == sorted(u.id for u in first.units)


def test_no_seed_when_nothing_is_shuffled():
    assert loads_protocol(_protocol(2, 1, 2, "sequential", 1, None), "p.yaml",
                          rig=LAB).seed is None


def test_sweep_values_fill_only_missing_parameters():
    plan = loads_protocol(_protocol(2, 2, 1, "sequential", 0, None), "p.yaml", rig=LAB)
    for unit in plan.units:
        prepare, pull = unit.steps
        assert prepare.vibration.value == 1.0  # its own, not the sweep's
        assert pull.velocity_m_s == unit.params["velocity_m_s"]
        assert pull.vibration.kind == unit.params["vibration_kind"]
