"""A small text progress bar on stderr for the long experiment runs (no dependency)."""
from __future__ import annotations

import sys
import time
from typing import IO


class ProgressBar:
    """``[#####.....]  12/41  two_link  0:03`` redrawn in place; ``close()`` ends the line.

    Drawn only on a terminal unless ``always`` is set, so logs and CI output stay clean
    (a non-terminal gets one line per 10 % instead).
    """

    WIDTH = 30

    def __init__(self, total: int, label: str, stream: IO[str] | None = None, always: bool = False):
        if total < 1:
            raise ValueError(f"progress total must be ≥ 1, got {total}")
        self.total = total
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.interactive = always or bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0
        self.started = time.monotonic()
        self._last_decile = -1

    def line(self) -> str:
        filled = int(self.WIDTH * self.done / self.total)
        elapsed = int(time.monotonic() - self.started)
        return (f"[{'#' * filled}{'.' * (self.WIDTH - filled)}] {self.done:>4}/{self.total}  "
                f"{self.label}  {elapsed // 60}:{elapsed % 60:02d}")

    def update(self, steps: int = 1) -> None:
        self.done = min(self.total, self.done + steps)
        if self.interactive:
            self.stream.write("\r" + self.line())
            self.stream.flush()
            return
        decile = 10 * self.done // self.total
        if decile != self._last_decile:
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()
