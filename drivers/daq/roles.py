"""The DAQ's role and the blocks it delivers now live in `drivers.roles`, with the other
instrument roles; these names stay importable from here for the engine's executor."""

from drivers.roles import WATCH_S, Acceleration, Block, BlockSource, Daq, SafeState, Tareable

__all__ = ["WATCH_S", "Acceleration", "Block", "BlockSource", "Daq", "SafeState", "Tareable"]
