"""A video file or a plain camera through OpenCV: images only, depth constant or absent.

- ``arg``: a file path, or an integer camera index ("0").
- depth: ``depth_mm`` gives every frame a constant depth plane (a socket held at a known
  distance); without it frames have no depth.
- intrinsics: a calibration JSON (either form of docs/data-format.md) when given; otherwise a guess — a
  ZED Mini's HD720 left camera (fx = fy = 700 px at 1280 wide, ≈85° horizontal field of
  view) scaled to the video's width, principal point at the image centre, no distortion.
  Poses from guessed intrinsics are only roughly to scale.
- capture time: the file's position (``CAP_PROP_POS_MSEC``) for files, the host's
  monotonic clock at each read for cameras; both from 0 at the first frame.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from ccs_pose.frame import Frame, Intrinsics, Rectangles
from ccs_pose.optional import OPENCV_ERRORS, opencv_log_level
from ccs_pose.source_protocol import SourceError

from .base import BaseSource, Clock, OnError

ZED_FX_PER_WIDTH = 700.0 / 1280.0


def guess_intrinsics(width: int, height: int) -> Intrinsics:
    """ZED-Mini-like pinhole for a camera nobody calibrated (see the module docstring)."""
    f = ZED_FX_PER_WIDTH * width
    return Intrinsics(f, f, width / 2.0, height / 2.0)


def load_calibration(path: str | Path) -> Intrinsics:
    p = Path(path)
    try:
        return Intrinsics.from_json(json.loads(p.read_text()))
    except FileNotFoundError:
        raise SourceError(f"{p}: calibration file not found") from None
    except (OSError, json.JSONDecodeError, ValueError, TypeError) as e:
        raise SourceError(f"{p}: not a calibration file ({str(e).splitlines()[0]})") from None


def to_bgr(image: np.ndarray) -> np.ndarray:
    """Whatever OpenCV decoded (grey, BGR, BGRA) -> (H, W, 3) uint8 BGR."""
    if image.dtype != np.uint8:
        image = cv2.convertScaleAbs(image, alpha=255.0 / max(float(image.max()), 1.0))
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


def _camera_index(arg: str | int) -> int | None:
    if isinstance(arg, int):
        return arg
    return int(arg) if arg.strip().isdigit() else None


class VideoSource(BaseSource):
    def __init__(self, arg: str | int, *, depth_mm: float | None = None, calibration: str | Path | None = None,
                 frames: int | None = None, on_error: OnError | None = None) -> None:
        index = _camera_index(arg)
        super().__init__(f"camera:{index}" if index is not None else f"video:{Path(str(arg)).name}",
                         frames=frames, on_error=on_error)
        if depth_mm is not None and not (np.isfinite(depth_mm) and depth_mm > 0):
            raise SourceError(f"--depth-mm must be a positive distance in millimetres, got {depth_mm}")
        self.depth_mm = None if depth_mm is None else float(depth_mm)
        self.intrinsics = None if calibration is None else load_calibration(calibration)
        self.is_camera = index is not None
        self._cap = self._open(index, arg)

    @staticmethod
    def _open(index: int | None, arg: str | int) -> cv2.VideoCapture:
        if index is None and not Path(str(arg)).exists():
            raise SourceError(f"{arg}: video file not found")
        if index is None and not Path(str(arg)).is_file():  # a folder, /dev/null, a pipe
            raise SourceError(f"{arg}: not a video file")
        with opencv_log_level(OPENCV_ERRORS):  # our one line, not OpenCV's warnings
            cap = cv2.VideoCapture(index if index is not None else str(arg))
        if not cap.isOpened():
            cap.release()
            if index is not None:
                raise SourceError(f"no camera at index {index}: plug one in, or pick another index")
            raise SourceError(f"{arg}: OpenCV cannot decode this video (unsupported container or codec)")
        return cap

    def _frames(self) -> Iterator[Frame]:
        clock = Clock()
        index = 0
        while True:
            ok, raw = self._cap.read()
            if not ok or raw is None:
                self.end_reason = "camera stopped delivering frames" if self.is_camera else "end of video"
                return
            t = time.monotonic() if self.is_camera else self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            image = to_bgr(raw)
            h, w = image.shape[:2]
            intr = self.intrinsics or guess_intrinsics(w, h)
            depth = None if self.depth_mm is None else np.full((h, w), self.depth_mm, np.float32)
            yield Frame(name=f"{index:06d}", image=image, depth_mm=depth, intrinsics=intr, rects=Rectangles(),
                        index=index, timestamp_s=clock.seconds(t))
            index += 1

    def _release(self) -> None:
        self._cap.release()
