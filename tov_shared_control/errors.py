"""Errors for bad input: one line that names the file (or parameter) and the key."""
from __future__ import annotations


class InputError(ValueError):
    """Bad user input. ``str(error)`` is ``"<source>: <key>: <what is wrong>"``."""

    def __init__(self, source: str, key: str, message: str):
        self.source = source
        self.key = key
        self.message = message
        parts = [part for part in (source, key) if part]
        super().__init__(": ".join(parts + [message]))
