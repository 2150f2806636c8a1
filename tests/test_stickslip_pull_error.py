"""The stated error of one pull's mean force without (and with little) vibration, where
the force is a stick-slip sawtooth: over the simulator's pulls its 1-sigma interval
covers the pull's true steady force 68 % of the time. Blocking took every block's ends
for teeth cut at random and stated 4 to 5 times the error (coverage 100 %, rms z 0.2);
`rig.analysis.estimate.stick_slip_estimate` counts the two cuts of the window."""

import math

import numpy as np
import pytest

from rig.analysis.steady import analyse_pull
from simulators.packing import PackingModel, Pull, accel_rms, vibration_level

P68 = 0.6827
PULLS = 80


def _voltage(model: PackingModel, level: float) -> float:
    """The drive voltage that gives ``level`` (0 .. 1) of the maximal vibration."""
    p = model.params
    volts = np.linspace(0.0, 10.0, 1001)
    levels = [vibration_level(p, accel_rms(p, p.drive_frequency_ref, v)) for v in volts]
    return float(volts[int(np.argmin(np.abs(np.array(levels) - level)))])


@pytest.mark.parametrize("level", [0.0, 0.16, 0.5])
def test_a_stick_slip_pull_states_an_honest_error(level: float) -> None:
    model = PackingModel(seed=3)
    signals, volts = model.signals, _voltage(model, level)
    velocity, travel = 1e-3, 0.02
    rate = velocity / 1e-6  # the stored rate of an auto channel: one sample per um
    z, methods = [], set()
    for k in range(PULLS):
        pull = Pull(0.0, velocity, voltage=volts, travel=travel, realization=k)
        n = int(travel / velocity * rate)
        force = signals.force_samples(pull, 0, n, rate)
        res = analyse_pull(velocity * np.arange(n) / rate, force, overshoot_scale_m=1e-3)
        if res.window.steady:
            methods.add(res.force.method.split(":")[0])
            z.append((res.force.value - signals.steady_force(pull)) / res.force.stderr)
    z = np.array(z)
    assert z.size > 0.9 * PULLS
    coverage = float(np.mean(np.abs(z) < 1.0))
    rms = float(np.sqrt(np.mean(z**2)))
    print(f"level {level:g}: {z.size} steady pulls, coverage {coverage:.3f}, rms z {rms:.2f}")
    assert abs(coverage - P68) < 3 * math.sqrt(P68 * (1 - P68) / z.size), coverage
    assert 0.7 < rms < 1.4
    assert methods == {"stick-slip"}
