"""Two hosts on one machine: the operator side and the robot side of a session in two network
namespaces, joined by a link with delay, jitter and loss (``tov_session --network two-hosts``).

:class:`TwoHosts` creates, for the session's ``ROS_DOMAIN_ID`` ``d``:

- the namespaces ``tov<d>_operator`` (haptic_master) and ``tov<d>_robot`` (slave_arm,
  path_provider, tov_cue and the session's recorder), each with its loopback up;
- a veth pair between them, ``10.77.<d>.1/24`` on the operator side and ``10.77.<d>.2/24`` on
  the robot side, and on each end a ``tc netem`` queue: half the round-trip ``delay``, half the
  ``jitter`` (normal distribution) and the ``loss`` (per direction, so a message and its answer
  each risk it), as the two directions of a real link do. On a kernel without netem
  (``sch_netem``) a shaped link is a TUN device in each namespace instead, with the same
  addresses, and a thread of the session moves the packets between them with the same delay,
  jitter and loss (:mod:`.link`);

and removes them when it is left, also after a failure or a stop (a device goes with its
namespace). Namespaces left by a session that was killed (SIGKILL) are removed by the next one
that claims the same domain: it holds the domain's lock, so no live session owns them.

DDS across the link: every process of a side runs inside its namespace with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and the other side's address in ``ROS_STATIC_PEERS``,
and with Fast DDS's built-in transports limited to UDPv4 (``FASTDDS_BUILTIN_TRANSPORTS``): its
shared-memory transport would otherwise carry the messages between the sides past the link.
A namespace holds only its loopback and its end of the link, so nothing leaves the two.

Creating namespaces needs ``CAP_NET_ADMIN`` (root): without it, :meth:`TwoHosts.create`
raises :class:`NetworkPermissionError`, whose text is the one line a tool prints.
"""
from __future__ import annotations

import ctypes
import os
import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path

OPERATOR = "operator"
ROBOT = "robot"
SIDES = (OPERATOR, ROBOT)
NETNS_DIRECTORY = Path("/var/run/netns")
CLONE_NEWNET = 0x40000000
NAMESPACE_VARIABLE = "TOV_NETNS"  # a node process enters this namespace first (session/launch.py)
COMMAND_TIMEOUT_S = 10.0


class NetworkPermissionError(PermissionError):
    """The session may not create network namespaces (no CAP_NET_ADMIN)."""


