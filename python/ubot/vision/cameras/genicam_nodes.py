"""Setting GenICam features by name, shared by the pylon and harvesters backends: the
standard (SFNC) name first, then the older one, with values fitted to the feature's
range and increment, and one-line errors naming the feature."""
from __future__ import annotations

import math

from . import CameraError, CameraSettings


def find_node(nodemap, name):
    """The feature ``name``, or None where the camera has none (pypylon gives a
    placeholder that says so through ``IsValid``)."""
    try:
        node = nodemap.GetNode(name)
    except Exception:  # noqa: BLE001 - SDKs raise their own types for unknown names
        return None
    if node is None or (hasattr(node, "IsValid") and not node.IsValid()):
        return None
    return node


def set_number(nodemap, names, value, where: str, integer: bool = False):
    """Set the first of ``names`` that the camera has and can write; returns its value as
    read back, or None when it has none of them."""
    for name in names:
        node = find_node(nodemap, name)
        if node is None:
            continue
        try:
            lo, hi = node.GetMin(), node.GetMax()
            if not lo <= value <= hi:
                raise CameraError(f"{where}: {name} {value:g} is outside the camera's range {lo:g}..{hi:g}")
            if integer:
                inc = node.GetInc() if hasattr(node, "GetInc") else 1
                value = int(lo + round((value - lo) / inc) * inc)
            node.SetValue(int(value) if integer else float(value))
            return node.GetValue()
        except CameraError:
            raise
        except Exception as exc:  # noqa: BLE001
            raise CameraError(f"{where}: cannot set {name} to {value!r}: {exc}".splitlines()[0]) from None
    return None


def set_string(nodemap, name: str, text: str, where: str) -> None:
    """A feature by name from text (``?Name=value`` in the camera spec)."""
    node = find_node(nodemap, name)
    if node is None:
        raise CameraError(f"{where}: the camera has no feature '{name}'")
    try:
        node.FromString(text)
    except Exception as exc:  # noqa: BLE001
        raise CameraError(f"{where}: cannot set {name} to {text!r}: {str(exc).splitlines()[0]}") from None


def apply(nodemap, settings: CameraSettings, options: dict, where: str) -> dict:
    """Options (features by name) first, then the run's exposure, gain, ROI and rate;
    returns what the camera reports it applied."""
    for name, text in options.items():
        set_string(nodemap, name, text, where)
    applied = {}
    if settings.exposure_us > 0:
        applied["exposure_us"] = set_number(nodemap, ("ExposureTime", "ExposureTimeAbs"), settings.exposure_us, where)
        if applied["exposure_us"] is None:
            raise CameraError(f"{where}: the camera has no writable exposure time")
    if settings.gain_db >= 0:
        applied["gain_db"] = set_number(nodemap, ("Gain", "GainAbs"), settings.gain_db, where)
        if applied["gain_db"] is None:
            raise CameraError(f"{where}: the camera has no writable gain in dB")
    if settings.roi:
        x, y, w, h = settings.roi
        set_number(nodemap, ("OffsetX",), 0, where, integer=True)  # room for the new size first
        set_number(nodemap, ("OffsetY",), 0, where, integer=True)
        w, h = (set_number(nodemap, ("Width",), w, where, integer=True),
                set_number(nodemap, ("Height",), h, where, integer=True))
        applied["roi"] = (set_number(nodemap, ("OffsetX",), x, where, integer=True),
                          set_number(nodemap, ("OffsetY",), y, where, integer=True), w, h)
    if settings.fps > 0:
        enable = find_node(nodemap, "AcquisitionFrameRateEnable")
        if enable is not None:
            enable.SetValue(True)
        applied["fps"] = set_number(nodemap, ("AcquisitionFrameRate", "AcquisitionFrameRateAbs"), settings.fps, where)
        if applied["fps"] is None:
            raise CameraError(f"{where}: the camera has no writable frame rate")
    return {k: v for k, v in applied.items() if v is not None and not (isinstance(v, float) and math.isnan(v))}
