"""CSV tables of the experiments: written by the runs, read back by the report (``--from-csv``).

Numbers are written with ``repr`` precision; ``inf`` (no joint path) is written as ``inf``.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from ..errors import InputError


def write_csv(file: Path, columns: Sequence[str], rows: Iterable[Mapping[str, object]]) -> Path:
    file = Path(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    with file.open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(columns), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({key: _text(row[key]) for key in columns})
    return file


def read_csv(file: Path, columns: Sequence[str]) -> list[dict[str, object]]:
    """Rows of ``file`` with numeric fields as floats; every column of ``columns`` must exist."""
    file = Path(file)
    try:
        with file.open(newline="") as stream:
            reader = csv.DictReader(stream)
            header = reader.fieldnames or []
            missing = [c for c in columns if c not in header]
            if missing:
                raise InputError(str(file), missing[0], "missing column (run the experiment again)")
            return [{key: _value(text) for key, text in row.items()} for row in reader]
    except OSError as error:
        raise InputError(str(file), "", f"cannot read ({error.strerror}); run the experiment first") from None


def column(rows: Sequence[Mapping[str, object]], key: str) -> np.ndarray:
    return np.array([float(row[key]) for row in rows])


def _text(value: object) -> str:
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (np.integer,)):
        return str(int(value))
    return str(value)


def _value(text: str) -> object:
    try:
        return float(text)
    except (TypeError, ValueError):
        return text
