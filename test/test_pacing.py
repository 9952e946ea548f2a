"""Pacing a stream (tov_shared_control/pacing.py): the properties of its module docstring."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from floats import most_in_a_window
from tov_shared_control.pacing import Pacer

PERIOD = 4e-3  # s: the cue's 250 Hz


def taken(times, period: float = PERIOD) -> np.ndarray:
    pacer = Pacer(period)
    return np.array([t for t in times if pacer.take(t)])


def event_times(gaps) -> np.ndarray:
    return np.cumsum(np.asarray(gaps, dtype=float))


@settings(max_examples=200)
@given(st.lists(st.floats(1.0001, 5.0), min_size=2, max_size=300))
def test_events_slower_than_the_rate_are_all_taken(gaps_in_periods):
    times = event_times(np.asarray(gaps_in_periods) * PERIOD)
    assert len(taken(times)) == len(times)


@settings(max_examples=200)
@given(st.lists(st.floats(0.01, 1.0), min_size=200, max_size=2000))
def test_events_at_or_above_the_rate_are_taken_at_the_rate(gaps_in_periods):
    """Whatever the source's rate and phase, one event per period in the long run."""
    times = event_times(np.asarray(gaps_in_periods) * PERIOD)
    span = times[-1] - times[0]
    assert abs(len(taken(times)) - span / PERIOD) <= 2.0


@settings(max_examples=200)
@given(st.lists(st.floats(1e-6, 3.0), min_size=2, max_size=1000), st.floats(0.5, 50.0))
def test_no_window_takes_more_than_its_periods(gaps_in_periods, window_in_periods):
    """A source faster than the rate never raises the load above it, in any window."""
    kept = taken(event_times(np.asarray(gaps_in_periods) * PERIOD))
    window = window_in_periods * PERIOD
    assert most_in_a_window(kept, window) <= window / PERIOD + 2


@settings(max_examples=200)
@given(st.lists(st.floats(-0.25, 0.25), min_size=10, max_size=500))
def test_a_source_at_the_rate_with_jitter_keeps_every_event(jitter_in_periods):
    times = (np.arange(len(jitter_in_periods)) + np.asarray(jitter_in_periods)) * PERIOD
    assert len(taken(times)) == len(times)


@pytest.mark.parametrize("source_hz", [251.0, 300.0, 445.0, 500.0, 1000.0])
def test_a_faster_source_is_paced_to_the_rate_not_aliased(source_hz):
    """Poses at 445 Hz gave 150 cues a second under the old "0.75 periods since the last cycle" rule."""
    times = np.arange(0.0, 10.0, 1.0 / source_hz)
    assert len(taken(times)) == pytest.approx(10.0 / PERIOD, abs=2)


@pytest.mark.parametrize("period", [0.0, -1.0, float("nan")])
def test_the_period_must_be_positive(period):
    with pytest.raises(ValueError, match="^period: must be positive"):
        Pacer(period)


def test_time_going_back_restarts_the_schedule():
    """A clock reset (a replay started again) must not stop the stream until time catches up."""
    pacer = Pacer(PERIOD)
    assert all(pacer.take(t) for t in np.arange(100) * PERIOD)
    assert [pacer.take(t) for t in np.arange(5) * PERIOD] == [True] * 5
