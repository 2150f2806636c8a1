"""Whatever a person types, validation answers with a Plan or a ProtocolError, never a crash."""

from __future__ import annotations

from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from labrig import filled_lab_path

from rig.config import load_rig_config
from rig.protocol import ProtocolError, loads_protocol
from rig.protocol.parse import STEP_KEYS, TOP_KEYS

ROOT = Path(__file__).resolve().parents[1]
LAB = load_rig_config(filled_lab_path())
WORDS = sorted({*TOP_KEYS, *STEP_KEYS, *(k for ks in STEP_KEYS.values() for k in ks),
                "over", "each", "bead", "from", "to", "step", "points", "force", "lid",
                "accel", "stats", "decimate", "velocity", "wire", "link_lost", "default"})
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(-1e3, 1e3),
                    st.sampled_from(["100 %", "3 Vpp", "0.2 g", "4 h", "1 s", "20 mm",
                                     "33 um/s", "1 kHz", "raw", "auto", "off", "wire",
                                     "1 s every 1 min", "shuffled", "abort", "first", "x"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.sampled_from(WORDS), inner, max_size=3)),
    max_leaves=12)


@settings(derandomize=True, max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(WORDS), VALUES, max_size=5),
       st.lists(st.dictionaries(st.sampled_from(list(STEP_KEYS)), VALUES, min_size=1,
                                max_size=1), max_size=3))
def test_any_document_gives_a_plan_or_a_protocol_error(top, steps):
    doc = {"protocol": "f", **top, "steps": steps}
    doc.pop("rig", None)  # the rig is passed: no file is read
    text = yaml.safe_dump(doc)
    try:
        plan = loads_protocol(text, "f.yaml", rig=LAB)
    except ProtocolError as exc:
        assert exc.problems
        assert all(p.startswith("f.yaml") for p in exc.problems)
    else:
        assert len({u.id for u in plan.units}) == len(plan.units)


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))
    yield path


LIBRARY = {p.name: yaml.safe_load(p.read_text()) for p in
           sorted((ROOT / "protocols").glob("*.yaml"))}


@settings(derandomize=True, max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(LIBRARY)), st.data())
def test_a_library_protocol_with_one_value_changed(name, data):
    doc = yaml.safe_load(yaml.safe_dump(LIBRARY[name]))
    doc.pop("rig", None)
    paths = [p for p in _leaves(doc) if p]
    path = data.draw(st.sampled_from(paths))
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = data.draw(VALUES)
    try:
        plan = loads_protocol(yaml.safe_dump(doc), "f.yaml", rig=LAB)
    except ProtocolError as exc:
        assert exc.problems and all(p.startswith("f.yaml") for p in exc.problems)
    else:
        assert len({u.id for u in plan.units}) == len(plan.units)
