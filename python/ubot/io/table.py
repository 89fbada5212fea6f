"""The one CSV reader and writer of ubot: numeric tables with an optional text column or two.

``read_table`` parses a whole file at once (numpy's C parser) and checks it in arrays; a
file that fails any check is read again row by row only to name the first bad row, so an
error always says file, row and problem.  Row numbers count the header as row 1.
``write_table`` writes shortest round-trip floats (the C++ core's ``std::to_chars`` when it
is built, Python's ``repr`` otherwise), atomically.

Both accept and write UTF-8; a byte-order mark at the start of a file is ignored.
"""
from __future__ import annotations

import csv
import io
import math
import os
import warnings

import numpy as np

from .files import BOM, atomic_write_text


class TableError(ValueError):
    """A table that cannot be read; the message names the file, the row and the problem."""


def _read_text(path, error) -> str:
    src = str(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as e:
        raise error(f"{src}: cannot open ({e.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise error(f"{src}: row {line}: not UTF-8 text") from None
    return text[1:] if text.startswith(BOM) else text


def _header(text: str, src: str, required, error, expected: str) -> list:
    first = text.split("\n", 1)[0].rstrip("\r")
    if not text.strip():
        raise error(f"{src}: row 1: empty file, expected {expected} {','.join(required)}")
    try:
        header = [h.strip() for h in next(csv.reader([first]))]
    except (csv.Error, StopIteration) as e:
        raise error(f"{src}: row 1: not a CSV file ({e})") from None
    missing = [c for c in required if c not in header]
    if missing:
        raise error(f"{src}: row 1: missing column(s) {', '.join(missing)}")
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise error(f"{src}: row 1: duplicate column(s) {', '.join(dup)}")
    return header


def read_table(path, required=(), text_columns=(), error=TableError, expected: str = "columns",
               numeric_columns=None) -> dict:
    """Read a CSV; returns ``{column: array}`` for every column of the file, in file order.

    Numeric columns are float64 and must hold finite numbers; ``text_columns`` (when
    present) are object arrays of stripped strings.  With ``numeric_columns`` given, only
    those are numbers and every other column is text.  Blank rows are skipped.  Problems
    raise ``error`` (a ``ValueError`` subclass) naming file, row and column.
    """
    src = str(path)
    text = _read_text(path, error)
    header = _header(text, src, required, error, expected)
    if numeric_columns is not None:
        text_columns = tuple(h for h in header if h not in numeric_columns)
    numeric = [h for h in header if h not in text_columns]
    cols = None
    if '"' not in text and _field_counts_agree(text, len(header)):  # else the row reader decides
        cols = _read_fast(text, header, numeric, text_columns)
    if cols is None:
        cols = _read_rows(text, src, header, text_columns, error)
    if len(cols[header[0]]) == 0:
        raise error(f"{src}: no data rows")
    return cols


def _read_fast(text: str, header: list, numeric: list, text_columns) -> dict | None:
    """The whole table by numpy's C parser; None when any cell needs the row reader's look."""
    idx = {h: i for i, h in enumerate(header)}

    def load(cols, dtype):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": the caller says so
            return np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, dtype=dtype, ndmin=2, comments=None,
                              usecols=[idx[h] for h in cols])

    try:
        out = {}
        if numeric:
            m = load(numeric, np.float64)
            if not np.isfinite(m).all():
                return None  # NaN or inf: let the row reader name it
            out.update({h: np.ascontiguousarray(m[:, j]) for j, h in enumerate(numeric)})
        for h in (h for h in header if h in text_columns):
            out[h] = np.asarray([v.strip() for v in load([h], str)[:, 0].tolist()], dtype=object)
    except ValueError:
        return None
    return {h: out[h] for h in header}


def _field_counts_agree(text: str, n_fields: int) -> bool:
    """Every non-blank line has ``n_fields`` fields (pandas pads short rows silently)."""
    want = n_fields - 1
    return all(line.count(",") == want for line in text.splitlines() if line.strip(" \t,"))


def _read_rows(text: str, src: str, header: list, text_columns, error) -> dict:
    """The exact, slow path: every row checked in turn; raises at the first bad one."""
    data = {h: [] for h in header}
    reader = csv.reader(io.StringIO(text))
    try:
        next(reader)
        for rownum, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise error(f"{src}: row {rownum}: has {len(row)} fields, header has {len(header)}")
            for h, cell in zip(header, row):
                if h in text_columns:
                    data[h].append(cell.strip())
                    continue
                try:
                    v = float(cell)
                except ValueError:
                    raise error(f"{src}: row {rownum}: column '{h}' is not a number ({cell.strip()!r})") from None
                if not math.isfinite(v):
                    raise error(f"{src}: row {rownum}: column '{h}' is not a finite number ({cell.strip()!r})")
                data[h].append(v)
    except csv.Error as e:
        raise error(f"{src}: row {reader.line_num}: unreadable ({e})") from None
    return {h: np.asarray(v, dtype=object if h in text_columns else np.float64) for h, v in data.items()}


def format_rows(names: list, cols: dict) -> str:
    """CSV text of columns (numbers as shortest round-trip floats, text as is)."""
    n = len(cols[names[0]]) if names else 0
    text = [np.asarray(cols[k]).dtype == object for k in names]
    if n == 0:
        return ",".join(names) + "\n"
    if not any(text):
        return ",".join(names) + "\n" + _format_numbers(np.column_stack([np.asarray(cols[k], np.float64) for k in names]))
    # Numbers in blocks between the text columns, then the blocks joined row by row.
    parts, block = [], []
    for k, is_text in zip(names + [None], text + [True]):
        if is_text and block:
            parts.append(_format_numbers(np.column_stack([np.asarray(cols[b], np.float64) for b in block])).split("\n")[:-1])
            block = []
        if k is None:
            break
        if is_text:
            parts.append([str(v) for v in cols[k]])
        else:
            block.append(k)
    return ",".join(names) + "\n" + "".join(",".join(r) + "\n" for r in zip(*parts))


def _format_numbers(m: np.ndarray) -> str:
    """Rows of a float matrix, comma separated, one line each (trailing newline)."""
    try:
        from .. import _core

        return _core.format_csv_rows(np.ascontiguousarray(m, dtype=np.float64))
    except (ImportError, AttributeError):
        return "".join(",".join(map(repr, r)) + "\n" for r in m.tolist())


def write_table(path, cols: dict, overwrite: bool = True) -> None:
    """Write columns atomically (readers see no half-written file); ``overwrite=False``
    refuses an existing file."""
    atomic_write_text(os.fspath(path), format_rows(list(cols), cols), overwrite)