@dataclass(frozen=True)
class LinkSettings:
    """The link between the two sides: round-trip ``delay_ms``, ``jitter_ms`` (of the round trip)
    and ``loss_percent`` (each direction)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss_percent: float = 0.0

    def __post_init__(self):
        for name, high in (("delay_ms", 10_000.0), ("jitter_ms", 10_000.0), ("loss_percent", 100.0)):
            value = getattr(self, name)
            if not 0.0 <= value <= high:
                raise ValueError(f"--{name.split('_')[0]}: expected a value in [0, {high:g}], got {value:g}")
        if self.jitter_ms > self.delay_ms:
            raise ValueError(f"--jitter: {self.jitter_ms:g} ms exceeds the delay {self.delay_ms:g} ms "
                             "(a delay cannot go negative)")

    @property
    def shaped(self) -> bool:
        """Whether the link delays or loses anything (a plain veth otherwise)."""
        return self.delay_ms > 0 or self.loss_percent > 0

    def netem(self) -> list[str]:
        """The ``tc qdisc … netem`` arguments of one direction."""
        arguments = ["delay", f"{self.delay_ms / 2:g}ms"]
        if self.jitter_ms > 0:
            arguments += [f"{self.jitter_ms / 2:g}ms", "distribution", "normal"]
        if self.loss_percent > 0:
            arguments += ["loss", f"{self.loss_percent:g}%"]
        return arguments


def netem_available() -> bool:
    """Whether this kernel has the netem queueing discipline (``sch_netem``): tried on a veth pair
    in a namespace of its own, removed at once."""
    probe = f"tovprobe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
        try:
            _ip("link", "add", "tovprobe0", "type", "veth", "peer", "name", "tovprobe1", namespace=probe)
            done = subprocess.run(["tc", "-n", probe, "qdisc", "add", "dev", "tovprobe0", "root", "netem", "delay",
                                   "1ms"], capture_output=True, timeout=COMMAND_TIMEOUT_S)
            return done.returncode == 0
        finally:
            subprocess.run(["ip", "netns", "del", probe], capture_output=True, timeout=COMMAND_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired):
        return False


def has_permission() -> bool:
    """Whether this process may create network namespaces (root: CAP_NET_ADMIN)."""
    return os.geteuid() == 0


def _ip(*arguments: str, namespace: str | None = None) -> None:
    command = ["ip", *(["-n", namespace] if namespace else []), *arguments]
    done = subprocess.run(command, capture_output=True, text=True, timeout=COMMAND_TIMEOUT_S)
    if done.returncode != 0:
        raise OSError(f"{' '.join(command)}: {done.stderr.strip() or f'exit code {done.returncode}'}")


def enter_namespace(name: str) -> None:
    """Move the calling thread into the network namespace ``name`` (threads it starts follow)."""
    fd = os.open(NETNS_DIRECTORY / name, os.O_RDONLY)
    try:
        if ctypes.CDLL(None, use_errno=True).setns(fd, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), f"cannot enter network namespace {name}")
    finally:
        os.close(fd)


class TwoHosts:
    """The two namespaces and their link for the session of ``domain_id`` (module docstring)."""

    def __init__(self, domain_id: int, link: LinkSettings):
        self.domain_id = domain_id
        self.link = link
        self.namespaces = {side: f"tov{domain_id}_{side}" for side in SIDES}
        self.addresses = {OPERATOR: f"10.77.{domain_id}.1", ROBOT: f"10.77.{domain_id}.2"}
        self._devices = {OPERATOR: f"tov{domain_id}o", ROBOT: f"tov{domain_id}r"}
        self._home: int | None = None  # this thread's own namespace, while it is in the robot's
        self._emulated = None  # the user-space link (session/link.py), where the kernel has no netem

    def create(self) -> None:
        """The namespaces and their link (module docstring); nothing is left if it fails."""
        if not has_permission():
            raise NetworkPermissionError("creating network namespaces needs root (CAP_NET_ADMIN)")
        self._remove()  # a killed session's, on this domain (module docstring)
        try:
            for side in SIDES:
                _ip("netns", "add", self.namespaces[side])
                _ip("link", "set", "lo", "up", namespace=self.namespaces[side])
            if self.link.shaped and not netem_available():
                self._join_by_emulated_link()
            else:
                self._join_by_veth()
        except PermissionError as error:
            self._remove()
            raise NetworkPermissionError(str(error)) from None
        except (OSError, subprocess.TimeoutExpired):
            self._remove()
            raise

    @property
    def emulated(self) -> bool:
        """Whether the link is the user-space one (:mod:`.link`), not a veth."""
        return self._emulated is not None

    def _configure(self, side: str) -> None:
        namespace, device = self.namespaces[side], self._devices[side]
        _ip("addr", "add", f"{self.addresses[side]}/24", "dev", device, namespace=namespace)
        _ip("link", "set", device, "up", namespace=namespace)

    def _join_by_veth(self) -> None:
        """A veth pair, with netem on both ends if the link is shaped."""
        _ip("link", "add", self._devices[OPERATOR], "type", "veth", "peer", "name", self._devices[ROBOT])
        for side in SIDES:
            namespace, device = self.namespaces[side], self._devices[side]
            _ip("link", "set", device, "netns", namespace)
            self._configure(side)
            if self.link.shaped:
                done = subprocess.run(["tc", "-n", namespace, "qdisc", "add", "dev", device, "root", "netem",
                                       *self.link.netem()], capture_output=True, text=True,
                                      timeout=COMMAND_TIMEOUT_S)
                if done.returncode != 0:
                    raise OSError(f"tc netem on {device}: {done.stderr.strip()}")

    def _join_by_emulated_link(self) -> None:
        """A TUN device in each namespace, made from a thread inside it, joined by :mod:`.link`."""
        from .link import EmulatedLink, open_tun

        fds: list[int] = []
        result: list[BaseException] = []

        def make(side: str) -> None:
            try:
                enter_namespace(self.namespaces[side])  # this short-lived thread only
                fds.append(open_tun(self._devices[side]))
            except OSError as error:
                result.append(error)

        for side in SIDES:
            maker = threading.Thread(target=make, args=(side,))
            maker.start()
            maker.join()
            if result:
                for fd in fds:
                    os.close(fd)
                raise OSError(f"TUN device {self._devices[side]}: {result[0]}")
            self._configure(side)
        self._emulated = EmulatedLink((fds[0], fds[1]), self.link)

    def remove(self) -> None:
        """This thread back home, then the namespaces, their link and every process in them gone."""
        self.leave()
        self._remove()

    def link_counts(self) -> dict[str, dict[str, int]] | None:
        """Packets forwarded and lost per direction by the user-space link, or None (a veth)."""
        if self._emulated is None:
            return None
        counts = list(self._emulated.counts.values())
        return {f"{OPERATOR}_to_{ROBOT}": vars(counts[0]), f"{ROBOT}_to_{OPERATOR}": vars(counts[1])}

    def environment(self, side: str, base: dict[str, str]) -> dict[str, str]:
        """``base`` for a process of ``side``: DDS over the link only (module docstring)."""
        other = ROBOT if side == OPERATOR else OPERATOR
        return {**base, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": self.addresses[other],
                "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", NAMESPACE_VARIABLE: self.namespaces[side]}

    def enter(self, side: str) -> None:
        """Move this thread (and the threads it starts from now on) to ``side``'s namespace."""
        if self._home is None:
            self._home = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
        enter_namespace(self.namespaces[side])

    def leave(self) -> None:
        """Back to the namespace this thread came from."""
        if self._home is None:
            return
        try:
            if ctypes.CDLL(None, use_errno=True).setns(self._home, CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "cannot return to this process's network namespace")
        finally:
            os.close(self._home)
            self._home = None

    def pids(self) -> dict[str, list[int]]:
        """The processes in each namespace (none once the session has stopped its nodes)."""
        found = {}
        for side, namespace in self.namespaces.items():
            done = subprocess.run(["ip", "netns", "pids", namespace], capture_output=True, text=True,
                                  timeout=COMMAND_TIMEOUT_S)
            found[side] = [int(pid) for pid in done.stdout.split()] if done.returncode == 0 else []
        return found

    def _remove(self) -> None:
        """The user-space link stopped, every process left in the namespaces killed, the namespaces
        (and so their devices) deleted."""
        if self._emulated is not None:
            self._emulated.close()
            self._emulated = None
        for pids in self.pids().values():
            for pid in set(pids) - {os.getpid()}:
                try:
                    os.kill(pid, 9)
                except ProcessLookupError:
                    pass
        for namespace in self.namespaces.values():
            if (NETNS_DIRECTORY / namespace).exists():
                subprocess.run(["ip", "netns", "del", namespace], capture_output=True, timeout=COMMAND_TIMEOUT_S)
