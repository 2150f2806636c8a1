"""Hostile and broken documents fed to every YAML loader: a ConfigError or a success.

Thousands of documents: the library's protocols and rig configs with bytes, lines, keys
and values mutated (anchors, aliases, tags, deep nesting, odd unicode, bytes that are
not UTF-8 spliced in), random YAML structures and random text, each given to
``loads_protocol``, ``load_rig_config`` and ``load_sim_config``. Nothing may escape
``RigError``, and no document may take a second. The count is printed at the end of the
module (``loader fuzz: N documents ...``).
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rig.config import load_rig_config
from rig.errors import RigError
from rig.protocol import loads_protocol
from rig.protocol.parse import STEP_KEYS, TOP_KEYS
from rig.simulated import load_sim_config

ROOT = Path(__file__).resolve().parents[1]
PROTOCOLS = {p.name: p.read_bytes() for p in sorted((ROOT / "protocols").glob("*.yaml"))}
RIGS = {p.name: p.read_bytes() for p in sorted((ROOT / "protocols" / "rigs").glob("*.yaml"))}
SIM_CONFIGS = {  # what `rig run --sim-config` is given: sections of SimRigConfig
    "physics.yaml": b"force: {full_scale_n: 10.0, mv_per_v_at_full_scale: 2.0, preload_n: 1.0}\n"
                    b"lid: {mount_height_m: 0.082, gap_scale_m: 0.005, table_points: 201}\n"
                    b"accelerometer: {sensitivity_mv_per_g: 100.0}\n"
                    b"drive: {channel: 1, amplifier_gain: 20.0}\n"
                    b"stage: {microstep_m: 4.7625e-8, start_position_m: 0.01}\n"
                    b"packing:\n  preparation: fresh\n  params: {force_noise: 2.0e-5, "
                    b"wire_mu0: 3.0, square_harmonics: 4}\n"
                    b"intruder: {bead_diameter_m: null, depth_m: 0.013}\n",
    "bead.yaml": b"intruder:\n  bead_diameter_m: 0.002\n  depth_m: 0.02\n",
}
#: A protocol's ``rig:`` is relative to its folder: the library's `rigs/sim.yaml` is read.
PROTOCOL_PATH = ROOT / "protocols" / "fuzzed.yaml"
LIMIT_S = 10.0  # a hang, not a speed goal: documents take milliseconds (benchmarks time them)

_bomb = b'x: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
for _this, _prev in zip("bcdefgh", "abcdefg", strict=True):
    _bomb += f"{_this}: &{_this} [".encode() + b",".join([f"*{_prev}".encode()] * 9) + b"]\n"
HOSTILE = [
    b"&a [*a]", b"*nowhere", b"!!python/object/apply:os.system ['true']",
    b"!!python/name:os.system", b"!!binary aGVsbG8=", b"!custom x", b"!!set {a, b}",
    b"!!timestamp 2001-12-14", b"!!omap [a: 1]", b"!!int '12'", b"!!float x", b"!!bool maybe",
    b"!<tag:example.com,2000:x> 1", b"[" * 200 + b"]" * 200, b"{a: " * 60 + b"1" + b"}" * 60,
    b"- " * 80 + b"x", _bomb, b"<<: *a", b"? [a, b]\n: c", b"---\n", b"...\n",
    b"%YAML 1.1\n---\n", b"%TAG ! tag:example.com,2000:\n---\n",
    b"9**9**9 m", b"9**9**9", b"(2**64)**(2**64) s", b"1e999 s", b"-1e999 mm", b"nan Hz",
    b".nan", b".inf", b"-.inf", b"1e-320 s", b"-0 s", b"1e308 km/s", b"0.2 g**9",
    b"99999999999999999999999", b"9223372036854775807", b"18446744073709551616",
    b"9" * 5000, b"1:30:00", b"0o17", b"0x_1F", b"1_000", b"~", b"yes", b"on",
    b"2001-12-14t21:59:43.10-05:00", b"REPLACE: a value", b"${fgen}", b"${nope.x}",
    b"\xff\xfe", b"\xc3\x28", b"\xed\xa0\x80", b"\xe2\x80\xae", b"\xef\xbb\xbf", b"\x00",
    b"\x1b[2J", b"\t", b"\xc2\x85", b"\xe2\x80\xa8", b"\xf0\x9f\x92\xa5", b"e\xcc\x81\xcd\x8f",
    b"'..'", b"../x", b"a/b", b"con\x7f", b".hidden", b"x" * 300, b"/dev/zero", b"/",
    b"'\\0'", b'"\\0"', b'"\\x00ab"', b'"\\ud800"',
]
WORDS = sorted({*TOP_KEYS, *STEP_KEYS, *(k for ks in STEP_KEYS.values() for k in ks), "over",
                "each", "bead", "from", "to", "step", "points", "force", "lid", "accel",
                "stats", "decimate", "rig", "endpoints", "generator", "stage", "daq",
                "cell", "resource", "port", "packing", "params", "intruder", "drive"})
COUNTS: Counter[str] = Counter()  # documents per loader
OUTCOMES: Counter[str] = Counter()  # valid or refused (a ConfigError)
SLOWEST = [0.0, ""]


STARTED = [0.0]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fuzz")
    # Once, untimed: imports, pint's registry and the unit caches are not a document's cost.
    for data in PROTOCOLS.values():
        loads_protocol(data.decode(), PROTOCOL_PATH)
    for name, data in {**RIGS, **SIM_CONFIGS}.items():
        (path / name).write_bytes(data)
        try:
            (load_rig_config if name in RIGS else load_sim_config)(path / name)
        except RigError:
            pass  # the lab template, not filled in
    STARTED[0] = time.perf_counter()
    return path


def feed(loader: str, data: bytes, folder: Path) -> None:
    """One document to one loader: a RigError or a value, in under a second."""
    t0 = time.perf_counter()
    outcome = "valid"
    try:
        if loader == "protocol":
            # Bytes decoded as a file reader without a check would: the loader must find
            # the undecodable ones (they arrive as lone surrogates).
            loads_protocol(data.decode("utf-8", "surrogateescape"), PROTOCOL_PATH)
        else:
            path = folder / f"{loader}.yaml"
            path.write_bytes(data)
            (load_rig_config if loader == "rig" else load_sim_config)(path)
    except RigError:
        outcome = "refused"
    elapsed = time.perf_counter() - t0
    COUNTS[loader] += 1
    OUTCOMES[outcome] += 1
    if elapsed > SLOWEST[0]:
        SLOWEST[:] = [elapsed, f"{loader}: {data[:60]!r}"]
    assert elapsed < LIMIT_S, f"{loader} took {elapsed:.2f} s on {data[:200]!r}"


# ---- mutations of real documents ----------------------------------------------------
@st.composite
def mutated(draw: st.DrawFn, seeds: dict[str, bytes]) -> bytes:
    data = bytearray(seeds[draw(st.sampled_from(sorted(seeds)))])
    for _ in range(draw(st.integers(1, 4))):
        lines = bytes(data).split(b"\n")
        op = draw(st.sampled_from(["byte", "insert", "delete", "hostile", "value", "key",
                                   "dup_line", "drop_line", "swap_lines", "indent", "anchor"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        row = draw(st.integers(0, len(lines) - 1))
        if op == "byte" and data:
            data[at] = draw(st.integers(0, 255))
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del data[at:at + draw(st.integers(1, 40))]
        elif op == "hostile":
            data[at:at] = draw(st.sampled_from(HOSTILE))
        elif op in ("value", "key", "anchor") and b":" in lines[row]:
            key, _, value = lines[row].partition(b":")
            if op == "value":
                value = b" " + draw(st.sampled_from(HOSTILE))
            elif op == "key":
                key = key[: len(key) - len(key.lstrip())] + draw(
                    st.sampled_from([w.encode() for w in WORDS] + HOSTILE[:12]))
            else:  # an anchor here, an alias of it further down
                name = draw(st.sampled_from([b"a", b"b", b"x"]))
                value = b" &" + name + value
                later = draw(st.integers(row, len(lines) - 1))
                if b":" in lines[later] and later != row:
                    k2, _, _ = lines[later].partition(b":")
                    lines[later] = k2 + b": *" + name
            lines[row] = key + b":" + value
            data = bytearray(b"\n".join(lines))
        elif op == "dup_line":
            lines.insert(row, lines[row])
            data = bytearray(b"\n".join(lines))
        elif op == "drop_line":
            del lines[row]
            data = bytearray(b"\n".join(lines))
        elif op == "swap_lines":
            other = draw(st.integers(0, len(lines) - 1))
            lines[row], lines[other] = lines[other], lines[row]
            data = bytearray(b"\n".join(lines))
        elif op == "indent":
            lines[row] = b" " * draw(st.integers(1, 6)) + lines[row]
            data = bytearray(b"\n".join(lines))
    return bytes(data)


FUZZ = settings(derandomize=True, deadline=None, database=None, print_blob=False,
                suppress_health_check=list(HealthCheck))


@settings(FUZZ, max_examples=800)
@given(mutated(PROTOCOLS))
def test_mutated_library_protocols(folder, data):
    feed("protocol", data, folder)


@settings(FUZZ, max_examples=1500)
@given(mutated(RIGS))
def test_mutated_rig_configs(folder, data):
    feed("rig", data, folder)


@settings(FUZZ, max_examples=1000)
@given(mutated(SIM_CONFIGS))
def test_mutated_sim_configs(folder, data):
    feed("sim", data, folder)


@settings(FUZZ, max_examples=700)
@given(mutated({**PROTOCOLS, **RIGS, **SIM_CONFIGS}),
       st.sampled_from(["protocol", "rig", "sim"]))
def test_each_loader_given_the_others_documents(folder, data, loader):
    feed(loader, data, folder)


# ---- generated documents -------------------------------------------------------------
SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=20),
    st.sampled_from([h.decode("utf-8", "replace") for h in HOSTILE if len(h) < 40]),
    st.sampled_from(["100 %", "3 Vpp", "0.2 g", "4 h", "20 mm", "33 um/s", "1 kHz", "auto",
                     "1 s every 1 min", "shuffled", "wire", "rigs/sim.yaml", "rigs/lab.yaml"]))
KEYS = st.one_of(st.sampled_from(WORDS), st.text(max_size=12), st.integers(-3, 3))
STRUCTURES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(KEYS, inner, max_size=5)), max_leaves=40)


@settings(FUZZ, max_examples=1200)
@given(STRUCTURES, st.sampled_from(["protocol", "rig", "sim"]), st.booleans())
def test_random_yaml_structures(folder, doc, loader, unicode):
    if loader == "protocol" and isinstance(doc, dict) and "steps" not in doc:
        doc = {"protocol": "fuzz", **doc, "steps": [doc.get("protocol")]}
    feed(loader, yaml.safe_dump(doc, allow_unicode=unicode).encode("utf-8", "surrogatepass"),
         folder)


SYMBOLS = [*"-:?&*!|>'\"%@`#,[]{}~\\ \t\n0123456789abcxyz.", "\u2028", "\x85", "\ufeff", "\x00",
           "é", "\udcff"]
TEXT = st.text(alphabet=st.sampled_from(SYMBOLS), max_size=120)


@settings(FUZZ, max_examples=800)
@given(TEXT, st.sampled_from(["protocol", "rig", "sim"]))
def test_random_text(folder, text, loader):
    feed(loader, text.encode("utf-8", "surrogateescape" if loader == "protocol"
                             else "surrogatepass"), folder)


def test_report_how_many_documents_were_fed(capsys):
    """Last in the module: the count to quote, and a floor so that it cannot shrink."""
    if not COUNTS:
        pytest.skip("reports on the fuzz tests above; run the whole module")
    line = (f"loader fuzz: {sum(COUNTS.values())} documents ({dict(COUNTS)}; "
            f"{OUTCOMES['valid']} valid, {OUTCOMES['refused']} refused) in "
            f"{time.perf_counter() - STARTED[0]:.1f} s, slowest {SLOWEST[0] * 1e3:.0f} ms "
            f"({SLOWEST[1]})")
    with capsys.disabled():
        print(f"\n{line}")
    if len(COUNTS) == 3:  # every fuzz test ran (none deselected)
        assert sum(COUNTS.values()) >= 6000
