"""Pacing a stream: take events at a nominal rate from a faster or irregular source (docs/design.md §7).

The device loops run fast inside their processes and the streams between processes run at what
their consumers need: the master's 1 kHz loop sends its twist every second cycle and its pose every
tenth, the slave's 500 Hz loop sends its states every second step, and the cue runs one cycle per
gripper pose, at most at its own rate, whatever rate an outside client's poses come at. One rule
serves all of them. With period ``T``, a schedule of slots ``s_k`` and an event at time ``t``:

    s ← max(s, t − T/2)            a slot missed by more than half a period is let go
    take the event  ⇔  s − t < T/2,   and then  s ← s + T

so an event is taken once its slot is less than half a period ahead. Properties (tested):

- **Below the rate, every event.** Events more than ``T`` apart are all taken.
- **At or above the rate, the rate.** Events at most ``T`` apart are taken at exactly ``1/T`` in the
  long run, whatever their rate or phase: the slots advance by ``T`` per event taken and never fall
  behind (the slot trails an event by at most ``T/2``, so the clamp does not act). A rule that waits
  a fixed fraction of a period after the last event taken aliases instead: poses at 445 Hz gave
  150 cues a second against 250 (poses 2.25 ms apart, a cycle waiting for 3 ms, then 4.5 ms).
- **Jitter tolerated.** An event up to half a period early on its slot is taken: a source at the
  nominal rate with jitter keeps every event.
- **Bounded.** Over any interval of length ``W``, at most ``W/T + 2`` events are taken: a source
  faster than the rate never raises the consumer's load above it.
- **Time going back** (a clock reset, a replay started again) restarts the schedule: a slot more
  than ``3T/2`` ahead of an event, which the rule never leaves otherwise, is let go.

Times are any monotonic unit (node-clock nanoseconds, model seconds): ``period`` is in the same one.
"""
from __future__ import annotations


class Pacer:
    """Takes events at up to ``1/period`` (module docstring); :meth:`take` says whether this one."""

    def __init__(self, period: float):
        if not period > 0:
            raise ValueError(f"period: must be positive, got {period}")
        self.period = period
        self._half = 0.5 * period
        self._slot: float | None = None

    def take(self, now: float) -> bool:
        """Whether the event at ``now`` is taken (then the next slot is one period on)."""
        slot = now if self._slot is None or self._slot - now > 3 * self._half else max(self._slot, now - self._half)
        if slot - now >= self._half:
            self._slot = slot
            return False
        self._slot = slot + self.period
        return True

