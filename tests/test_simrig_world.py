"""`SimulatedRig.world()`: what the simulated instruments hold, read from the simulators
and never from a driver, so a test can tell the rig's safe state from the software's
belief in it."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from simulators.simrig import SimulatedRig
from tests.test_simrig import Bench, _bench

V = 1e-4


@pytest.fixture
def bench() -> Iterator[Bench]:
    yield from _bench()


def test_an_idle_rig_is_safe_and_says_what_it_holds() -> None:
    with SimulatedRig() as rig:
        w = rig.world()
        assert w.safe and w.unsafe() == []
        assert w.t_s == 0.0
        assert [o.channel for o in w.generator.outputs] == [1, 2]
        assert not w.generator.any_on and w.generator.link_up
        s = w.stage
        assert not s.moving and s.rest_in_s == 0.0 and s.velocity_m_s == 0.0
        assert s.position_m == pytest.approx(rig.config.start_position_m, abs=1e-7)
        assert s.flags == {"WR"} and s.driver_enabled and s.link_up  # not homed yet
        assert w.daq.link_up and w.daq.tasks == () and w.daq.running == ()


def test_a_running_rig_is_unsafe_until_each_driver_reached_its_safe_state(bench: Bench) -> None:
    bench.gen.set_drive(2.0)
    bench.gen.output(True)
    bench.stage.move_velocity(V)
    bench.run(1)
    w = bench.rig.world()
    assert [(o.on, o.amplitude_vpp, o.frequency_hz, o.function)
            for o in w.generator.outputs] == [(True, 2.0, 400.0, "SQU")] * 2
    assert w.stage.moving and not w.stage.stopping
    assert w.stage.velocity_m_s == pytest.approx(V, rel=0.02)
    assert set(w.daq.running) == {"sonorig-cDAQ1Mod1", "sonorig-cDAQ1Mod2"}
    assert {t.physical_channels for t in w.daq.tasks} == {("cDAQ1Mod1/ai0",),
                                                           ("cDAQ1Mod2/ai0",)}
    problems = w.unsafe()
    assert len(problems) == 5 and not w.safe  # two outputs, the stage, two tasks
    assert bench.gen.safe_state().confirmed and bench.stage.safe_state().confirmed
    assert bench.daq.safe_state().confirmed
    w = bench.rig.world()
    assert not w.generator.any_on and w.daq.tasks == ()
    # In virtual time the stage brakes only as samples are read: stopping is safe.
    assert w.stage.moving and w.stage.stopping and 0 < w.stage.rest_in_s < 1.0
    assert w.safe
    bench.rig.clock.advance(w.stage.rest_in_s)
    assert not bench.rig.world().stage.moving


def test_the_world_tells_the_truth_when_a_driver_cannot(bench: Bench) -> None:
    bench.gen.output(True)
    bench.rig.drop_generator_link()
    assert bench.gen.safe_state().confirmed is False  # the driver knows it failed...
    w = bench.rig.world()
    assert not w.generator.link_up and w.generator.any_on  # ...and the outputs are on
    assert w.unsafe()[:2] == [f"generator output {n} is on (0.1 Vpp, 400 Hz)" for n in (1, 2)]
    bench.rig.restore_generator_link()
    assert bench.gen.safe_state().confirmed and not bench.rig.world().generator.any_on


def test_the_world_reads_the_instrument_not_the_driver(bench: Bench) -> None:
    """An output switched on behind the driver's back shows."""
    host, port = bench.rig.fgen.host, bench.rig.fgen.port
    with socket.create_connection((host, port), timeout=2.0) as raw:
        raw.sendall(b"OUTP2 ON\n*OPC?\n")
        assert raw.recv(16).strip() == b"1"
    outputs = bench.rig.world().generator.outputs
    assert [o.on for o in outputs] == [False, True]


def test_a_lost_daq_link_leaves_its_tasks_running_on_the_server(bench: Bench) -> None:
    bench.rig.drop_daq_link()
    w = bench.rig.world()
    assert not w.daq.link_up and len(w.daq.running) == 2 and not w.safe
    assert not bench.daq.safe_state().confirmed  # cannot reach them
    bench.rig.restore_daq_link()
    assert bench.rig.world().daq.running == tuple(t.name for t in w.daq.tasks)
    assert bench.daq.safe_state().confirmed  # back: the driver clears what it left
    assert bench.rig.world().daq.tasks == ()
    bench.rig.restart_daq_server()
    assert bench.rig.world().daq.link_up


def test_stage_flags_driver_and_link_come_from_the_axis(bench: Bench) -> None:
    bench.stage.move_velocity(V)
    bench.run(1)
    bench.rig.stall_stage()
    s = bench.rig.world().stage
    assert "FS" in s.flags and not s.moving and s.velocity_m_s == 0.0
    bench.rig.disable_stage_driver()
    s = bench.rig.world().stage
    assert not s.driver_enabled and "FD" in s.flags
    bench.rig.enable_stage_driver()
    bench.rig.drop_stage_link()
    assert not bench.rig.world().stage.link_up
    bench.rig.restore_stage_link()
    assert bench.rig.world().stage.link_up and bench.rig.world().stage.driver_enabled
