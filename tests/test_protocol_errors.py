"""Bad protocols: every problem is found, each naming the file, the line and the key."""

from __future__ import annotations

from pathlib import Path

import pytest
from labrig import filled_lab_path

from rig.protocol import ProtocolError, load_protocol

ROOT = Path(__file__).resolve().parents[1]
LAB = filled_lab_path()  # the template filled in: travel 50 mm, 10 Vpp, force 1 kHz, lid 100 Hz
HEAD = "protocol: bad\nrig: lab.yaml\nsteps:\n"  # the first step is on line 4
PULL = "{vibration: 0 %, velocity: 10 um/s, distance: 5 mm"

# (case, protocol text after HEAD, line, key, part of the message)
CASES = [
    ("unknown step key", "  - prepare: {vibration: 100 %, duraton: 4 h}\n",
     4, "steps[0].prepare.duraton", "did you mean 'duration'"),
    ("vibration above 100 %", "  - prepare: {vibration: 120 %, duration: 4 h}\n",
     4, "steps[0].prepare.vibration", "outside 0 .. 100 %"),
    ("drive above max_drive_vpp", "  - prepare: {vibration: 11 Vpp, duration: 4 h}\n",
     4, "steps[0].prepare.vibration", "max_drive_vpp 10 Vpp"),
    ("vibration without unit", "  - prepare: {vibration: 100, duration: 4 h}\n",
     4, "steps[0].prepare.vibration", "needs a unit"),
    ("duration in metres", "  - prepare: {vibration: 0 %, duration: 4 mm}\n",
     4, "steps[0].prepare.duration", "not in units of s"),
    ("negative duration", "  - prepare: {vibration: 0 %, duration: -1 h}\n",
     4, "steps[0].prepare.duration", "must be > 0, got '-1 h'"),
    ("zero tare", "  - tare: {duration: 0 s}\n",
     4, "steps[0].tare.duration", "must be > 0"),
    ("velocity too fast", "  - pull: {vibration: 0 %, velocity: 1 m/s, distance: 5 mm}\n",
     4, "steps[0].pull.velocity", "outside 1e-06 .. 0.005 m/s (value '1 m/s')"),
    ("velocity too slow", "  - pull: {vibration: 0 %, velocity: 0.5 um/s, distance: 5 mm}\n",
     4, "steps[0].pull.velocity", "outside 1e-06"),
    ("velocity above the stage's", "  - pull: {vibration: 0 %, velocity: 3 mm/s, "
     "distance: 5 mm}\n", 4, "steps[0].pull.velocity", "max_velocity_m_s 0.002"),
    ("pull beyond the travel", "  - pull: {vibration: 0 %, velocity: 1 mm/s, distance: 60 mm}\n",
     4, "steps[0].pull", "beyond the stage travel 50 mm"),
    ("pulls add up beyond the travel",
     "  - pull: {vibration: 0 %, velocity: 1 mm/s, distance: 30 mm}\n"
     "  - pull: {vibration: 0 %, velocity: 1 mm/s, distance: 30 mm}\n",
     5, "steps[1].pull", "reach 60 mm"),
    ("distance and duration", "  - pull: {vibration: 0 %, velocity: 10 um/s, distance: 5 mm,"
     " duration: 1 min}\n", 4, "steps[0].pull", "exactly one of 'distance'"),
    ("return not a bool", f"  - pull: {PULL}, return: sure}}\n",
     4, "steps[0].pull.return", "true or false, got 'sure'"),
    ("bad intruder", f"  - pull: {PULL}, intruder: rope}}\n",
     4, "steps[0].pull.intruder", "expected 'wire' or {bead: 2 mm}"),
    ("negative bead", f"  - pull: {PULL}, intruder: {{bead: -2 mm}}}}\n",
     4, "steps[0].pull.intruder", "must be > 0"),
    ("record faster than the hardware", f"  - pull: {PULL}, record: {{force: 2 kHz}}}}\n",
     4, "steps[0].pull.record.force", "faster than the channel's rate_hz 1000 Hz"),
    ("decimate faster than the hardware",
     f"  - pull: {PULL}, record: {{lid: {{decimate: 1 kHz}}}}}}\n",
     4, "steps[0].pull.record.lid", "rate_hz 100 Hz"),
    ("unknown channel", f"  - pull: {PULL}, record: {{forse: raw}}}}\n",
     4, "steps[0].pull.record.forse", "did you mean 'force'"),
    ("unreadable record", f"  - pull: {PULL}, record: {{force: often}}}}\n",
     4, "steps[0].pull.record.force", "cannot read 'often'"),
    ("snapshot longer than its period", f"  - pull: {PULL}, record: {{accel: 2 s every 1 s}}}}\n",
     4, "steps[0].pull.record.accel", "exceeds the interval"),
    ("stats shorter than a sample", f"  - pull: {PULL}, record: {{lid: {{stats: 1 ms}}}}}}\n",
     4, "steps[0].pull.record.lid", "shorter than one sample"),
    ("empty sweep list", "  - sweep:\n      over: {velocity: []}\n      each:\n"
     "        - pull: {vibration: 0 %, distance: 1 mm}\n",
     5, "steps[0].sweep.over.velocity", "non-empty list"),
    ("unknown sweep variable", "  - sweep:\n      over: {velocty: [1 um/s]}\n      each:\n"
     "        - pull: {vibration: 0 %, velocity: 1 mm/s, distance: 1 mm}\n",
     5, "steps[0].sweep.over.velocty", "did you mean 'velocity'"),
    ("sweep value out of range", "  - sweep:\n      over:\n        velocity: [1 um/s, 9 mm/s]\n"
     "      each:\n        - pull: {vibration: 0 %, distance: 1 mm}\n",
     6, "steps[0].sweep.over.velocity[1]", "9 mm/s"),
    ("sweep variable fills nothing", "  - sweep:\n      over: {velocity: [1 um/s]}\n"
     "      each:\n        - pull: {vibration: 0 %, velocity: 1 mm/s, distance: 1 mm}\n",
     5, "steps[0].sweep.over.velocity", "fills no step"),
    ("unknown order", "  - sweep:\n      over: {velocity: [1 mm/s]}\n      order: random\n"
     "      each:\n        - pull: {vibration: 0 %, distance: 1 mm}\n",
     6, "steps[0].sweep.order", "unknown order 'random'"),
    ("zero repeats", "  - sweep:\n      over: {velocity: [1 mm/s]}\n      repeats: 0\n"
     "      each:\n        - pull: {vibration: 0 %, distance: 1 mm}\n",
     6, "steps[0].sweep.repeats", "integer >= 1, got 0"),
    ("pull missing its velocity", "  - sweep:\n      over: {vibration: [0 %]}\n      each:\n"
     "        - pull: {distance: 1 mm}\n",
     7, "steps[0].sweep.each[0].pull", "needs 'velocity'"),
    ("operator in an unattended run", "  - operator: {message: glue the bead}\n",
     4, "steps[0].operator", "not marked 'attended: true'"),
    ("unknown step", "  - wiat: {duration: 1 s}\n", 4, "steps[0]", "did you mean 'wait'"),
    ("nested sweep", "  - sweep:\n      over: {velocity: [1 mm/s]}\n      each:\n"
     "        - sweep: {over: {velocity: [1 mm/s]}}\n",
     7, "steps[0].sweep.each[0]", "cannot be nested"),
    ("intruder change without operator", "  - pull: {vibration: 0 %, velocity: 1 mm/s, "
     "distance: 1 mm, return: true}\n  - pull: {vibration: 0 %, velocity: 1 mm/s, "
     "distance: 1 mm, intruder: {bead: 2 mm}}\n",
     5, "steps[1].pull", "without an operator step"),
    ("frequency above Nyquist", "  - frequency_response: {frequencies: [100 Hz, 20 kHz]}\n",
     4, "steps[0].frequency_response.frequencies", "above half the accelerometer"),
    ("frequency range upside down",
     "  - frequency_response: {frequencies: {from: 1 kHz, to: 50 Hz, step: 10 Hz}}\n",
     4, "steps[0].frequency_response.frequencies", "must be below 'to'"),
    ("plateau without tolerance", "  - prepare: {vibration: 0 %, duration: 1 h, "
     "until_plateau: {window: 10 min}}\n",
     4, "steps[0].prepare.until_plateau", "needs 'tolerance'"),
    ("unknown fault action", "  - home\non_fault: {link_lost: supend}\n",
     5, "on_fault.link_lost", "did you mean 'suspend'"),
    ("unknown fault kind", "  - home\non_fault: {overlaod: abort}\n",
     5, "on_fault.overlaod", "did you mean 'overload'"),
    ("unknown top-level key", "  - home\natended: true\n",
     5, "atended", "did you mean 'attended'"),
    ("band upside down", "  - home\ninterlocks: {accel_rms: {min: 0.5 g, max: 0.2 g}}\n",
     5, "interlocks.accel_rms", "min must be below max"),
    ("resume names no step", "  - prepare: {vibration: 0 %, duration: 1 h}\n"
     "resume: {reprepare_after_idle: 30 min, prepare: full}\n",
     5, "resume.prepare", "no prepare step is named 'full'"),
    ("steps missing", "", 3, "steps", "non-empty list"),
    ("rms target outside the interlock band",
     "  - prepare: {vibration: 0.5 g, duration: 1 h}\ninterlocks: {accel_rms: {max: 0.4 g}}\n",
     4, "steps[0].prepare", "outside the interlock band"),
]


