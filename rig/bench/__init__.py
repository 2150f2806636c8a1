"""Benchmarks of the rig layer: ``python -m rig.bench {acquisition} [options]``."""
