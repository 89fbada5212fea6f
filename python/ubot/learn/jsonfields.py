"""Fields of the model file's JSON, each read with its check: a missing or malformed one
is a ``ModelFileError`` that names it (``where.key``)."""
from __future__ import annotations

import math

import numpy as np

from .errors import ModelFileError


def required(d, key, typ, where):
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing '{key}'")
    v = d[key]
    if not isinstance(v, typ):
        raise ModelFileError(f"{where}.{key}: expected {typ.__name__}")
    return v


def number(d, key, where) -> float:
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing '{key}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ModelFileError(f"{where}.{key}: not a finite number ({v!r})")
    return float(v)


def array(d, key, where, ndim) -> np.ndarray:
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing '{key}'")
    try:
        a = np.asarray(d[key], dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(f"{where}.{key}: not an array of numbers") from None
    if a.ndim != ndim or not np.all(np.isfinite(a)):
        raise ModelFileError(f"{where}.{key}: expected a {ndim}-D array of finite numbers")
    return a
