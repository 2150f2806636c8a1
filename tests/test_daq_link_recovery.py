"""A DAQ link that drops and comes back: the simulated device server keeps (or, restarted,
loses) its tasks as a real NI gRPC Device Server does, and the driver recovers whatever
the server still holds, with every failure a typed error and a bounded safe state."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator

import grpc
import nidaqmx
import nidaqmx.errors
import pytest
from nidaqmx.grpc_session_options import GrpcSessionOptions, SessionInitializationBehavior

from drivers.daq import NiDaq
from drivers.daq import nidaq as nidaq_module
from rig.errors import DaqError, LinkDown
from simulators.clock import VirtualClock
from simulators.daq import DaqGrpcServer
from tests.test_daq_driver import config

NAMES = {"sonorig-cDAQ1Mod1", "sonorig-cDAQ1Mod2", "sonorig-cDAQ1Mod3"}


@pytest.fixture
def server() -> Iterator[DaqGrpcServer]:
    with DaqGrpcServer(VirtualClock()) as srv:
        yield srv


@pytest.fixture
def daq(server: DaqGrpcServer) -> Iterator[NiDaq]:
    d = NiDaq(config(server.address))
    d.start()
    d.read_block(100)
    yield d
    server.restore_link()
    d.safe_state()


def held(server: DaqGrpcServer) -> dict[str, bool]:
    """The server's own tasks: name -> running."""
    return {t.name: t.running for t in server.task_states()}


def bounded(call: Callable[[], object], limit_s: float = 5.0) -> tuple[float, object]:
    """Run ``call`` in a thread; (wall seconds, its result). A call that hangs (the bug
    these tests guard against) fails the test instead of hanging it."""
    out: list[object] = []
    failed: list[BaseException] = []

    def run() -> None:
        try:
            out.append(call())
        except BaseException as exc:  # re-raised in the test's thread
            failed.append(exc)

    t0 = time.monotonic()
    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(limit_s)
    assert not worker.is_alive(), f"still blocked after {limit_s} s"
    if failed:
        raise failed[0]
    return time.monotonic() - t0, out[0]


def link_down(call: Callable[..., object], *args: object) -> None:
    with pytest.raises(LinkDown):
        call(*args)


def raw_task(address: str, name: str, behavior=SessionInitializationBehavior.AUTO):
    # Its own subchannels: by default a new channel inherits another's reconnect back-off.
    channel = grpc.insecure_channel(address, options=[("grpc.use_local_subchannel_pool", 1)])
    return nidaqmx.Task(name, grpc_options=GrpcSessionOptions(
        channel, name, initialization_behavior=behavior)), channel


# ---- the simulated device server -------------------------------------------------------
def test_a_dropped_link_keeps_address_and_running_tasks_until_restored(server):
    task, channel = raw_task(server.address, "t")
    task.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
    task.timing.cfg_samp_clk_timing(100.0)
    task.start()
    address = server.address
    server.drop_link()
    assert not server.link_up
    with pytest.raises(nidaqmx.errors.RpcError) as err:
        task.read(5)
    assert err.value.rpc_code == grpc.StatusCode.UNAVAILABLE
    assert held(server) == {"t": True}  # behind a dropped network the task runs on
    server.restore_link()
    assert server.link_up and server.address == address
    again, other = raw_task(address, "t", SessionInitializationBehavior.ATTACH_TO_SERVER_SESSION)
    assert len(again.read(5)) == 5  # the same task, still acquiring
    again.close()
    assert held(server) == {}
    channel.close()
    other.close()


def test_sessions_follow_the_device_servers_initialization_behaviour(server):
    _, ch1 = raw_task(server.address, "t")
    attached, ch2 = raw_task(server.address, "t")  # AUTO: attaches to the one held
    assert server.calls.count("CreateTask") == 2 and list(held(server)) == ["t"]
    with pytest.raises(nidaqmx.errors.RpcError) as err:
        raw_task(server.address, "t", SessionInitializationBehavior.INITIALIZE_SERVER_SESSION)
    assert err.value.rpc_code == grpc.StatusCode.ALREADY_EXISTS
    with pytest.raises(nidaqmx.errors.RpcError) as err:
        raw_task(server.address, "u", SessionInitializationBehavior.ATTACH_TO_SERVER_SESSION)
    assert err.value.rpc_code == grpc.StatusCode.FAILED_PRECONDITION
    attached.close()  # ClearTask, whoever created it
    assert held(server) == {}
    for ch in (ch1, ch2):
        ch.close()


