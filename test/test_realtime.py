"""Real-time scheduling requests: granted or refused, and what /proc says a process was given."""
from __future__ import annotations

import os
import threading

import pytest

from tov_shared_control import realtime


@pytest.fixture(autouse=True)
def allowed(monkeypatch):
    monkeypatch.setenv("TOV_REALTIME", "on")  # opt-in; the suite turns requests off (conftest)


@pytest.mark.parametrize("setting", ["off", "", None])
def test_only_asked_when_turned_on(monkeypatch, setting):
    if setting is None:
        monkeypatch.delenv("TOV_REALTIME")
    else:
        monkeypatch.setenv("TOV_REALTIME", setting)
    calls = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *args: calls.append(args))
    grant = realtime.request("tov_cue")
    assert not grant.granted and "TOV_REALTIME is not on" in grant.reason and not calls


def test_refused_request_is_reported_not_raised(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    grant = realtime.request("haptic_master")
    assert not grant.granted and grant.priority == 80 and "not permitted" in grant.reason
    assert "not granted" in grant.describe() and "normal priority" in grant.describe()


def test_priority_order_follows_the_cost_of_a_late_cycle():
    p = realtime.PRIORITIES
    assert p["haptic_master"] > p["slave_arm"] > p["tov_cue"] > p["path_provider"] > p["recorder"] > 0


def test_a_thread_policy_is_read_back_from_proc():
    """A thread that asks for the recorder's priority: /proc shows it when granted, and the
    process shows normal scheduling otherwise; the thread itself reads the same (current)."""
    seen: dict[str, object] = {}
    ready, done = threading.Event(), threading.Event()

    def body() -> None:
        seen["grant"] = realtime.request("recorder")
        seen["current"] = realtime.current("recorder")
        seen["tid"] = threading.get_native_id()
        ready.set()
        done.wait()  # alive until /proc was read, however late that is (set in the finally below)

    thread = threading.Thread(target=body)
    thread.start()
    try:
        assert ready.wait(30.0)
        policies = realtime.thread_policies(os.getpid())
        grant = seen["grant"]
        assert seen["current"].granted == grant.granted
        if grant.granted:
            assert policies[seen["tid"]] == ("SCHED_FIFO", 50)
            assert realtime.process_grant(os.getpid()) == "SCHED_FIFO 50"
        else:
            assert policies[seen["tid"]][0] == "SCHED_OTHER"
            assert realtime.process_grant(os.getpid()) == "none"
    finally:
        done.set()
        thread.join()
    assert realtime.thread_policies(2**22 + 12345) == {}  # no such process


@pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="no SCHED_FIFO on this system")
def test_reset_returns_to_normal_scheduling():
    result: dict[str, object] = {}

    def body() -> None:
        realtime.request("recorder")
        realtime.reset()
        result["policy"] = os.sched_getscheduler(0)

    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    assert result["policy"] == os.SCHED_OTHER
