"""Values that validate always run: bounds on the plan and on every magnitude, each
reported with its line (and the count), before the plan is built."""

from __future__ import annotations

import pytest

from rig.protocol import ProtocolError, loads_protocol


def _problems(steps: str, top: str = "") -> list[str]:
    with pytest.raises(ProtocolError) as err:
        loads_protocol(f"protocol: b\n{top}steps:\n{steps}", "b.yaml")
    return err.value.problems


def _sweep(over: str, repeats: int = 1) -> str:
    return (f"  - sweep:\n      over: {{{over}}}\n      repeats: {repeats}\n"
            "      each:\n        - pull: {distance: 1 mm, vibration: 0 %}\n")


def test_the_units_of_a_plan_are_counted_before_it_is_built():
    velocities = ", ".join(f"{1 + i * 0.001:.3f} mm/s" for i in range(400))
    assert len(loads_protocol(f"protocol: b\nsteps:\n{_sweep(f'velocity: [{velocities}]', 250)}",
                              "b.yaml").units) == 100_000  # the bound itself validates
    (problem,) = _problems("  - tare\n" + _sweep(f"velocity: [{velocities}]", 250))
    assert problem == ("b.yaml:4 steps[1].sweep: 400 points x 250 repeats = 100000 units "
                       "(1 before this sweep): more than the 100000 units a protocol may have")


def test_two_sweeps_count_together():
    velocities = ", ".join(f"{1 + i * 0.001:.3f} mm/s" for i in range(100))
    sweep = _sweep(f"velocity: [{velocities}]", 600)
    problems = _problems(sweep + sweep)
    assert problems == ["b.yaml:8 steps[1].sweep: 100 points x 600 repeats = 60000 units "
                        "(60000 before this sweep): more than the 100000 units a protocol "
                        "may have"]


@pytest.mark.parametrize(("steps", "expected"), [
    ("  - wait: {duration: 400 d}\n",
     "b.yaml:3 steps[0].wait.duration: the duration must be at most 3.15576e+07 s, got "
     "'400 d'"),
    ("  - prepare: {vibration: 100 %, duration: 2 h, until_plateau: {window: 2e8 s, "
     "tolerance: 5 um}}\n",
     "b.yaml:3 steps[0].prepare.until_plateau.window: the window must be at most "
     "3.15576e+07 s, got '2e8 s'"),
    ("  - pull: {velocity: 1 mm/s, distance: 2 m, vibration: 0 %}\n",
     "b.yaml:3 steps[0].pull.distance: the distance must be at most 1 m, got '2 m'"),
    ("  - pull: {velocity: 1 mm/s, distance: 1 mm, vibration: 0 %, intruder: {bead: 5 m}}\n",
     "b.yaml:3 steps[0].pull.intruder: the bead diameter must be at most 1 m, got '5 m'"),
    ("  - pull: {velocity: 1 mm/s, distance: 1 mm, vibration: 0 %, "
     "record: {force: {stats: 1e-300 s}}}\n",
     "b.yaml:3 steps[0].pull.record.force: the stats interval must be in 1e-06 .. "
     "3.15576e+07 s, got '1e-300 s'"),
    ("  - pull: {velocity: 1 mm/s, distance: 1 mm, vibration: 0 %, record: {force: 1e300 Hz}}\n",
     "b.yaml:3 steps[0].pull.record.force: the record rate must be at most 1e+06 Hz, got "
     "'1e300 Hz'"),
    ("  - frequency_response: {frequencies: [50 Hz, 5 GHz]}\n",
     "b.yaml:3 steps[0].frequency_response.frequencies[1]: the frequency must be at most "
     "1e+06 Hz, got '5 GHz'"),
    ("  - frequency_response: {frequencies: {from: 1 Hz, to: 2 Hz, points: 5000}, "
     "dwell: 3 h}\n",
     "b.yaml:3 steps[0].frequency_response.dwell: 5000 frequencies x 10800 s take longer "
     "than a year (3.15576e+07 s)"),
    ("  - prepare: {vibration: 1000 Vpp, duration: 1 h}\n",
     "b.yaml:3 steps[0].prepare.vibration: vibration 1000 Vpp is above the 20 Vpp a 33522B "
     "generator can give (value '1000 Vpp')"),
    ("  - prepare: {vibration: 1e6 g, duration: 1 h}\n",
     "b.yaml:3 steps[0].prepare.vibration: vibration 9.80665e+06 m/s^2 rms is above 1000 "
     "m/s^2 (about 100 g), beyond any accelerometer of the rig (value '1e6 g')"),
])
def test_magnitudes_that_cannot_run_are_refused_with_their_line(steps, expected):
    assert _problems(steps) == [expected]


@pytest.mark.parametrize(("top", "expected"), [
    ("on_fault: {retries: 1000000}\n", "b.yaml:2 on_fault.retries: must be an integer <= 100"),
    ("interlocks: {settle: 1e12 s}\n", "b.yaml:2 interlocks.settle: the settle time must be "
                                       "at most"),
    ("interlocks: {lid_jump: 1 km}\n", "b.yaml:2 interlocks.lid_jump: the lid jump must be "
                                       "at most 1 m"),
    ("resume: {reprepare_after_idle: 1e10 h}\n", "b.yaml:2 resume.reprepare_after_idle: the "
                                                 "idle time must be at most"),
    ("seed: -1\n", "b.yaml:2 seed: must be an integer >= 0, got -1"),
])
def test_top_level_values_are_bounded(top, expected):
    problems = _problems("  - prepare: {vibration: 100 %, duration: 1 h}\n", top)
    assert len(problems) == 1 and problems[0].startswith(expected), problems


def test_a_stats_interval_of_no_duration_no_longer_crashes_the_estimate():
    # Without a rig, an interval of 1e-300 s made math.ceil(inf) raise OverflowError.
    problems = _problems("  - wait: {duration: 1 h, record: {lid: {stats: 1e-300 s}}}\n")
    assert problems[0].startswith("b.yaml:3 steps[0].wait.record.lid: the stats interval")


def test_a_sweep_seed_too_big_for_hdf5_is_refused():
    text = _sweep("velocity: [1 mm/s]").replace("repeats: 1", f"seed: {2**63}")
    (problem,) = _problems(text)
    assert problem.startswith("b.yaml:5 steps[0].sweep.seed: the integer '9223372036854775808"
                              "' does not fit in 64 bits")
