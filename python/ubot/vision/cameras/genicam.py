"""``genicam:CTI_PATH[#INDEX]`` — any GenICam/GenTL camera through harvesters
(``pip install 'ubot[genicam]'``) and the vendor's GenTL producer (the ``.cti`` file the
camera's SDK installs).  Frames carry the buffer's hardware timestamp (ns)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sources import Frame
from . import CameraError, CameraSettings
from .genicam_nodes import apply

INSTALL = "harvesters is not installed (pip install 'ubot[genicam]')"


def _harvester(cti: str, where: str):
    try:
        from harvesters.core import Harvester
    except ImportError:
        raise CameraError(f"{where}: {INSTALL}") from None
    if not Path(cti).is_file():
        raise CameraError(f"{where}: no GenTL producer file {cti!r} (the .cti your camera's SDK installs)")
    h = Harvester()
    h.add_file(cti)
    h.update()
    return h


class _Nodes:
    """harvesters' node map with the pylon-style calls ``genicam_nodes`` makes."""

    def __init__(self, node_map):
        self.node_map = node_map

    def GetNode(self, name):  # noqa: N802 - the GenICam API's spelling
        try:
            return _Node(getattr(self.node_map, name))
        except AttributeError:
            return None


class _Node:
    def __init__(self, node):
        self.node = node

    def GetMin(self):  # noqa: N802
        return self.node.min

    def GetMax(self):  # noqa: N802
        return self.node.max

    def GetInc(self):  # noqa: N802
        return getattr(self.node, "inc", 1)

    def GetValue(self):  # noqa: N802
        return self.node.value

    def SetValue(self, v):  # noqa: N802
        self.node.value = v

    def FromString(self, text):  # noqa: N802
        self.node.from_string(text)


class GenicamCamera:
    def __init__(self, ident: str, settings: CameraSettings = CameraSettings(), options: dict | None = None):
        cti, _, index = ident.partition("#")
        where = f"genicam:{ident}"
        self.h = _harvester(cti, where)
        if not self.h.device_info_list:
            self.h.reset()
            raise CameraError(f"{where}: the producer finds no camera")
        i = int(index) if index.isdigit() else 0
        if i >= len(self.h.device_info_list):
            self.h.reset()
            raise CameraError(f"{where}: camera #{i} not found ({len(self.h.device_info_list)} found)")
        try:
            self.ia = self.h.create(i)
            nodes = _Nodes(self.ia.remote_device.node_map)
            self.applied = apply(nodes, settings, options or {}, where)
            self.ia.start()
        except CameraError:
            self.h.reset()
            raise
        except Exception as exc:  # noqa: BLE001
            self.h.reset()
            raise CameraError(f"{where}: cannot be opened: {str(exc).splitlines()[0]}") from None
        self.name = where
        self.fps = settings.fps or None
        self._ts0 = None

    @staticmethod
    def list():
        try:
            import harvesters.core  # noqa: F401
        except ImportError:
            raise CameraError(f"genicam: {INSTALL}") from None
        raise CameraError("genicam: cannot look without the camera's GenTL producer: "
                          "give it as --camera genicam:CTI_PATH")

    def next(self) -> Frame:
        try:
            with self.ia.fetch(timeout=2.0) as buf:
                comp = buf.payload.components[0]
                img = np.array(comp.data.reshape(comp.height, comp.width), copy=True)
                ts = buf.timestamp_ns
        except Exception as exc:  # noqa: BLE001 - harvesters' timeout and transport errors
            raise CameraError(f"{self.name}: no frame: {str(exc).splitlines()[0] or type(exc).__name__}") from None
        if self._ts0 is None:
            self._ts0 = ts
        return Frame((ts - self._ts0) / 1e9, img, t_camera_s=ts / 1e9)

    def resync(self) -> None:
        pass

    def close(self) -> None:
        try:
            self.ia.stop()
            self.ia.destroy()
        finally:
            self.h.reset()
