"""A closed-form stand-in for the spring-block mean force (no stick-slip integration).

<F~> ~ T + (1 - T) (2/pi) arcsin(min(V~ / A, 1)) with T = max(0, 1 - gamma) the
low-velocity threshold and A = w gamma / |w^2 - 1| the always-sliding amplitude: exact
in the two limits the paper derives (threshold, always sliding), rough in between. Meant
for tests of the signal machinery and for quick looks, not for the rig's physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ApproxResult", "approximate_mean_force"]


@dataclass(frozen=True)
class ApproxResult:
    """Same fields as :class:`simulators.stickslip` results."""

    value: float
    error: float
    regime: str


def approximate_mean_force(
    velocity: float, gamma: float, omega: float, *, rtol: float = 1e-6
) -> ApproxResult:
    """Closed-form <F~>(V~, gamma, w); ``rtol`` is accepted for signature compatibility."""
    del rtol
    if velocity < 0 or gamma < 0 or omega <= 0:
        raise ValueError(f"need V~ >= 0, gamma >= 0, w > 0; got {velocity}, {gamma}, {omega}")
    if abs(omega - 1.0) < 1e-9:
        return ApproxResult(math.nan, math.nan, "unbounded")
    threshold = max(0.0, 1.0 - gamma)
    amplitude = omega * gamma / abs(omega * omega - 1.0)
    ratio = 1.0 if amplitude == 0 else min(velocity / amplitude, 1.0)
    value = threshold + (1.0 - threshold) * (2.0 / math.pi) * math.asin(ratio)
    return ApproxResult(value, 0.0, "sliding" if value >= 1.0 else "slipping")
