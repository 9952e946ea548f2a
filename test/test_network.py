"""Two hosts on one machine: a session across network namespaces and a delayed link, and nothing
left behind (namespaces, links, processes) however it ends."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tov_shared_control.contract import GRIPPER_POSE, MASTER_TWIST, TOPICS
from tov_shared_control.session.bag import bag_info, read_messages, read_summary
from tov_shared_control.session.network import LinkSettings, has_permission

SOURCE_ROOT = Path(__file__).resolve().parent.parent
needs_root = pytest.mark.skipif(not has_permission(), reason="creating network namespaces needs root (CAP_NET_ADMIN)")


def _namespaces() -> set[str]:
    done = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=10)
    return {line.split()[0] for line in done.stdout.splitlines() if line.strip()}


def _links() -> set[str]:
    done = subprocess.run(["ip", "-o", "link", "show"], capture_output=True, text=True, timeout=10)
    return {line.split(":")[1].strip().split("@")[0] for line in done.stdout.splitlines()}


def _session(tmp_path: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(SOURCE_ROOT), "MPLBACKEND": "Agg"}
    return subprocess.Popen([sys.executable, "-m", "tov_shared_control.session.cli", "--network", "two-hosts",
                             "--bag", str(tmp_path / "bag"), "--no-plot", "--trajectory", "t1", "--operator", "goal",
                             *args], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _ours(before: set[str], now: set[str]) -> set[str]:
    return {name for name in now - before if name.startswith("tov")}


def test_link_settings_split_the_round_trip_and_refuse_what_a_link_cannot_do():
    assert LinkSettings(100.0, 10.0, 1.0).netem() == ["delay", "50ms", "5ms", "distribution", "normal", "loss", "1%"]
    assert LinkSettings(20.0).netem() == ["delay", "10ms"]
    for arguments, option in (((-1.0,), "--delay"), ((10.0, 20.0), "--jitter"), ((0.0, 0.0, 101.0), "--loss")):
        with pytest.raises(ValueError, match=option):
            LinkSettings(*arguments)


def test_without_root_the_session_says_so_in_one_line_and_exits_2(tmp_path, monkeypatch, capsys):
    from tov_shared_control.session import network
    from tov_shared_control.session.cli import main

    monkeypatch.setattr(network.os, "geteuid", lambda: 1000)
    assert main(["--network", "two-hosts", "--delay", "100", "--bag", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["tov_session: --network: two-hosts: creating network namespaces needs root (CAP_NET_ADMIN)"]
    assert not (tmp_path / "b").exists()
    assert main(["--delay", "100", "--bag", str(tmp_path / "b")]) == 2  # a link without two hosts
    assert "--delay: only with --network two-hosts" in capsys.readouterr().err


def _veth_bytes(namespace: str) -> int:
    """Bytes sent by the link's device in ``namespace`` (a veth end or a TUN device)."""
    done = subprocess.run(["ip", "-n", namespace, "-s", "-j", "link", "show"], capture_output=True, text=True,
                          timeout=10)
    return sum(link["stats64"]["tx"]["bytes"] for link in json.loads(done.stdout) if link["ifname"] != "lo")


