"""Benchmarks of the simulators' numerics, run as ``python -m simulators.bench NAME``.

Each benchmark is a module with ``main(argv) -> int``; ``__main__`` dispatches to it.
"""
