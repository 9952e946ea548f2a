"""A network link emulated in user space: delay, jitter and loss between two TUN devices.

For a kernel without the netem queueing discipline (``sch_netem``), the two hosts of
:mod:`.network` are joined by a TUN device in each namespace instead of a veth pair, and a
thread of the session moves every IP packet from one device to the other:

    each packet read on one side is lost with probability ``loss``, else written to the
    other side at  t_read + delay/2 + e,  e ~ N(0, (jitter/2)²) clipped so that the
    packet is never early (at least t_read),

per direction, as netem's ``delay D J distribution normal loss L`` does on each end of a veth
(packets whose draws cross are reordered, as with netem). The packets are IPv4 as the kernel
routes them (``IFF_TUN | IFF_NO_PI``), unchanged: DDS over UDP unicast to the static peer
crosses it (multicast discovery does not: TUN devices route no multicast here, and
``ROS_STATIC_PEERS`` makes it unneeded). The thread waits on both devices and on the next due
packet with ``select``; a packet is late by at most that wait's wake-up latency (below a
millisecond when the thread gets the CPU), and costs some 20 µs of Python per packet.
"""
from __future__ import annotations

import fcntl
import heapq
import os
import random
import select
import struct
import threading
import time
from dataclasses import dataclass, field

TUNSETIFF = 0x400454CA
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000
MAX_PACKET = 65536


@dataclass
class LinkCounts:
    """Packets of one direction: forwarded and lost."""

    forwarded: int = 0
    lost: int = 0


@dataclass(order=True)
class _Due:
    due_ns: int
    sequence: int
    target: int = field(compare=False)
    packet: bytes = field(compare=False)


def open_tun(name: str) -> int:
    """A TUN device ``name`` in the calling thread's network namespace; its file descriptor."""
    fd = os.open("/dev/net/tun", os.O_RDWR)
    try:
        fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    except OSError:
        os.close(fd)
        raise
    return fd


class EmulatedLink:
    """Moves packets between ``fds[0]`` and ``fds[1]`` with the delay, jitter and loss of ``link``
    (a :class:`.network.LinkSettings`) in a thread of its own (module docstring)."""

    def __init__(self, fds: tuple[int, int], link, seed: int | None = None):
        self._fds = fds
        self._half_delay_ns = int(link.delay_ms * 0.5e6)
        self._half_jitter_ns = link.jitter_ms * 0.5e6
        self._loss = link.loss_percent / 100.0
        self._random = random.Random(seed)
        self.counts = {fds[0]: LinkCounts(), fds[1]: LinkCounts()}
        """Per source device."""
        self._queue: list[_Due] = []
        self._sequence = 0
        self._stop = threading.Event()
        self._wake_read, self._wake_write = os.pipe()
        self._thread = threading.Thread(target=self._run, name="emulated link", daemon=True)
        self._thread.start()

    def _arrival(self, now_ns: int) -> int:
        jitter = self._random.gauss(0.0, self._half_jitter_ns) if self._half_jitter_ns else 0.0
        return now_ns + max(0, int(self._half_delay_ns + jitter))

    def _run(self) -> None:
        inputs = [*self._fds, self._wake_read]
        while not self._stop.is_set():
            now = time.monotonic_ns()
            while self._queue and self._queue[0].due_ns <= now:
                due = heapq.heappop(self._queue)
                try:
                    os.write(due.target, due.packet)
                except OSError:  # the device went with its namespace
                    return
            wait = None if not self._queue else max(0.0, (self._queue[0].due_ns - now) * 1e-9)
            readable, _, _ = select.select(inputs, [], [], wait)
            for fd in readable:
                if fd == self._wake_read:
                    return
                try:
                    packet = os.read(fd, MAX_PACKET)
                except OSError:
                    return
                counts = self.counts[fd]
                if self._loss and self._random.random() < self._loss:
                    counts.lost += 1
                    continue
                counts.forwarded += 1
                target = self._fds[1] if fd == self._fds[0] else self._fds[0]
                self._sequence += 1
                heapq.heappush(self._queue, _Due(self._arrival(time.monotonic_ns()), self._sequence, target, packet))

    def close(self) -> None:
        """Stop moving packets (those in flight are dropped) and close the devices."""
        self._stop.set()
        os.write(self._wake_write, b"x")
        self._thread.join(timeout=5.0)
        for fd in (*self._fds, self._wake_read, self._wake_write):
            os.close(fd)
