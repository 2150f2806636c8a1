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
