"""What the engine asks of a vibration source, whatever instrument plays the part."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class Identity:
    vendor: str
    model: str
    serial: str
    firmware: str


@dataclass(frozen=True)
class ChannelSettings:
    """One output as read back from the instrument (SI units, volts at the load)."""

    channel: int
    function: str
    frequency: float  # Hz
    amplitude_vpp: float  # V
    offset: float  # V
    duty_cycle: float  # percent
    phase_deg: float
    polarity_inverted: bool
    output_on: bool
    load: float  # ohm, math.inf for INF
    limit_low: float  # V
    limit_high: float  # V
    limit_on: bool


@dataclass(frozen=True)
class DriveSettings:
    """Every driven channel, read back after the last change."""

    channels: tuple[ChannelSettings, ...]

    @property
    def frequency(self) -> float:
        return self.channels[0].frequency

    @property
    def amplitude_vpp(self) -> float:
        return self.channels[0].amplitude_vpp

    @property
    def output_on(self) -> bool:
        return all(c.output_on for c in self.channels)


@runtime_checkable
class VibrationSource(Protocol):
    """The piezo drive as the engine sees it."""

    def configure(self) -> DriveSettings:
        """Program the waveform, limits and antiphase; outputs stay off."""
        ...

    def set_drive(self, amplitude_vpp: float, frequency: float | None = None) -> DriveSettings:
        """Change amplitude [Vpp at the load] and optionally frequency [Hz], verified."""
        ...

    def output(self, on: bool) -> DriveSettings:
        """Switch every driven output on or off, verified."""
        ...

    def safe_state(self) -> bool:
        """Outputs off; never raises. True when the instrument confirmed it."""
        ...

    def identity(self) -> Identity:
        ...

    def outputs(self) -> tuple[tuple[bool, float], ...]:
        """(output on, amplitude Vpp) of each driven channel, read now (one query)."""
        ...

    def settings(self) -> DriveSettings:
        """Read every setting back from the instrument."""
        ...
