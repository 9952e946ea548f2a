"""Node processes: start each node of a session in its own process, stop them all.

Each node runs its module's ``main()`` in this interpreter (the same code as the session, from
an install or from the source tree), in its own process group, with stdout and stderr in
``<bag>/logs/<node>.{stdout,stderr}``. It first asks the kernel to SIGKILL it when the session
process dies (``PR_SET_PDEATHSIG`` = 1), and exits if the session already died before that;
then, in a two-host session, it enters its side's network namespace (:mod:`.network`), and it
takes its own real-time priority (docs/design.md §7) before its slow imports, so that a node
starting late is not starved by the session's nodes already running.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import deque
from pathlib import Path
from typing import Iterable

from .config import PACKAGE, NodeSpec
from .network import NAMESPACE_VARIABLE

_NODE_BOOT = """\
import ctypes, os, signal, sys
ctypes.CDLL(None).prctl(1, signal.SIGKILL)
if os.getppid() != int(sys.argv[1]):
    sys.exit(1)
sys.argv = sys.argv[2:]
if os.environ.get("{namespace_variable}"):  # a side of a two-host session (session/network.py)
    from {package}.session.network import enter_namespace
    enter_namespace(os.environ["{namespace_variable}"])
from {package} import realtime
realtime.request("{name}")  # the node's own priority from its first import on (not the recorder's)
from {package}.nodes.{module} import main
sys.exit(main())
"""


def node_command(spec: NodeSpec, params_file: Path) -> tuple[list[str], dict[str, str]]:
    """The command line and extra environment that start ``spec`` with this process's code."""
    import tov_shared_control

    source_root = str(Path(tov_shared_control.__file__).resolve().parent.parent)
    code = _NODE_BOOT.format(package=PACKAGE, module=spec.module, name=spec.name,
                             namespace_variable=NAMESPACE_VARIABLE)
    ros_args = ["--ros-args", "--params-file", str(params_file), "-r", f"__node:={spec.name}"]
    python_path = os.pathsep.join(filter(None, [source_root, os.environ.get("PYTHONPATH")]))
    return [sys.executable, "-c", code, str(os.getpid()), spec.executable, *ros_args], {"PYTHONPATH": python_path}


class NodeProcess:
    """One node's process and its log files."""

    def __init__(self, spec: NodeSpec, params_file: Path, log_dir: Path, env: dict[str, str]):
        self.spec = spec
        command, extra_env = node_command(spec, params_file)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.stderr_path = log_dir / f"{spec.name}.stderr"
        self._stdout = open(log_dir / f"{spec.name}.stdout", "wb")
        self._stderr = open(self.stderr_path, "wb")
        self.process = subprocess.Popen(
            command, env={**env, **extra_env, "PYTHONUNBUFFERED": "1"}, stdin=subprocess.DEVNULL,
            stdout=self._stdout, stderr=self._stderr, start_new_session=True)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def pid(self) -> int:
        return self.process.pid

    def poll(self) -> int | None:
        return self.process.poll()

    def signal(self, number: int) -> None:
        if self.process.poll() is None:
            try:
                os.kill(self.process.pid, number)
            except ProcessLookupError:
                pass

    def stderr_tail(self, lines: int = 8) -> list[str]:
        self._stderr.flush()
        try:
            with open(self.stderr_path, "rb") as stream:
                tail = deque(stream, maxlen=lines)
        except OSError:
            return []
        return [line.decode(errors="replace").rstrip() for line in tail if line.strip()]

    def close(self) -> None:
        self._stdout.close()
        self._stderr.close()


def stop_processes(processes: Iterable[NodeProcess], stop_timeout: float, kill_timeout: float) -> None:
    """SIGINT, then SIGTERM after ``stop_timeout``, then SIGKILL after ``kill_timeout``."""
    processes = list(processes)
    for number, timeout in ((signal.SIGINT, stop_timeout), (signal.SIGTERM, kill_timeout), (signal.SIGKILL, 5.0)):
        alive = [p for p in processes if p.poll() is None]
        if not alive:
            return
        for process in alive:
            process.signal(number)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.02)

