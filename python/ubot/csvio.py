"""Small numeric CSV tables for the batch commands (``ubot solve/predict --batch``)."""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from .runlog import atomic_write_text


class TableError(ValueError):
    """A table that cannot be read; the message names the file, the row and the problem."""


def read_table(path, required: tuple, optional: tuple = ()) -> dict:
    """Read a CSV of numbers; returns {column: float array} for every column in the file."""
    src = str(path)
    try:
        fh = open(path, newline="")
    except OSError as e:
        raise TableError(f"{src}: cannot open ({e.strerror})") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise TableError(f"{src}: row 1: empty file, expected columns {','.join(required)}") from None
        except (csv.Error, UnicodeDecodeError) as e:
            raise TableError(f"{src}: row 1: not a CSV file ({e})") from None
        missing = [c for c in required if c not in header]
        if missing:
            raise TableError(f"{src}: row 1: missing column(s) {', '.join(missing)}")
        data = {h: [] for h in header}
        try:
            for rownum, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) != len(header):
                    raise TableError(f"{src}: row {rownum}: has {len(row)} fields, header has {len(header)}")
                for h, cell in zip(header, row):
                    try:
                        v = float(cell)
                    except ValueError:
                        raise TableError(f"{src}: row {rownum}: column '{h}' is not a number ({cell.strip()!r})") from None
                    if not math.isfinite(v):
                        raise TableError(f"{src}: row {rownum}: column '{h}' is not a finite number ({cell.strip()!r})")
                    data[h].append(v)
        except (csv.Error, UnicodeDecodeError) as e:
            raise TableError(f"{src}: row {reader.line_num}: unreadable ({e})") from None
    if not data[header[0]]:
        raise TableError(f"{src}: no data rows")
    return {h: np.asarray(v) for h, v in data.items()}


def write_table(path, cols: dict) -> None:
    """Write columns atomically (readers see no half-written file)."""
    names = list(cols)
    n = len(cols[names[0]])
    lines = [",".join(names)] + [",".join(repr(float(cols[k][i])) for k in names) for i in range(n)]
    atomic_write_text(os.fspath(path), "\n".join(lines) + "\n")
