"""What the command-line tools share: one-line errors with exit code 2, number lists, the machine.

Every tool reports bad input as a single line ``"<tool>: <file or option>: <key>: <problem>"``
on stderr and exits with code 2 (no traceback); see :class:`.errors.InputError`.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, NoReturn, Sequence

from ..errors import InputError
from ..resources import DEFAULT_TIP, DEFAULT_URDF, robot_file
from ..grasps.scene import PANDA, PANDA_TOP_GRASP_Q, TOP_GRASP_Q

EXIT_BAD_INPUT = 2


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see --help)\n")


def run(prog: str, body: Callable[[], int]) -> int:
    """Run ``body``; an :class:`InputError` becomes one stderr line and exit code 2."""
    try:
        return body()
    except InputError as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader went away (`| head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


@contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """Discard what native libraries write to file descriptor 2 (urdfdom prints its parse errors
    there before Pinocchio raises); the Python exception still carries the message."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def parse_numbers(text: str, source: str, key: str = "") -> list[float]:
    """``"0.1 -0.2, 3"`` → ``[0.1, -0.2, 3.0]`` (separated by spaces and/or commas)."""
    numbers = []
    for token in text.replace(",", " ").split():
        try:
            numbers.append(float(token))
        except ValueError:
            raise InputError(source, key, f"{token!r} is not a number") from None
    if not numbers:
        raise InputError(source, key, "expected a list of numbers, got nothing")
    return numbers


def parse_axes(text: str, source: str) -> tuple[int, ...]:
    """Task axes ``"0 1"`` → ``(0, 1)``: distinct position axes among 0 (x), 1 (y), 2 (z)."""
    axes = []
    for token in text.replace(",", " ").split():
        if token not in ("0", "1", "2"):
            raise InputError(source, "", f"{token!r} is not a position axis (0, 1 or 2)")
        axes.append(int(token))
    if not axes or len(set(axes)) != len(axes):
        raise InputError(source, "", "expected distinct axes among 0, 1, 2, e.g. \"0 1\"")
    return tuple(axes)


def machine_description() -> dict:
    """CPU model, core count, Python and numerical library versions of this machine."""
    import numpy
    import pinocchio

    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "pinocchio": pinocchio.__version__,
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def format_vector(values: Sequence[float], digits: int = 4) -> str:
    return "[" + " ".join(f"{value:+.{digits}f}" for value in values) + "]"


def packaged_urdf(urdf: str) -> str:
    """``urdf``, or the packaged robot of that name (``panda``) when there is no such file."""
    if not Path(urdf).exists() and robot_file(urdf).is_file():
        return str(robot_file(urdf))
    return urdf


def packaged_top_grasp(urdf: str, tip: str):
    """The default scene's top-grasp configuration of a packaged robot (``None`` for another arm)."""
    if tip == DEFAULT_TIP:
        for robot, q in ((DEFAULT_URDF, TOP_GRASP_Q), (PANDA, PANDA_TOP_GRASP_Q)):
            if Path(urdf).resolve() == robot_file(robot).resolve():
                return q
    return None
