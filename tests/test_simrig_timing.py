"""The simulated rig's sample source keys every sample to the clock time of its task's
start: a task started later, or restarted, reads the physics of its own time."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.daq import DaqConfig, NiDaq
from drivers.fgen33500 import Generator33500, GeneratorConfig
from simulators.simrig import SimRigConfig, SimulatedRig, driver_sections
from simulators.simrig.rig import CHANNELS


@pytest.mark.parametrize("role,kind,rate", [("lid", "voltage", 100.0),
                                            ("accelerometer", "accel", 25_600.0),
                                            ("force", "bridge", 1612.9)])
def test_sample_i_of_a_task_started_at_s_is_the_sample_at_s_plus_i_over_rate(role, kind,
                                                                             rate):
    rig = SimulatedRig(SimRigConfig(preparation="fresh"))
    chan = CHANNELS[role]
    s = 37.0
    late = rig.physics.samples(chan, kind, 10, 500, rate, start_s=s)
    early = rig.physics.samples(chan, kind, round(s * rate) + 10, 500, rate, start_s=0.0)
    np.testing.assert_array_equal(late, early)
    other = rig.physics.samples(chan, kind, 10, 500, rate, start_s=0.0)
    assert not np.array_equal(late, other) or role == "force"  # no pull: force is noise


def test_a_restarted_lid_task_reads_the_compaction_of_its_own_time():
    """Fresh packing under full drive: the lid sinks; one NiDaq stops and restarts its lid
    task (reused) and sees the height where a continuously read task would be."""
    with SimulatedRig(SimRigConfig(preparation="fresh")) as rig:
        sections = driver_sections(rig.endpoints(), rig.config, sensors=("lid", "accel"))
        gen = Generator33500(GeneratorConfig.from_dict(sections["generator"]))
        gen.configure()
        gen.set_drive(sections["generator"]["max_drive_vpp"])
        gen.output(True)
        with NiDaq(DaqConfig.from_dict(sections["daq"])) as daq:
            rate = daq.start(roles=("lid",))["lid"]
            first = daq.read_block(round(rate)).lid.mean()
            daq.stop()
            daq.start(roles=("accel",))  # a long accelerometer stretch moves the clock
            for _ in range(60):
                daq.read_block(25_600)
            daq.stop()
            t = rig.clock.now()
            daq.start(roles=("lid",))
            again = daq.read_block(round(rate)).lid
        gen.safe_state()
        gen.close()
        history = rig.physics.poll_drive()
        expected = rig.model.signals.lid_samples(history, round(t * rate), round(rate), rate)
        assert again.mean() < first  # compaction: the lid went down meanwhile
        # Through the driver's 201-point table of the sensor's curve: within 1 um.
        np.testing.assert_allclose(again, expected, atol=1e-6)
        assert abs(again.mean() - first) > 100 * 1e-6
