"""Cameras for ``ubot run --camera BACKEND:ID``: a small plugin interface.

A backend is a class registered under the entry-point group ``ubot.cameras`` (ubot's own
five are in ``pyproject.toml``; another package adds one by declaring its own entry
point).  It is built as ``Backend(ident, settings, options)`` and gives the same
``Frame``s as every other source (``next()``, ``resync()``, ``close()``, ``name``,
``fps``); a ``Frame``'s ``t_camera_s`` is the camera's own (hardware) timestamp, in s,
where the camera has one.  ``Backend.list()`` yields ``(ident, description)`` for
``ubot cameras``.

Spec: ``BACKEND:ID[?Feature=value&...]``; the query sets camera features by name
(GenICam nodes for pylon/genicam, e.g. ``pylon:0?PixelFormat=Mono12``).  A spec without
a backend keeps its old meaning: a number is ``opencv:N``, a URL ``opencv:URL``, anything
else ``file:PATH``.
"""
from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import parse_qsl

from ..sources import SourceError

GROUP = "ubot.cameras"
# ubot's own backends, also when the package metadata (the entry points) is not installed
BUILTIN = {
    "opencv": "ubot.vision.cameras.opencv:OpenCvCamera",
    "file": "ubot.vision.cameras.opencv:FileCamera",
    "pylon": "ubot.vision.cameras.pylon:PylonCamera",
    "spinnaker": "ubot.vision.cameras.spinnaker:SpinnakerCamera",
    "genicam": "ubot.vision.cameras.genicam:GenicamCamera",
}


class CameraError(SourceError):
    """A camera that cannot be found, opened or set; the message is one line."""


@dataclass(frozen=True)
class CameraSettings:
    """What a run asks of its camera; 0 / empty leaves the camera's own setting."""

    exposure_us: float = 0.0
    gain_db: float = -1.0  # < 0: the camera's own
    roi: tuple = ()  # (x, y, width, height) px; empty: the full sensor
    fps: float = 0.0

    def __post_init__(self):
        if self.roi and (len(self.roi) != 4 or any(int(v) != v or v < 0 for v in self.roi)
                         or self.roi[2] < 1 or self.roi[3] < 1):
            raise CameraError(f"camera ROI {self.roi!r}: must be x,y,width,height in whole px (width, height >= 1)")


def parse_roi(text: str) -> tuple:
    """``"x,y,w,h"`` → a tuple of 4 ints; ``""`` → ``()``."""
    if not text:
        return ()
    try:
        roi = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise CameraError(f"camera ROI {text!r}: must be x,y,width,height in whole px") from None
    CameraSettings(roi=roi)  # checks it
    return roi


def parse_spec(spec: str) -> tuple[str, str, dict]:
    """``BACKEND:ID[?k=v&...]`` → ``(backend, ident, options)``; old-style specs mapped."""
    spec = str(spec).strip()
    if not spec:
        raise CameraError("camera: empty (give BACKEND:ID, e.g. opencv:0, file:run.mp4, pylon:0)")
    head, sep, rest = spec.partition(":")
    if sep and head in available() and not rest.startswith("//"):
        ident, _, query = rest.partition("?")
        try:
            options = dict(parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query)))
        except ValueError:
            raise CameraError(f"camera {spec!r}: options after '?' must be Name=value&...") from None
        return head, ident, options
    if spec.isdigit():
        return "opencv", spec, {}
    if "://" in spec:
        return "opencv", spec, {}
    if sep and len(head) > 1 and "/" not in head and "." not in head:
        raise CameraError(f"camera {spec!r}: unknown backend '{head}' (known: {', '.join(available())})")
    return "file", spec, {}


def available() -> dict:
    """Backend name → ``"module:Class"`` (entry points, over ubot's built-in table)."""
    found = dict(BUILTIN)
    try:
        from importlib.metadata import entry_points

        for ep in entry_points(group=GROUP):
            found[ep.name] = ep.value
    except Exception:  # noqa: BLE001 - broken metadata: the built-in table still works
        pass
    return found


def backend_class(name: str):
    import importlib

    target = available().get(name)
    if target is None:
        raise CameraError(f"camera backend '{name}': unknown (known: {', '.join(available())})")
    module, _, cls = target.partition(":")
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as exc:
        raise CameraError(f"camera backend '{name}' ({target}): cannot be loaded: {exc}") from None


def open_camera(spec: str, settings: CameraSettings = CameraSettings()):
    """The camera ``spec`` names, opened and set up as ``settings`` asks."""
    name, ident, options = parse_spec(spec)
    return backend_class(name)(ident, settings, options)


def list_cameras():
    """``(backend, spec, description)`` for each camera every backend finds, then
    ``(backend, None, why)`` for backends that cannot look (not installed)."""
    for name in available():
        try:
            cls = backend_class(name)
            found = list(cls.list())
        except CameraError as exc:
            yield name, None, str(exc)
            continue
        for ident, description in found:
            yield name, f"{name}:{ident}", description
        if not found:
            yield name, None, f"{name}: " + ("recordings are not listed (file:PATH)" if name == "file"
                                             else "none found")


__all__ = ["CameraError", "CameraSettings", "available", "backend_class", "list_cameras", "open_camera",
           "parse_roi", "parse_spec"]
