"""Who is told of each DAQ block of a run: one list of listeners, the only way in.

The engine's own progress (what a display or the daemon shows: last force, lid, rms,
rig time) is the first listener, added when the engine is made; displays and tests add
theirs with `rig.engine.runner.Engine.add_block_listener`. Each is called as
``listener(name, block)`` for every block, in the order added:

- ``name`` is the phase's name (``pull``, ``tare``, ``return`` ...) for the blocks of
  the phase's acquisition, after the block is stored and before the interlocks judge it;
- ``<phase>_snapshot``, ``check_snapshot`` (the periodic vibration check) and
  ``measure_snapshot`` (a drive calibration's) for the accelerometer's own snapshots,
  which carry the accelerometer only.

Listeners run in the engine's thread: they must be quick and must not raise.
"""

from __future__ import annotations

from collections.abc import Callable

from drivers.roles import Block

BlockListener = Callable[[str, Block], None]


class BlockListeners:
    """The listeners of one run's blocks, told in the order they were added."""

    def __init__(self) -> None:
        self._listeners: list[BlockListener] = []

    def add(self, listener: BlockListener) -> None:
        self._listeners.append(listener)

    def tell(self, name: str, block: Block) -> None:
        for listener in self._listeners:
            listener(name, block)

    def __len__(self) -> int:
        return len(self._listeners)