def _problems(tmp_path: Path, body: str, head: str = HEAD) -> list[str]:
    (tmp_path / "lab.yaml").write_text(LAB.read_text())
    (tmp_path / "slow.yaml").write_text(
        LAB.read_text().replace("max_velocity_m_s: 5.0e-3", "max_velocity_m_s: 2.0e-3"))
    path = tmp_path / "bad.yaml"
    path.write_text(head + body)
    with pytest.raises(ProtocolError) as info:
        load_protocol(path)
    assert str(info.value) == "\n".join(info.value.problems)
    return info.value.problems


@pytest.mark.parametrize(("body", "line", "key", "text"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_protocol_names_file_line_and_key(tmp_path: Path, body, line, key, text):
    head = HEAD.replace("lab.yaml", "slow.yaml") if "max_velocity_m_s 0.002" in text else HEAD
    problems = _problems(tmp_path, body, head)
    prefix = f"{tmp_path / 'bad.yaml'}:{line} {key}: "
    hits = [p for p in problems if p.startswith(prefix)]
    assert hits, f"no problem starts with {prefix!r}: {problems}"
    assert any(text in p for p in hits), problems


def test_the_table_is_large_enough():
    assert len(CASES) >= 20
    assert len({c[0] for c in CASES}) == len(CASES)


def test_every_problem_is_collected_not_only_the_first(tmp_path: Path):
    body = ("  - prepare: {vibration: 120 %, duration: -1 h}\n"
            "  - pull: {vibration: 0 %, velocity: 1 m/s, distance: 1 mm}\n"
            "  - operator: {message: glue}\n"
            "on_fault: {default: panic}\n")
    problems = _problems(tmp_path, body)
    lines = [int(p.split(":")[1].split()[0]) for p in problems]
    assert lines == sorted(lines)  # listed in file order
    assert len(problems) == 5
    for key in ("steps[0].prepare.vibration", "steps[0].prepare.duration",
                "steps[1].pull.velocity", "steps[2].operator", "on_fault.default"):
        assert sum(f" {key}: " in p for p in problems) == 1


def test_a_sweep_step_problem_is_reported_once_not_per_point(tmp_path: Path):
    body = ("  - sweep:\n      over: {velocity: [1 um/s, 2 um/s, 3 um/s]}\n      repeats: 4\n"
            "      each:\n        - pull: {vibration: 0 %, distance: 1 mm, settle: -1 s}\n")
    problems = _problems(tmp_path, body)
    assert len(problems) == 1 and "settle" in problems[0]


def test_an_invalid_rig_config_is_a_problem_of_the_rig_key(tmp_path: Path):
    problems = _problems(tmp_path, "  - home\n", HEAD.replace("lab.yaml", "nowhere.yaml"))
    assert problems[0].startswith(f"{tmp_path / 'bad.yaml'}:2 rig: ")
    assert "cannot read" in problems[0]


def test_yaml_syntax_error_is_a_protocol_error(tmp_path: Path):
    problems = _problems(tmp_path, "  - pull: {velocity: [1 um/s}\n")
    assert problems[0].startswith(f"{tmp_path / 'bad.yaml'}:4")
