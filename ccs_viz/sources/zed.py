"""Stereolabs ZED Mini / ZED 2 through the ZED SDK's Python API (``pyzed.sl``), live or ``.svo``.

The thesis's camera. The SDK delivers the rectified left image (BGRA) and a depth map
registered to it, in the unit we ask for — millimetres — with NaN/±inf where stereo
matching failed; the left camera's rectified calibration has no distortion. Capture time
is the SDK's image timestamp, from 0 at the first frame. A ``.svo``/``.svo2`` recording is
read frame by frame (not real time); its end, or a camera that stops grabbing, ends the
stream cleanly.

The SDK calls are kept thin; ``zed_frame`` (arrays + calibration -> Frame) holds all the
conversion and is tested without the SDK.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ccs_pose.frame import Frame, Intrinsics, Rectangles
from ccs_pose.optional import optional_import
from ccs_pose.source_protocol import SourceError

from .base import BaseSource, Clock, OnError, depth_to_mm

INSTALL_HINT = ("ZED source needs the ZED SDK's Python API (pyzed): install the ZED SDK from "
                "stereolabs.com, then run its get_python_api.py")
RESOLUTIONS = ("HD2K", "HD1080", "HD1200", "HD720", "SVGA", "VGA", "AUTO")
# newest first: NEURAL exists from SDK 4, ULTRA until SDK 4
DEPTH_MODES = ("NEURAL", "ULTRA", "QUALITY", "PERFORMANCE")


def import_sl() -> Any:
    return optional_import("pyzed.sl", INSTALL_HINT, SourceError)


def zed_frame(index: int, image_bgra: np.ndarray, depth: np.ndarray | None, intrinsics: Intrinsics,
              timestamp_s: float | None) -> Frame:
    """The SDK's left image (H, W, 4) uint8 BGRA (or BGR) and depth (H, W) float32 mm -> Frame.

    Copies both: the SDK reuses its ``sl.Mat`` buffers at the next grab.
    """
    img = np.asarray(image_bgra)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        raise ValueError(f"ZED left image must be (H, W, 4) uint8 BGRA, got {img.shape} {img.dtype}")
    image = img[:, :, :3].copy()  # C-contiguous BGR
    depth_mm = None
    if depth is not None:
        d = np.asarray(depth)
        depth_mm = depth_to_mm(d[:, :, 0] if d.ndim == 3 else d)
    return Frame(name=f"{index:06d}", image=image, depth_mm=depth_mm, intrinsics=intrinsics, rects=Rectangles(),
                 index=index, timestamp_s=timestamp_s)


def zed_intrinsics(left_cam: Any) -> Intrinsics:
    """Rectified left-camera parameters (``CameraParameters``): fx, fy, cx, cy in pixels, no distortion."""
    return Intrinsics(float(left_cam.fx), float(left_cam.fy), float(left_cam.cx), float(left_cam.cy))


def _calibration(info: Any) -> Any:
    """SDK 4/5 nest it under camera_configuration; SDK 3 has it on the info itself."""
    conf = getattr(info, "camera_configuration", None)
    return (conf if conf is not None else info).calibration_parameters


def _enum(owner: Any, names: tuple[str, ...], what: str) -> Any:
    for n in names:
        if hasattr(owner, n):
            return getattr(owner, n)
    raise SourceError(f"this ZED SDK has none of the {what} {', '.join(names)}")


class ZedSource(BaseSource):
    def __init__(self, arg: str | None = None, *, resolution: str = "HD720", depth_mode: str | None = None,
                 frames: int | None = None, on_error: OnError | None = None) -> None:
        sl = import_sl()
        self.sl = sl
        self.svo = Path(arg) if arg else None
        super().__init__(f"zed:{self.svo.name}" if self.svo else "zed:camera", frames=frames, on_error=on_error)
        if self.svo is not None and not self.svo.is_file():
            raise SourceError(f"{self.svo}: SVO recording not found")
        if resolution.upper() not in RESOLUTIONS:
            raise SourceError(f"ZED resolution must be one of {', '.join(RESOLUTIONS)}, got {resolution}")
        self._cam = sl.Camera()
        self._open(self._init_params(resolution.upper(), depth_mode))
        self.intrinsics = zed_intrinsics(_calibration(self._cam.get_camera_information()).left_cam)

    def _init_params(self, resolution: str, depth_mode: str | None) -> Any:
        sl = self.sl
        init = sl.InitParameters()
        init.coordinate_units = sl.UNIT.MILLIMETER
        init.depth_mode = _enum(sl.DEPTH_MODE, (depth_mode.upper(),) if depth_mode else DEPTH_MODES, "depth modes")
        if self.svo is not None:
            init.set_from_svo_file(str(self.svo))
            init.svo_real_time_mode = False
        else:
            init.camera_resolution = _enum(sl.RESOLUTION, (resolution,), "resolutions")
        return init

    def _open(self, init: Any) -> None:
        err = self._cam.open(init)
        if err == self.sl.ERROR_CODE.SUCCESS:
            return
        self._cam.close()
        if self.svo is not None:
            raise SourceError(f"{self.svo}: the ZED SDK cannot open this SVO file ({err})")
        if err == getattr(self.sl.ERROR_CODE, "CAMERA_NOT_DETECTED", None):
            raise SourceError("no ZED camera found: plug the ZED Mini / ZED 2 into a USB 3 port, or pass an .svo file")
        raise SourceError(f"the ZED camera did not open ({err}); "
                          "check the USB 3 cable and the ZED SDK's ZED_Diagnostic")

    def _frames(self) -> Iterator[Frame]:
        sl = self.sl
        runtime, image, depth = sl.RuntimeParameters(), sl.Mat(), sl.Mat()
        clock = Clock()
        index = 0
        while True:
            err = self._cam.grab(runtime)
            if err != sl.ERROR_CODE.SUCCESS:
                end = getattr(sl.ERROR_CODE, "END_OF_SVOFILE_REACHED", None)
                self.end_reason = "end of SVO recording" if err == end else f"camera stopped delivering frames ({err})"
                return
            self._cam.retrieve_image(image, sl.VIEW.LEFT)
            self._cam.retrieve_measure(depth, sl.MEASURE.DEPTH)
            t_s = self._cam.get_timestamp(sl.TIME_REFERENCE.IMAGE).get_nanoseconds() * 1e-9
            try:
                frame = zed_frame(index, image.get_data(), depth.get_data(), self.intrinsics, clock.seconds(t_s))
            except ValueError as e:
                self.report(f"{index:06d}", index, str(e))
                frame = None
            index += 1
            if frame is not None:
                yield frame

    def _release(self) -> None:
        self._cam.close()
