"""The client's clock: a fixed-rate loop on the wall clock (:class:`RateLoop`)."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from cosurgeon.errors import ConfigError

__all__ = ["RateLoop"]


class RateLoop:
    """A fixed-rate loop on the wall clock: :meth:`sleep` waits for the next period boundary.

    Deadlines are ``t0 + k * period`` (no drift). The wait sleeps until ``spin`` before the deadline and then spins,
    which keeps the wake-up jitter in the tens of microseconds at a small CPU cost (``spin / period``). When the caller
    overran by more than a period, the deadlines it overran are counted as missed and the latest of them is served at
    once (no sleep while behind); the schedule stays on the same grid.

    Args:
        period: loop period [s].
        spin: busy-wait before each deadline [s] (0 for sleep only).
        history: how many wake-up records to keep.
        clock: monotonic clock [s] (tests inject one).
        sleep: sleep function [s].
    """

    def __init__(
        self,
        period: float,
        spin: float = 0.0005,
        history: int = 100_000,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ConfigError(f"the loop period must be a positive number of seconds, got {period!r}")
        if not (math.isfinite(spin) and spin >= 0):
            raise ConfigError(f"spin must be >= 0 s, got {spin!r}")
        self.period = float(period)
        self.spin = float(spin)
        self._clock = clock
        self._sleep = sleep
        #: Wake-up times [s, clock] of each tick.
        self.wakes: deque[float] = deque(maxlen=history)
        #: Wake-up minus deadline [s] of each tick.
        self.lateness: deque[float] = deque(maxlen=history)
        self.missed = 0
        self.start()

    def start(self) -> None:
        """(Re)anchor the schedule at now; the next deadline is one period ahead."""
        self._t0 = self._clock()
        self._k = 0

    def sleep(self) -> float:
        """Wait for the next deadline and return the wake-up time [s]."""
        self._k += 1
        deadline = self._t0 + self._k * self.period
        now = self._clock()
        if now > deadline + self.period:  # overran by at least a whole period: skip those deadlines
            skipped = int((now - deadline) / self.period)
            self.missed += skipped
            self._k += skipped
            deadline = self._t0 + self._k * self.period
        remaining = deadline - now
        if remaining > self.spin:
            self._sleep(remaining - self.spin)
        while True:
            now = self._clock()
            if now >= deadline:
                break
        self.wakes.append(now)
        self.lateness.append(now - deadline)
        return now

    def stats(self) -> dict[str, float]:
        """Jitter of the recorded ticks: ``p50_ms``, ``p99_ms``, ``max_ms`` of wake-up lateness, ``missed``, ``ticks``,
        and ``interval_std_ms``, the standard deviation of the intervals between wake-ups."""
        late = np.asarray(self.lateness, dtype=np.float64) * 1e3
        wakes = np.asarray(self.wakes, dtype=np.float64)
        intervals = np.diff(wakes) * 1e3 if wakes.size > 1 else np.zeros(1)
        if late.size == 0:
            late = np.zeros(1)
        return {
            "ticks": float(len(self.lateness)),
            "missed": float(self.missed),
            "p50_ms": float(np.percentile(late, 50)),
            "p99_ms": float(np.percentile(late, 99)),
            "max_ms": float(late.max()),
            "interval_std_ms": float(intervals.std()),
        }
