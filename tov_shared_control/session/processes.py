"""A process tree seen from ``/proc``: parents, descendants, resident set and CPU time.

Linux only (``/proc/<pid>/stat``, ``status``, ``cmdline``); a process that ends between two
reads is skipped (None), never an error. Used by the session (CPU of its nodes) and the soak.
"""
from __future__ import annotations

import os
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping


def parent_pids() -> dict[int, int]:
    """``{pid: parent pid}`` of every process, from ``/proc/<pid>/stat``."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    return parents


def descendants(root: int, parents: Mapping[int, int]) -> list[int]:
    """The pids below ``root`` in the process tree (children, their children, ...)."""
    children: dict[int, list[int]] = defaultdict(list)
    for pid, parent in parents.items():
        children[parent].append(pid)
    found, todo = [], list(children[root])
    while todo:
        pid = todo.pop()
        found.append(pid)
        todo.extend(children[pid])
    return sorted(found)


def process_name(pid: int, executables: Mapping[str, str]) -> str | None:
    """``executables[e]`` for the first argument ``e`` of the process's command line found in
    ``executables`` ({executable: name}), else None."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    encoded = {executable.encode(): name for executable, name in executables.items()}
    return next((encoded[arg] for arg in argv if arg in encoded), None)


def rss_kib(pid: int) -> int | None:
    """Resident set size (KiB) of a live process, ``VmRSS`` of ``/proc/<pid>/status``."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time (s) of a live process, from ``/proc/<pid>/stat``."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(stat[11]) + int(stat[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class Samples:
    """Per process, the sample times (s, monotonic) with RSS (KiB) and CPU time (s)."""

    t: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    rss: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    cpu: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    load: list[tuple[float, float]] = field(default_factory=list)  # (t, 1-minute load average)

    def take(self, root: int, root_name: str, executables: Mapping[str, str], now: float) -> set[str]:
        """Sample ``root`` (as ``root_name``) and those of its descendants that run one of
        ``executables`` ({executable: name}); the names sampled."""
        named = {root_name: root}
        for pid in descendants(root, parent_pids()):
            name = process_name(pid, executables)
            if name is not None:
                named.setdefault(name, pid)
        sampled = set()
        for name, pid in named.items():
            rss, cpu = rss_kib(pid), cpu_seconds(pid)
            if rss is None or cpu is None:
                continue
            self.t[name].append(now)
            self.rss[name].append(rss)
            self.cpu[name].append(cpu)
            sampled.add(name)
        self.load.append((now, os.getloadavg()[0]))
        return sampled
