"""The one hand-moved clock of the test suite (the ``clock`` fixture, the device rigs, the
sweep progress display's wall clock)."""

from __future__ import annotations


class ManualClock:
    """Simulated time in µs that a test moves by hand; calling it reads it."""

    def __init__(self, now_us: int = 0) -> None:
        self.now_us = now_us

    def __call__(self) -> int:
        return self.now_us

    def advance_us(self, delta_us: int) -> int:
        self.now_us += delta_us
        return self.now_us

    def seconds(self) -> float:
        """The time in seconds, for what reads a clock in seconds (``time.monotonic``'s place)."""
        return self.now_us / 1e6
