"""Instrument drivers: one module per instrument, the same for real and simulated hardware."""
