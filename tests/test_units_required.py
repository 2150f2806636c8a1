"""A dimensional quantity carries its unit: a bare number (``duration: 4``) is an error
naming the file, the line, the key and the forms meant, in protocols and rig configs;
0 is accepted bare (the same in every unit); counts and fractions stay bare."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.config import load_rig_config
from rig.errors import EXIT_INVALID, ConfigError
from rig.protocol import ProtocolError, loads_protocol
from rig.units import to_si
from tests.rigtexts import MINIMAL_RIG, PORTS

ROOT = Path(__file__).resolve().parents[1]
FAST = settings(derandomize=True, max_examples=40, deadline=None)

# (key as shown in the message, line, the steps with {v}, the SI value in the plan,
#  [(unit, SI per unit, range of the number written)])
_S = [("s", 1.0, (1, 1000)), ("min", 60.0, (1, 1000)), ("h", 3600.0, (1, 100))]
PROTOCOL_KEYS = [
    ("steps[0].prepare.duration", 3, "  - prepare: {{vibration: 100 %, duration: {v}}}\n",
     lambda p: p.units[0].steps[0].duration_s, _S),
    ("steps[0].wait.duration", 3, "  - wait: {{duration: {v}}}\n",
     lambda p: p.units[0].steps[0].duration_s, _S),
    ("steps[0].pull.velocity", 3,
     "  - pull: {{vibration: 0 %, velocity: {v}, distance: 5 mm}}\n",
     lambda p: p.units[0].steps[0].velocity_m_s,
     [("um/s", 1e-6, (1, 1000)), ("mm/s", 1e-3, (0.01, 5))]),
    ("steps[0].pull.distance", 3,
     "  - pull: {{vibration: 0 %, velocity: 1 mm/s, distance: {v}}}\n",
     lambda p: p.units[0].steps[0].distance_m,
     [("mm", 1e-3, (0.01, 100)), ("um", 1e-6, (1, 1000))]),
    ("steps[0].pull.settle", 3,
     "  - pull: {{vibration: 0 %, velocity: 1 mm/s, distance: 5 mm, settle: {v}}}\n",
     lambda p: p.units[0].steps[0].settle_s, _S),
    ("steps[0].sweep.over.velocity[1]", 6,  # the line of the element itself
     "  - sweep:\n      over:\n        velocity: [1 mm/s,\n          {v}]\n"
     "      each:\n        - pull: {{vibration: 0 %, distance: 5 mm}}\n",
     lambda p: p.units[1].steps[0].velocity_m_s,
     [("um/s", 1e-6, (1, 1000)), ("mm/s", 1e-3, (0.01, 5))]),
]
INTERLOCK_KEYS = [
    ("interlocks.lid_jump", "lid_jump: {v}", lambda p: p.interlocks.lid_jump_m,
     [("mm", 1e-3, (0.01, 100))]),
    ("interlocks.settle", "settle: {v}", lambda p: p.interlocks.settle_s, _S),
    ("interlocks.accel_rms.max", "accel_rms: {{max: {v}}}",
     lambda p: p.interlocks.accel_rms_max_m_s2,
     [("g", 9.80665, (0.01, 10)), ("m/s**2", 1.0, (0.1, 100))]),
]

bare = st.one_of(st.integers(-10**9, 10**9).filter(lambda n: n != 0),
                 st.floats(allow_nan=False, allow_infinity=False, width=64).filter(
                     lambda x: x != 0 and abs(x) < 1e300))


def _protocol(steps: str, top: str = "") -> str:
    return f"protocol: u\n{top}steps:\n{steps}"


def _problems(text: str) -> list[str]:
    with pytest.raises(ProtocolError) as err:
        loads_protocol(text, "u.yaml")
    return err.value.problems


def _no_unit(where: str, number: object) -> re.Pattern[str]:
    written = re.escape(repr(number) if isinstance(number, float) else str(number))
    return re.compile(rf"^{re.escape(where)}: '?{written}'? has no unit: write e\.g\. \"")


def _no_unit_any(where: str) -> re.Pattern[str]:
    return re.compile(rf"^{re.escape(where)}: \S+ has no unit: write e\.g\. \"")


# ---- the rule, on every dimensional key of a protocol -------------------------------------
@FAST
@given(case=st.sampled_from(PROTOCOL_KEYS), number=bare)
def test_a_bare_number_for_a_step_quantity_is_refused_at_its_line(case, number):
    key, line, steps, _, _ = case
    problems = _problems(_protocol(steps.format(v=number)))
    assert any(_no_unit_any(f"u.yaml:{line} {key}").match(p) for p in problems), problems


@FAST
@given(case=st.sampled_from(INTERLOCK_KEYS), number=bare)
def test_a_bare_number_for_an_interlock_is_refused_at_its_line(case, number):
    key, written, _, _ = case
    top = "interlocks: {" + written.format(v=number) + "}\n"
    problems = _problems(_protocol("  - tare\n", top))
    assert any(_no_unit_any(f"u.yaml:2 {key}").match(p) for p in problems), problems


@FAST
@given(case=st.sampled_from(PROTOCOL_KEYS), data=st.data())
def test_with_its_unit_a_step_quantity_is_read_in_si(case, data):
    _, _, steps, get, units = case
    unit, scale, (lo, hi) = data.draw(st.sampled_from(units))
    number = data.draw(st.floats(lo, hi))
    plan = loads_protocol(_protocol(steps.format(v=f"{number!r} {unit}")), "u.yaml")
    assert math.isclose(get(plan), number * scale, rel_tol=1e-12)


@FAST
@given(case=st.sampled_from(INTERLOCK_KEYS), data=st.data())
def test_with_its_unit_an_interlock_is_read_in_si(case, data):
    _, written, get, units = case
    unit, scale, (lo, hi) = data.draw(st.sampled_from(units))
    number = data.draw(st.floats(lo, hi))
    top = "interlocks: {" + written.format(v=f"{number!r} {unit}") + "}\n"
    plan = loads_protocol(_protocol("  - tare\n", top), "u.yaml")
    assert math.isclose(get(plan), number * scale, rel_tol=1e-12)


@FAST
@given(unit=st.sampled_from(["s", "m", "m/s", "Hz", "V", "m/s**2", "kg", "m**2", "N/m"]),
       number=bare)
def test_to_si_refuses_any_bare_non_zero_number_where_a_unit_is_due(unit, number):
    for written in (number, str(number)):
        with pytest.raises(ConfigError, match=_no_unit("f.yaml:3 k", written)):
            to_si(written, unit, where="f.yaml:3 k")


@FAST
@given(number=st.floats(-1e6, 1e6))
def test_a_pure_number_stays_bare(number):
    assert to_si(number, "") == number and to_si(repr(number), "") == number


def test_the_message_names_the_key_and_the_forms_meant():
    (problem,) = _problems(_protocol("  - prepare: {vibration: 100 %, duration: 4}\n"))
    assert problem == ('u.yaml:3 steps[0].prepare.duration: 4 has no unit: write e.g. '
                       '"4 h" or "4 s"')
    problems = _problems(_protocol("  - pull: {vibration: 0 %, velocity: 0.001, "
                                   "distance: 4}\n"))
    assert problems == [
        'u.yaml:3 steps[0].pull.velocity: 0.001 has no unit: write e.g. "0.001 mm/s" or '
        '"0.001 um/s" ("1 mm/s" if it was meant in m/s)',
        'u.yaml:3 steps[0].pull.distance: 4 has no unit: write e.g. "4 mm" ("4 m" if it '
        'was meant in m)']
    (problem,) = _problems(_protocol("  - frequency_response: {frequencies: [400], "
                                     "vibration: 100 %}\n"))
    assert problem.startswith("u.yaml:3 steps[0].frequency_response.frequencies[0]: 400 has "
                              'no unit: write e.g. "400 Hz"')
    (problem,) = _problems(_protocol("  - pull: {vibration: 0 %, velocity: 1 mm/s, "
                                     "distance: 5 mm, intruder: {bead: 2}}\n"))
    assert re.match(r'u\.yaml:3 steps\[0\]\.pull\.intruder: 2 has no unit: write e\.g\. '
                    r'"2 mm"', problem)
    # A quoted number is as bare as an unquoted one.
    (problem,) = _problems(_protocol("  - wait: {duration: '30'}\n"))
    assert problem.startswith("u.yaml:3 steps[0].wait.duration: '30' has no unit")


def test_record_rates_and_intervals_carry_their_units():
    problems = _problems(_protocol("  - pull: {vibration: 0 %, velocity: 1 mm/s, distance: "
                                   "5 mm,\n      record: {force: 1000, lid: {stats: 1}, "
                                   "accel: '5 s every 60'}}\n"))
    assert problems == [
        'u.yaml:4 steps[0].pull.record.force: 1000 has no unit: write e.g. "1000 Hz"',
        'u.yaml:4 steps[0].pull.record.lid: 1 has no unit: write e.g. "1 h" or "1 s"',
        "u.yaml:4 steps[0].pull.record.accel: '60' has no unit: write e.g. \"60 h\" or "
        '"60 s"']
    plan = loads_protocol(_protocol("  - pull: {vibration: 0 %, velocity: 1 mm/s, distance: "
                                    "5 mm, record: {force: 1 kHz, lid: {stats: 1 s}}}\n"),
                          "u.yaml")
    assert plan.units[0].steps[0].record["force"].rate_hz == 1000.0
    assert plan.units[0].steps[0].record["lid"].interval_s == 1.0


def test_zero_is_accepted_bare_and_counts_and_fractions_stay_bare():
    plan = loads_protocol(_protocol(
        "  - pull: {vibration: 0 %, velocity: 1 mm/s, distance: 5 mm, settle: 0}\n"
        "  - sweep:\n      over: {velocity: [1 mm/s]}\n      repeats: 3\n"
        "      each:\n        - pull: {vibration: 0 %, distance: 5 mm}\n",
        "seed: 7\ninterlocks: {lid_jump: 1 mm, settle: 0, hysteresis: 0.25}\n"
        "on_fault: {default: retry, retries: 2}\n"), "u.yaml")
    assert plan.units[0].steps[0].settle_s == 0.0
    assert plan.interlocks.settle_s == 0.0 and plan.interlocks.hysteresis == 0.25
    assert len(plan.units) == 4  # 1 + 3 repeats
    # '%' is a fraction's unit: 25 % is the same as 0.25
    plan = loads_protocol(_protocol("  - tare\n", "interlocks: {hysteresis: 25 %}\n"),
                          "u.yaml")
    assert plan.interlocks.hysteresis == 0.25


def test_every_protocol_of_the_library_carries_its_units():
    for path in sorted((ROOT / "protocols").glob("*.yaml")):
        loads_protocol(path.read_text(encoding="utf-8"), path)  # raises on a bare number


# ---- the command line ---------------------------------------------------------------------
def test_rig_validate_refuses_a_forgotten_unit_with_the_invalid_code(tmp_path):
    bad = tmp_path / "forgot.yaml"
    bad.write_text("protocol: forgot\nsteps:\n  - prepare: {vibration: 100 %, duration: 4}\n"
                   "  - pull: {vibration: 0 %, velocity: 1 mm/s, distance: 5 mm}\n")
    done = subprocess.run([sys.executable, "-m", "rig.cli", "validate", str(bad)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == EXIT_INVALID, done.stdout + done.stderr
    assert (f'{bad}:3 steps[0].prepare.duration: 4 has no unit: write e.g. "4 h" or "4 s"'
            in done.stdout + done.stderr)


# ---- rig configs --------------------------------------------------------------------------
RIG = MINIMAL_RIG.replace("rig: bench-test", "rig: units-test")
# key, unit written, SI per unit, range of the number, the value read back
CELL = [("wire_depth", "mm", 1e-3, (1, 100)), ("grain_diameter", "um", 1e-6, (10, 5000)),
        ("grain_density", "kg/m**3", 1.0, (100, 20000)), ("probe_stiffness", "N/m", 1.0,
                                                            (1, 1e7)),
        ("cell_length", "mm", 1e-3, (10, 1000)), ("wire_surface", "mm**2", 1e-6, (1, 1e4)),
        ("grain_mass", "g", 1e-3, (1, 5000))]
GENERATOR = [("frequency", "Hz", 1.0, (1, 1e6)), ("timeout", "ms", 1e-3, (10, 60000)),
             ("output_load", "ohm", 1.0, (50, 10000))]


def _rig(folder: Path, text: str) -> Path:
    (folder / "ports.json").write_text(json.dumps(PORTS))
    path = folder / "rig.yaml"
    path.write_text(text)
    return path


def _with(section: str, key: str, value: str) -> str:
    anchor = {"cell": "cell:\n", "generator": "  resource: ${fgen}\n"}[section]
    indent = "  "
    return RIG.replace(anchor, f"{anchor}{indent}{key}: {value}\n")


def _line(text: str, key: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1)
                if line.strip().startswith(f"{key}:"))


@FAST
@given(case=st.sampled_from([("cell", *c) for c in CELL] +
                            [("generator", *g) for g in GENERATOR]), number=bare)
def test_a_bare_number_in_a_rig_config_is_refused_at_its_line(tmp_path_factory, case, number):
    section, key = case[0], case[1]
    text = _with(section, key, str(number))
    path = _rig(tmp_path_factory.mktemp("rig"), text)
    with pytest.raises(ConfigError, match=_no_unit_any(f"{path}:{_line(text, key)} "
                                                       f"{section}.{key}")):
        load_rig_config(path)


@FAST
@given(case=st.sampled_from([("cell", *c) for c in CELL] +
                            [("generator", *g) for g in GENERATOR]), data=st.data())
def test_with_its_unit_a_rig_config_value_is_read_in_si(tmp_path_factory, case, data):
    section, key, unit, scale, (lo, hi) = case
    number = data.draw(st.floats(lo, hi))
    path = _rig(tmp_path_factory.mktemp("rig"), _with(section, key, f"{number!r} {unit}"))
    got = getattr(getattr(load_rig_config(path), section), key)
    assert math.isclose(got, number * scale, rel_tol=1e-12)


def test_rig_config_messages_and_the_keys_that_name_their_unit(tmp_path):
    text = _with("cell", "lid_offset", "-0.002")
    with pytest.raises(ConfigError) as err:
        load_rig_config(_rig(tmp_path, text))
    assert str(err.value) == (f'{tmp_path / "rig.yaml"}:12 cell.lid_offset: -0.002 has no '
                              'unit: write e.g. "-0.002 mm" ("-2 mm" if it was meant in m)')
    text = _with("generator", "timeout", "2")
    with pytest.raises(ConfigError, match=r'rig\.yaml:5 generator\.timeout: 2 has no unit: '
                                          r'write e\.g\. "2 s" or "2 ms"$'):
        load_rig_config(_rig(tmp_path, text))
    # 0 is bare; INF is the high-impedance load; a key named for its unit takes a number.
    text = (_with("cell", "lid_offset", "0").replace("  resource: ${fgen}\n",
            "  resource: ${fgen}\n  output_load: INF\n  voltage_limit_low: -2.5 V\n"
            "  voltage_limit_high: 2.5 V\n  max_drive_vpp: 5.0\n")
            .replace("  port: ${stage}\n", "  port: ${stage}\n  travel_max_m: 0.05\n"))
    rig = load_rig_config(_rig(tmp_path, text))
    assert rig.cell.lid_offset == 0.0 and math.isinf(rig.generator.output_load)
    assert (rig.generator.voltage_limit_low, rig.generator.max_drive_vpp) == (-2.5, 5.0)
    assert rig.stage.travel_max_m == 0.05 and rig.daq.force.rate_hz == 1000.0


def test_the_sdg_generator_takes_units_too(tmp_path):
    text = RIG.replace("  resource: ${fgen}\n", "  model: siglent-sdg\n  resource: ${fgen}\n"
                       "  frequency: 400\n")
    with pytest.raises(ConfigError, match=r'rig\.yaml:6 generator\.frequency: 400 has no '
                                          r'unit: write e\.g\. "400 Hz"$'):
        load_rig_config(_rig(tmp_path, text))
    rig = load_rig_config(_rig(tmp_path, text.replace("frequency: 400", "frequency: 1 kHz")))
    assert rig.generator.frequency == 1000.0


def test_the_library_rig_configs_carry_their_units(tmp_path):
    ports = {"fgen": "TCPIP::127.0.0.1::5025::SOCKET", "stage": "socket://127.0.0.1:1",
             "daq": "127.0.0.1:2", "daq_channels": {"force": "a/ai0", "lid": "a/ai1",
                                                    "accelerometer": "a/ai2"}}
    (tmp_path / "ports.json").write_text(json.dumps(ports))
    for name in ("sim.yaml", "sim-sdg.yaml"):
        rig = load_rig_config(ROOT / "protocols" / "rigs" / name,
                              endpoints=tmp_path / "ports.json")
        assert rig.generator.frequency == 400.0