@needs_root
@pytest.mark.ros
def test_a_two_host_session_at_100_ms_records_at_the_nominal_rates_and_leaves_nothing(tmp_path):
    """The master's twists cross the link (half the round trip late at the robot's side), the
    robot's side records at its nominal rates, and the namespaces, the link and every process are
    gone after it."""
    namespaces, links = _namespaces(), _links()
    session = _session(tmp_path, "--delay", "100", "--jitter", "10", "--duration", "8",
                       "--set", "tov_session.hold_s=0.5", "--set", "tov_session.settle_time_s=30")
    out, err = session.communicate(timeout=180)
    assert session.returncode == 0, err
    assert "two hosts: tov" in out
    bag = tmp_path / "bag"
    summary = read_summary(bag)
    assert summary["end_reason"] == "duration"
    twists = [(t, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
              for _, t, m in read_messages(bag, [MASTER_TWIST])]
    latency_ms = np.array([t - stamp for t, stamp in twists]) / 1e6
    assert 40.0 < np.median(latency_ms) < 80.0  # 50 ms one way, the recorder on the robot's side
    poses = np.array([t for _, t, _ in read_messages(bag, [GRIPPER_POSE])], dtype=np.int64)
    start = bag_info(bag).start_ns + int(summary["released_s"] * 1e9)
    window = poses[poses >= start]
    rate = (len(window) - 1) / ((window[-1] - window[0]) * 1e-9)
    assert rate > 0.95 * TOPICS[GRIPPER_POSE].rate_hz
    assert len(twists) > 0.9 * TOPICS[MASTER_TWIST].rate_hz * summary["duration_s"] * 0.5
    assert not _ours(namespaces, _namespaces()) and not _ours(links, _links())


@needs_root
@pytest.mark.ros
@pytest.mark.parametrize("ending", ["sigint", "node_died"])
def test_the_link_carries_the_sides_and_nothing_is_left_after_a_stop_or_a_failure(tmp_path, ending):
    namespaces, links = _namespaces(), _links()
    link = ["--delay", "20"] if ending == "sigint" else []  # a shaped link (netem or the emulated one), a plain one
    session = _session(tmp_path, *link, "--duration", "60", "--set", "tov_session.hold_s=0.5")
    deadline = time.monotonic() + 90
    line = ""
    while time.monotonic() < deadline and not line.startswith("t="):
        line = session.stdout.readline()
        assert line or session.poll() is None, session.stderr.read()
    created = _ours(namespaces, _namespaces())
    assert len(created) == 2  # the operator's and the robot's
    operator_side = next(name for name in created if name.endswith("_operator"))
    before = _veth_bytes(operator_side)
    time.sleep(1.0)
    # the master's 500 twists and 200 other messages a second cross the link (its device's byte
    # counter, so not shared memory), each at least 60 bytes of payload
    assert _veth_bytes(operator_side) - before > 700 * 60
    pids = {name: subprocess.run(["ip", "netns", "pids", name], capture_output=True, text=True).stdout.split()
            for name in created}
    assert all(pids.values())
    if ending == "sigint":
        session.send_signal(signal.SIGINT)
    else:
        os.kill(int(pids[operator_side][0]), signal.SIGKILL)  # the haptic master dies
    out, err = session.communicate(timeout=120)
    assert session.returncode == (0 if ending == "sigint" else 1), err
    assert not _ours(namespaces, _namespaces()) and not _ours(links, _links())
    for pid in (int(p) for values in pids.values() for p in values):
        assert not Path(f"/proc/{pid}").exists() or Path(f"/proc/{pid}/status").read_text().count("zombie")
    assert read_summary(tmp_path / "bag")["end_reason"] == ("stopped" if ending == "sigint" else "node_died")


def test_the_emulated_link_delays_jitters_and_loses_as_asked():
    """Datagrams through the user-space link (socket pairs stand in for the TUN devices): none
    early, the delay's half on average, the jitter's spread, the loss rate, both directions."""
    import socket
    import statistics

    from tov_shared_control.session.link import EmulatedLink

    near = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    far = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    link = EmulatedLink((near[1].detach(), far[1].detach()), LinkSettings(40.0, 8.0, 10.0), seed=7)
    count, sent, arrived = 400, {}, {}
    far[0].settimeout(2.0)

    def receive() -> None:  # as they come, so that the arrival times are the link's
        try:
            while True:
                packet = far[0].recv(100)
                arrived[int.from_bytes(packet[:4], "little")] = time.monotonic_ns()
        except socket.timeout:
            pass

    receiver = threading.Thread(target=receive)
    receiver.start()
    try:
        for k in range(count):
            sent[k] = time.monotonic_ns()
            near[0].send(k.to_bytes(4, "little") + b"x" * 60)
            time.sleep(0.001)
        far[0].send(b"back")
        near[0].settimeout(2.0)
        assert near[0].recv(100) == b"back"
        receiver.join()
    finally:
        link.close()
    delays = [(arrived[k] - sent[k]) * 1e-6 for k in arrived]
    assert min(delays) >= 20.0 - 8.0 * 3  # never earlier than the jitter's tail allows
    assert 19.0 <= statistics.median(delays) <= 26.0  # half of 40 ms, plus this machine's wake-up
    assert 2.0 <= statistics.pstdev(delays) <= 7.0  # half of 8 ms
    assert 0.05 * count <= count - len(delays) <= 0.16 * count  # 10 % lost
