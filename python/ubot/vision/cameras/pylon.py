"""``pylon:SERIAL|INDEX`` — Basler cameras through pypylon (``pip install 'ubot[basler]'``).

Frames come with the camera's hardware timestamp (``GrabResult.TimeStamp``: ticks of
``GevTimestampTickFrequency`` on GigE cameras, ns on USB3 ones) and its frame counter
(``BlockID``: a gap is a frame the camera took and the loop never saw).  The loop's clock
``t_s`` is the timestamp since the first frame, so velocities use the sensor's own
timing; a camera that stamps 0 (pylon's emulation does) gets the host's monotonic clock
at the grab instead, and no ``t_camera_s``.  Grabbing keeps only the latest image: a loop that falls behind gets the newest
frame, never a stale one.  ``PYLON_CAMEMU=N`` makes pylon offer N emulated cameras
(test patterns, or a folder of images with
``?TestImageSelector=Off&ImageFilename=DIR&ImageFileMode=On``: features are set in the order given).
"""
from __future__ import annotations

import time

import numpy as np

from ..sources import Frame
from . import CameraError, CameraSettings
from .genicam_nodes import find_node, apply

INSTALL = "pypylon is not installed (pip install 'ubot[basler]')"


def _pylon():
    try:
        from pypylon import pylon
    except ImportError:
        raise CameraError(f"pylon: {INSTALL}") from None
    return pylon


class PylonCamera:
    def __init__(self, ident: str, settings: CameraSettings = CameraSettings(), options: dict | None = None):
        pylon = self._pylon = _pylon()
        where = f"pylon:{ident}"
        tl = pylon.TlFactory.GetInstance()
        devices = list(tl.EnumerateDevices())
        if not devices:
            raise CameraError(f"{where}: no Basler camera found (PYLON_CAMEMU=1 offers an emulated one)")
        serials = [d.GetSerialNumber() for d in devices]
        if ident in serials:
            dev = devices[serials.index(ident)]
        elif ident == "" or (ident.isdigit() and int(ident) < len(devices)):
            dev = devices[int(ident or 0)]
        else:
            raise CameraError(f"{where}: no such camera (found: {', '.join(serials)})")
        try:
            self.cam = pylon.InstantCamera(tl.CreateDevice(dev))
            self.cam.Open()
        except Exception as exc:  # noqa: BLE001 - pylon's own exception types
            raise CameraError(f"{where}: cannot be opened: {str(exc).splitlines()[0]}") from None
        self.serial = dev.GetSerialNumber()
        self.name = f"pylon:{self.serial} ({dev.GetModelName()})"
        try:
            nodemap = self.cam.GetNodeMap()
            self.applied = apply(nodemap, settings, options or {}, where)
            tick = find_node(nodemap, "GevTimestampTickFrequency")
            self.tick_hz = float(tick.GetValue()) if tick is not None and _readable(tick) else 1e9
            rate = find_node(nodemap, "ResultingFrameRate") or find_node(nodemap, "ResultingFrameRateAbs")
            self.fps = float(rate.GetValue()) if rate is not None and _readable(rate) else (settings.fps or None)
            self._converter = None
            if self.cam.PixelFormat.GetValue() != "Mono8":
                self._converter = pylon.ImageFormatConverter()
                self._converter.OutputPixelFormat = pylon.PixelType_Mono8
            self.cam.StartGrabbing(pylon.GrabStrategy_LatestImageOnly)
        except Exception:
            self.cam.Close()
            raise
        # a frame not here within 5 periods (at least 2 s) is a camera that stopped
        self.timeout_ms = int(max(2000, 5e3 / self.fps if self.fps else 2000))
        self._ts0 = None
        self._t_open = time.monotonic()

    @staticmethod
    def list():
        pylon = _pylon()
        for d in pylon.TlFactory.GetInstance().EnumerateDevices():
            yield d.GetSerialNumber(), f"{d.GetFriendlyName()} ({d.GetModelName()}, {d.GetDeviceClass()})"

    def next(self) -> Frame:
        pylon = self._pylon
        try:
            res = self.cam.RetrieveResult(self.timeout_ms, pylon.TimeoutHandling_Return)
        except Exception as exc:  # noqa: BLE001
            raise CameraError(f"{self.name}: grab failed: {str(exc).splitlines()[0]}") from None
        if res is None or not res.IsValid():
            raise CameraError(f"{self.name}: no frame in {self.timeout_ms / 1e3:g} s (camera unplugged or stopped)")
        try:
            if not res.GrabSucceeded():
                raise CameraError(f"{self.name}: grab failed: {res.GetErrorDescription()}")
            ts, block, t_host = res.TimeStamp, res.BlockID, time.monotonic() - self._t_open
            img = (self._converter.Convert(res).GetArray() if self._converter is not None else res.GetArray())
            img = np.array(img, copy=True)  # the buffer goes back to pylon on Release
        finally:
            res.Release()
        if not ts:  # no hardware clock
            return Frame(t_host, img, camera_frame=int(block))
        if self._ts0 is None:
            self._ts0 = ts
        return Frame((ts - self._ts0) / self.tick_hz, img, t_camera_s=ts / self.tick_hz, camera_frame=int(block))

    def resync(self) -> None:
        pass  # LatestImageOnly: nothing stale is queued

    def close(self) -> None:
        try:
            if self.cam.IsGrabbing():
                self.cam.StopGrabbing()
        finally:
            self.cam.Close()


def _readable(node) -> bool:
    try:
        node.GetValue()
        return True
    except Exception:  # noqa: BLE001
        return False
