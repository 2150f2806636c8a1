"""The engine's state machine: only the table's transitions, every path ends."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig.engine.states import TRANSITIONS, IllegalTransition, State, StateMachine

EVENTS = sorted({e for (_, e) in TRANSITIONS})
TERMINAL = {State.DONE, State.FAULTED, State.IDLE}


def test_a_run_goes_idle_running_done():
    seen = []
    m = StateMachine(lambda old, new, ev: seen.append((old, new, ev)))
    m.fire("start")
    m.fire("finish")
    assert m.state is State.DONE
    assert seen == [(State.IDLE, State.RUNNING, "start"), (State.RUNNING, State.DONE, "finish")]


def test_an_illegal_event_names_what_is_allowed():
    m = StateMachine()
    with pytest.raises(IllegalTransition, match=r"'finish' is not allowed in state 'idle'.*start"):
        m.fire("finish")
    assert m.state is State.IDLE


def test_pause_only_from_running_and_abort_from_everywhere_active():
    for state in State:
        assert ((state, "pause") in TRANSITIONS) == (state is State.RUNNING)
    for state in (State.RUNNING, State.PAUSED, State.SUSPENDED):
        assert TRANSITIONS[(state, "abort")] is State.ABORTING
        assert TRANSITIONS[(state, "fault")] is State.ABORTING


@given(st.lists(st.sampled_from(EVENTS), max_size=30))
def test_from_any_reachable_state_a_terminal_state_is_reachable(events):
    m = StateMachine()
    for ev in events:
        if m.can(ev):
            m.fire(ev)
    # Breadth-first over the table from where we are: some terminal state is reachable,
    # so no sequence of events can leave the engine stuck in "running".
    frontier, seen = [m.state], {m.state}
    while frontier:
        s = frontier.pop()
        for (src, _), dst in TRANSITIONS.items():
            if src is s and dst not in seen:
                seen.add(dst)
                frontier.append(dst)
    assert seen & TERMINAL


def test_aborting_ends_in_idle_or_faulted_only():
    outs = {dst for (src, _), dst in TRANSITIONS.items() if src is State.ABORTING}
    assert outs == {State.IDLE, State.FAULTED}


def test_blocks_shrink_to_half_a_wall_second_on_real_time_hardware():
    from types import SimpleNamespace

    from rig.engine.executor import MAX_BLOCK_S, Executor

    inst = SimpleNamespace(daq=SimpleNamespace(config=SimpleNamespace(buffer_s=120.0)))
    ex = Executor(inst, {"force": 1612.9}, None, None, events=lambda *a, **k: None)
    rates = {"force": 1612.9, "lid": 100.0}
    ex._wall_per_daq = 1e-4  # simulated rig: a DAQ second costs 0.1 ms
    assert ex._max_block_s(rates) == MAX_BLOCK_S
    ex._wall_per_daq = 1.0  # hardware: a DAQ second is a wall second
    assert ex._max_block_s(rates) == 0.5
    # DAQmx's own buffers: 10 kS at 1612.9 S/s is 6.2 s, 1 kS at 100 S/s is 10 s
    inst.daq.config.buffer_s = None
    ex._wall_per_daq = 1e-4
    assert ex._max_block_s(rates) == pytest.approx(0.5 * 10_000 / 1612.9)


def test_requests_are_honoured_until_the_run_ends():
    m = StateMachine()
    asked: list[str] = []
    assert m.if_live(lambda: asked.append("before the start"))  # the daemon's hook
    for ev in ("start", "pause", "resume", "suspend", "recover"):
        m.fire(ev)
        assert m.if_live(lambda ev=ev: asked.append(ev))
    m.fire("abort")  # aborting: the run is ending, a request changes nothing
    assert not m.if_live(lambda: asked.append("aborting"))
    m.fire("stopped")  # idle again, but a stopped run is not a run to come
    assert m.state is State.IDLE and not m.live
    assert not m.if_live(lambda: asked.append("stopped"))
    assert asked == ["before the start", "start", "pause", "resume", "suspend", "recover"]
    done = StateMachine()
    done.fire("start")
    done.fire("finish")
    assert not done.if_live(lambda: asked.append("done"))


def test_fire_if_checks_and_moves_in_one_step():
    m = StateMachine()
    assert not m.fire_if("fault") and m.state is State.IDLE  # idle takes no fault
    m.fire("start")
    assert m.fire_if("fault") and m.state is State.ABORTING


def test_the_listener_is_told_outside_the_lock():
    """A listener may ask the machine (as the daemon does from an engine event): told
    under the lock, it would deadlock."""
    import threading

    answers: list[bool] = []
    m = StateMachine(lambda old, new, ev: answers.append(m.can("finish")))
    th = threading.Thread(target=m.fire, args=("start",), daemon=True)
    th.start()
    th.join(10)
    assert not th.is_alive() and answers == [True]