def test_a_restarted_server_keeps_its_address_and_holds_no_task(server):
    task, channel = raw_task(server.address, "t")
    task.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
    address = server.address
    server.restart()
    assert server.address == address and server.link_up and held(server) == {}
    with pytest.raises(nidaqmx.errors.DaqError) as err:
        task.start()
    assert err.value.error_code == -200088  # DAQmx: invalid task
    server.drop_link()
    server.restart()  # from a dropped link too: it comes back, empty
    assert server.link_up and server.address == address
    channel.close()


def test_a_silent_link_answers_nothing_until_the_callers_deadline(server):
    channel = grpc.insecure_channel(server.address)
    ping = channel.unary_unary("/nidaqmx_grpc.NiDAQmx/ClearTask")
    ping(b"", timeout=1.0)  # answers (an empty request clears nothing)
    server.drop_link(silent=True)
    assert not server.link_up
    t0 = time.monotonic()
    with pytest.raises(grpc.RpcError) as err:
        ping(b"", timeout=0.2)
    assert err.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    assert 0.15 < time.monotonic() - t0 < 1.0
    server.restore_link()
    ping(b"", timeout=1.0)
    channel.close()


# ---- the driver recovers ---------------------------------------------------------------
def test_after_a_lost_link_the_next_start_works_and_no_task_is_leaked(server, daq):
    server.drop_link()
    with pytest.raises(LinkDown, match=server.address):
        daq.read_block(100)
    with pytest.raises(LinkDown):
        daq.stop()
    assert "not confirmed" in daq.safe_state().detail
    assert held(server) == dict.fromkeys(NAMES, True)  # the server kept them, running
    server.restore_link()
    daq.start()  # at once: no reconnect back-off, no DAQmx -200089
    assert daq.read_block(100).force.size == 100
    assert held(server) == dict.fromkeys(NAMES, True)  # each once: ours, rebuilt
    assert daq.safe_state().confirmed
    assert held(server) == {}


def test_a_recovery_clears_the_stale_tasks_of_roles_not_started_again(server, daq):
    server.drop_link()
    with pytest.raises(LinkDown):
        daq.read_block(10)
    server.restore_link()
    daq.start(roles=("lid",))
    assert held(server) == {"sonorig-cDAQ1Mod2": True}


def test_a_safe_state_after_the_link_is_back_clears_what_the_server_held(server, daq):
    server.drop_link()
    assert not daq.safe_state().confirmed  # could not: the server is away
    server.restore_link()
    assert daq.safe_state().confirmed
    assert held(server) == {}


def test_a_server_restarted_while_stopped_or_acquiring_is_recovered(server, daq):
    daq.stop()  # tasks kept configured for a fast restart...
    server.restart()  # ...which the restarted server no longer holds
    daq.start()
    assert daq.read_block(10).lid.size == 10
    server.restart()  # while acquiring: the task vanished under the reader
    with pytest.raises(LinkDown, match="no longer holds this task"):
        daq.read_block(10)
    daq.stop()  # nothing left to stop: no error
    daq.start()
    assert daq.read_block(10).lid.size == 10
    assert set(held(server)) == NAMES


def test_tasks_left_by_a_crashed_run_are_cleared_by_the_next_one(server, daq):
    # `daq` stands for a run killed while acquiring: it never closes its tasks.
    fresh = NiDaq(config(server.address))
    try:
        fresh.start()
        assert fresh.read_block(10).force.size == 10
        assert held(server) == dict.fromkeys(NAMES, True)
    finally:
        fresh.safe_state()
    assert held(server) == {}


