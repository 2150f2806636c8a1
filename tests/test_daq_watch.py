"""A watched sensor (a monitor) through the real nidaqmx client: DAQmx's most-recent-
sample reads with unread samples overwritten. Its samples are the ones a full read
would give for the same instants; no buffer overflows however long the block."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.daq import NiDaq
from drivers.roles import WATCH_S
from rig.errors import ConfigError
from rig.simulated import simulated_rig

FORCE_HZ, LID_HZ = 1612.9, 100.0


def _blocks(watch: bool, seconds: list[float]) -> list:
    with simulated_rig(5) as (sim, rig):
        sim.overload_force(0.25)  # a steady push, so the samples are not all alike
        daq = NiDaq(rig.daq)
        kw = {"watch": ("force",)} if watch else {}
        daq.start({"lid": LID_HZ, "force": FORCE_HZ}, roles=("lid", "force"), **kw)
        try:
            return [daq.read_block(round(s * LID_HZ)) for s in seconds]
        finally:
            daq.close()


def test_the_watched_samples_are_the_last_second_of_each_block():
    spans = [60.0, 0.5, 60.0, 2.0]
    watched = _blocks(True, spans)
    full = _blocks(False, spans)
    for w, f in zip(watched, full, strict=True):
        assert w.force is None and f.force is not None
        x = w.watch["force"]
        assert x.size == min(f.force.size, round(WATCH_S * f.rates["force"]))
        # the same instants read whole: the monitor's samples are the last of the block
        assert np.array_equal(x, f.force[-x.size:])
        assert w.watch_start_s("force") == pytest.approx(
            w.start_s + w.duration_s - x.size / w.rates["force"])


def test_a_watched_sensor_never_overflows_and_cannot_pace():
    # 10 min blocks: ten times the 1 min buffer a full read would need
    (block,) = _blocks(True, [600.0])
    assert block.watch["force"].size == round(WATCH_S * block.rates["force"])
    with simulated_rig(1) as (_sim, rig):
        daq = NiDaq(rig.daq)
        with pytest.raises(ConfigError, match="pacing sensor"):
            daq.start({"force": FORCE_HZ}, roles=("force", "lid"), watch=("force",))
        daq.close()


def test_a_monitor_left_unread_owes_nothing():
    with simulated_rig(5) as (_sim, rig):
        daq = NiDaq(rig.daq)
        daq.start({"lid": LID_HZ, "force": FORCE_HZ}, roles=("lid", "force"),
                  watch=("force",))
        try:
            skipped = [daq.read_block(6000, watched=False) for _ in range(5)]
            after = daq.read_block(6000)
        finally:
            daq.close()
    assert all(b.watch == {} and b.lid.size == 6000 for b in skipped)
    assert after.watch["force"].size == round(WATCH_S * after.rates["force"])


def test_one_task_switches_between_watched_and_read_whole():
    with simulated_rig(5) as (sim, rig):
        sim.overload_force(0.25)
        daq = NiDaq(rig.daq)
        try:
            daq.start({"lid": LID_HZ, "force": FORCE_HZ}, roles=("lid", "force"),
                      watch=("force",))
            watched = daq.read_block(6000)
            daq.stop()
            daq.start({"lid": LID_HZ, "force": FORCE_HZ}, roles=("lid", "force"))
            whole = daq.read_block(6000)
            created = sim.daq.calls.count("CreateTask")
        finally:
            daq.close()
    assert watched.force is None and watched.watch["force"].size == 1613
    assert whole.force.size == round(60 * whole.rates["force"]) and whole.watch == {}
    assert created == 2  # the lid's task and the force's, each built once
