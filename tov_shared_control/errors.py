"""Errors for bad input: one line that names the file (or parameter) and the key."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


class InputError(ValueError):
    """Bad user input. ``str(error)`` is ``"<source>: <key>: <what is wrong>"``."""

    def __init__(self, source: str, key: str, message: str):
        self.source = source
        self.key = key
        self.message = message
        parts = [part for part in (source, key) if part]
        super().__init__(": ".join(parts + [message]))


def read_yaml(file: str | Path) -> Any:
    """The YAML document in ``file``, or an :class:`InputError` naming the file (and the line)."""
    source = str(file)
    try:
        text = Path(file).read_text()
    except OSError as error:
        raise InputError(source, "", f"cannot read ({error.strerror or error})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None)
        raise InputError(source, where, f"malformed YAML: {problem}" if problem else "malformed YAML") from None
