"""``spinnaker:INDEX`` — FLIR (Point Grey) cameras such as the Blackfly through FLIR's
PySpin.  The Spinnaker SDK and its PySpin wheel come from FLIR's site, not from PyPI:
without them the backend says so in one line.  Frames carry ``Image.GetTimeStamp()``
(ns)."""
from __future__ import annotations

import numpy as np

from ..sources import Frame
from . import CameraError, CameraSettings

INSTALL = ("PySpin is not installed: install FLIR's Spinnaker SDK and the PySpin wheel that comes with it "
           "(flir.com; not on PyPI)")


def _pyspin(where: str):
    try:
        import PySpin
    except ImportError:
        raise CameraError(f"{where}: {INSTALL}") from None
    return PySpin


class SpinnakerCamera:
    def __init__(self, ident: str, settings: CameraSettings = CameraSettings(), options: dict | None = None):
        where = self.name = f"spinnaker:{ident}"
        ps = self.ps = _pyspin(where)
        if options:
            raise CameraError(f"{where}: takes no options (got {', '.join(options)})")
        self.system = ps.System.GetInstance()
        cams = self.system.GetCameras()
        i = int(ident) if ident.isdigit() else 0
        if i >= cams.GetSize():
            cams.Clear()
            self.system.ReleaseInstance()
            raise CameraError(f"{where}: camera #{i} not found ({cams.GetSize()} found)")
        self.cam = cams.GetByIndex(i)
        cams.Clear()
        self.cam.Init()
        try:
            if settings.exposure_us > 0:
                self.cam.ExposureAuto.SetValue(ps.ExposureAuto_Off)
                self.cam.ExposureTime.SetValue(settings.exposure_us)
            if settings.gain_db >= 0:
                self.cam.GainAuto.SetValue(ps.GainAuto_Off)
                self.cam.Gain.SetValue(settings.gain_db)
            if settings.roi:
                x, y, w, h = settings.roi
                self.cam.OffsetX.SetValue(0)
                self.cam.OffsetY.SetValue(0)
                self.cam.Width.SetValue(w)
                self.cam.Height.SetValue(h)
                self.cam.OffsetX.SetValue(x)
                self.cam.OffsetY.SetValue(y)
            if settings.fps > 0:
                self.cam.AcquisitionFrameRateEnable.SetValue(True)
                self.cam.AcquisitionFrameRate.SetValue(settings.fps)
            self.cam.TLStream.StreamBufferHandlingMode.SetValue(ps.StreamBufferHandlingMode_NewestOnly)
            self.cam.BeginAcquisition()
        except ps.SpinnakerException as exc:
            self.close()
            raise CameraError(f"{where}: cannot be set up: {exc}") from None
        self.fps = settings.fps or None
        self._ts0 = None

    @staticmethod
    def list():
        ps = _pyspin("spinnaker")
        system = ps.System.GetInstance()
        cams = system.GetCameras()
        try:
            for i in range(cams.GetSize()):
                nm = cams.GetByIndex(i).GetTLDeviceNodeMap()
                yield str(i), ps.CStringPtr(nm.GetNode("DeviceModelName")).GetValue()
        finally:
            cams.Clear()
            system.ReleaseInstance()

    def next(self) -> Frame:
        try:
            img = self.cam.GetNextImage(2000)
        except self.ps.SpinnakerException as exc:
            raise CameraError(f"{self.name}: no frame: {exc}") from None
        try:
            if img.IsIncomplete():
                raise CameraError(f"{self.name}: incomplete frame (status {img.GetImageStatus()})")
            arr, ts = np.array(img.GetNDArray(), copy=True), img.GetTimeStamp()
        finally:
            img.Release()
        if self._ts0 is None:
            self._ts0 = ts
        return Frame((ts - self._ts0) / 1e9, arr, t_camera_s=ts / 1e9)

    def resync(self) -> None:
        pass  # NewestOnly buffering

    def close(self) -> None:
        try:
            if self.cam.IsStreaming():
                self.cam.EndAcquisition()
            self.cam.DeInit()
        finally:
            del self.cam
            self.system.ReleaseInstance()
