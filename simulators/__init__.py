"""Simulated rig: physics of the packing, wire-level instrument servers, virtual clock.

Nothing here imports ``rig`` or ``drivers``: simulators meet the rest of the project only
at the wire (socket, pty, gRPC port).
"""