# ---- every failure is typed, and the safe state is bounded ------------------------------
OPERATIONS: dict[str, Callable[[NiDaq], object]] = {
    "read": lambda d: d.read_block(10),
    "tare": lambda d: d.tare(10),
    "stop": lambda d: d.stop(),
    "close": lambda d: d.close(),
    "start again": lambda d: _start_again(d),
}


def _start_again(d: NiDaq) -> None:
    with contextlib.suppress(LinkDown):
        d.stop()
    d.start()


@pytest.mark.parametrize("silent", [False, True], ids=["refused", "silent"])
@pytest.mark.parametrize("op", OPERATIONS)
def test_every_operation_on_a_lost_server_is_link_down(server, daq, monkeypatch, op, silent):
    for name, short in (("CALL_DEADLINE_S", 0.3), ("READ_MARGIN_S", 0.2),
                        ("PROBE_DEADLINE_S", 0.3)):  # short deadlines, for the test
        monkeypatch.setattr(nidaq_module, name, short, raising=False)
    monkeypatch.setattr(daq, "config", config(server.address, timeout_s=0.1))
    server.drop_link(silent=silent)
    seconds, _ = bounded(lambda: link_down(OPERATIONS[op], daq))
    assert seconds < 2.0
    _, report = bounded(daq.safe_state)
    assert not report.confirmed and "not confirmed" in report.detail


@pytest.mark.parametrize("silent", [False, True], ids=["refused", "silent"])
def test_a_start_against_a_lost_server_is_link_down_within_the_probe(server, silent):
    d = NiDaq(config(server.address))
    server.drop_link(silent=silent)
    seconds, _ = bounded(lambda: link_down(d.start))
    assert seconds < 2.0  # one probe of 1 s, not the four calls of a task's creation
    assert d.actual_rates == {}
    server.restore_link()
    d.start()
    assert d.read_block(10).lid.size == 10
    d.safe_state()
    assert held(server) == {}


@pytest.mark.parametrize("silent", [False, True], ids=["refused", "silent"])
def test_safe_state_returns_promptly_and_never_raises_when_the_server_is_gone(server, daq,
                                                                             silent):
    server.drop_link(silent=silent)
    seconds, report = bounded(daq.safe_state)
    assert seconds < 1.0  # one call cut short at 0.5 s, not three waiting for ever
    assert "cannot be reached" in report.detail
    seconds, report = bounded(daq.safe_state)  # again, with stale tasks to clear
    assert seconds < 1.0 and not report.confirmed


def test_a_failure_of_the_client_itself_is_a_typed_error(server, daq, monkeypatch):
    # A call on a closed channel raises ValueError inside grpc.
    link = getattr(daq, "_link", None)  # the driver's wrapped channel
    (link.raw if link is not None else daq._channel).close()
    with pytest.raises(DaqError, match="client failed"):
        daq.read_block(10)

    def no_channel(*args, **kwargs):
        raise ValueError("bad target")

    monkeypatch.setattr(nidaq_module.grpc, "insecure_channel", no_channel)
    fresh = NiDaq(config(server.address))
    with pytest.raises(LinkDown, match="cannot open a gRPC channel"):
        fresh.start()
    assert fresh.safe_state().confirmed  # nothing was opened


def test_a_block_longer_than_the_time_out_is_read_on_a_real_time_clock():
    """DAQmx waits for a block's last sample, so its time-out counts from then: a 60 s
    block on hardware with the 10 s default would time out (and so would its deadline)."""
    with DaqGrpcServer(VirtualClock(realtime=True)) as srv:
        lid = {"physical_channel": "cDAQ1Mod2/ai0", "rate_hz": 100.0,
               "volts": [-10.0, 10.0], "metres": [0.0, 0.1]}
        with NiDaq(config(srv.address, timeout_s=0.1, force=None, accel=None,
                          lid=lid)) as d:
            d.start()
            seconds, block = bounded(lambda: d.read_block(30))  # 0.3 s of samples
            assert block.lid.size == 30 and 0.2 < seconds < 2.0
