"""Intel RealSense through ``pyrealsense2``: a camera, or a recording played back.

- ``arg``: None = the first connected camera; a serial number = that camera; a path to a
  recording (``.bag``; librealsense ≥ 2.57 records ROS 2 ``.db3``) = playback, not real
  time, so every recorded frame is processed.
- depth is aligned to the colour image (``rs.align(rs.stream.color)``): depth pixel
  (u, v) is the distance at colour pixel (u, v); millimetres = raw × the depth sensor's
  depth scale (metres per unit) × 1000; 0 (no data) and pixels the depth camera cannot
  see from its viewpoint become NaN.
- intrinsics are the colour stream's, read from the device or the recording.
- capture time is the frame's device timestamp (ms), from 0 at the first frame.

The stream ends cleanly at the end of a recording, or when a camera delivers nothing for
``timeout_s`` seconds (unplugged, stalled).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ccs_pose.frame import Frame, Intrinsics, Rectangles
from ccs_pose.optional import optional_import, preload_libusb
from ccs_pose.source_protocol import SourceError

from .base import BaseSource, Clock, OnError, depth_to_mm

INSTALL_HINT = "RealSense source needs pyrealsense2: pip install pyrealsense2"
RECORDING_SUFFIXES = (".bag", ".db3")
POLL_MS = 200


def import_rs() -> Any:
    """pyrealsense2, its libusb taken from the libusb-package wheel when the system has none;
    a one-line SourceError when it cannot load."""
    preload_libusb()
    return optional_import("pyrealsense2", INSTALL_HINT, SourceError)


# --------------------------------------------------------------------------- pure conversions
def colour_to_bgr(pixels: np.ndarray, fmt: str) -> np.ndarray:
    """A colour frame's pixels in RealSense format ``fmt`` ("rgb8", "bgr8", "rgba8", "bgra8", "yuyv") -> BGR."""
    fmt = fmt.lower()
    if fmt == "bgr8":
        return np.array(pixels, dtype=np.uint8, copy=True)
    conv = {"rgb8": cv2.COLOR_RGB2BGR, "rgba8": cv2.COLOR_RGBA2BGR, "bgra8": cv2.COLOR_BGRA2BGR,
            "yuyv": cv2.COLOR_YUV2BGR_YUYV, "uyvy": cv2.COLOR_YUV2BGR_UYVY}.get(fmt)
    if conv is None:
        raise ValueError(f"colour format {fmt} is not supported; record colour as rgb8, bgr8 or yuyv")
    src = pixels if fmt not in ("yuyv", "uyvy") else np.asarray(pixels).reshape(pixels.shape[0], -1, 2)
    return cv2.cvtColor(np.asarray(src, dtype=np.uint8), conv)


def opencv_distortion(model: str, coeffs: Sequence[float],
                      field: tuple[float, float, float, float] = (-1.0, 1.0, -0.6, 0.6),
                      grid: int = 25) -> tuple[float, ...]:
    """RealSense distortion -> OpenCV (k1, k2, p1, p2, k3).

    "brown_conrady" and "modified_brown_conrady" already are OpenCV's model (distorts
    ideal points). "inverse_brown_conrady" (D400 colour cameras) applies the same
    polynomial the other way, distorted -> ideal (``rs2_deproject_pixel_to_point``), so
    OpenCV's coefficients are fitted to it: OpenCV's model is linear in its five
    coefficients, one least-squares solve over a grid of normalised image points spanning
    ``field`` = (x_min, x_max, y_min, y_max), the image's extent.
    """
    c = [float(v) for v in (list(coeffs) + [0.0] * 5)[:5]]
    if model in ("none", "") or not any(c):
        return (0.0,) * 5
    if model in ("brown_conrady", "modified_brown_conrady"):
        return tuple(c)
    if model != "inverse_brown_conrady":
        raise ValueError(f"RealSense distortion model {model} has no OpenCV equivalent")
    xd, yd = np.meshgrid(np.linspace(field[0], field[1], grid), np.linspace(field[2], field[3], grid))
    xd, yd = xd.ravel(), yd.ravel()
    r2 = xd * xd + yd * yd
    f = 1 + c[0] * r2 + c[1] * r2 ** 2 + c[4] * r2 ** 3
    xu = xd * f + 2 * c[2] * xd * yd + c[3] * (r2 + 2 * xd * xd)
    yu = yd * f + 2 * c[3] * xd * yd + c[2] * (r2 + 2 * yd * yd)
    ru = xu * xu + yu * yu
    # OpenCV: xd = xu (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 xu yu + p2 (r² + 2 xu²), same for y
    ax = np.stack([xu * ru, xu * ru ** 2, 2 * xu * yu, ru + 2 * xu * xu, xu * ru ** 3], axis=1)
    ay = np.stack([yu * ru, yu * ru ** 2, ru + 2 * yu * yu, 2 * xu * yu, yu * ru ** 3], axis=1)
    sol, *_ = np.linalg.lstsq(np.vstack([ax, ay]), np.concatenate([xd - xu, yd - yu]), rcond=None)
    return tuple(float(v) for v in sol)


def intrinsics_from_rs(fx: float, fy: float, ppx: float, ppy: float, model: str, coeffs: Sequence[float],
                       width: int, height: int) -> Intrinsics:
    """A colour stream's ``rs.intrinsics`` fields -> Intrinsics (distortion as OpenCV's, see above)."""
    field = (-ppx / fx, (width - ppx) / fx, -ppy / fy, (height - ppy) / fy)
    return Intrinsics(float(fx), float(fy), float(ppx), float(ppy), opencv_distortion(model, coeffs, field))


# --------------------------------------------------------------------------- the source
def _depth_gap_ms(frames: Any) -> float:
    """|depth time − colour time| of a frameset, ms; infinite without depth."""
    depth, colour = frames.get_depth_frame(), frames.get_color_frame()
    return abs(depth.get_timestamp() - colour.get_timestamp()) if depth else float("inf")


def _is_recording(arg: str) -> bool:
    return Path(arg).suffix.lower() in RECORDING_SUFFIXES or Path(arg).is_file()


class RealSenseSource(BaseSource):
    def __init__(self, arg: str | None = None, *, width: int = 1280, height: int = 720, fps: int = 30,
                 timeout_s: float = 3.0, frames: int | None = None, on_error: OnError | None = None) -> None:
        rs = import_rs()
        self.rs = rs
        self.recording = Path(arg) if arg and _is_recording(arg) else None
        label = self.recording.name if self.recording else (arg or "camera")
        super().__init__(f"realsense:{label}", frames=frames, on_error=on_error)
        self.timeout_s = float(timeout_s)
        self._pipe = rs.pipeline()
        self._started_pipe = False
        self._resumer: threading.Thread | None = None
        cfg = self._config(arg, width, height, fps)
        try:
            if self.recording is not None:
                self._not_real_time(cfg)
            profile = self._pipe.start(cfg)
        except RuntimeError as e:
            what = str(self.recording) if self.recording else f"RealSense camera {arg or ''}".strip()
            raise SourceError(f"{what}: cannot stream depth + colour ({str(e).splitlines()[0]})") from None
        self._started_pipe = True
        device = profile.get_device()
        self._playback = device.as_playback() if self.recording else None
        self.mm_per_unit, self.intrinsics = self._read_calibration(profile, device)
        self._align = rs.align(rs.stream.color)

    def _config(self, arg: str | None, width: int, height: int, fps: int) -> Any:
        rs = self.rs
        cfg = rs.config()
        if self.recording is not None:
            if not self.recording.is_file():
                raise SourceError(f"{self.recording}: RealSense recording not found")
            cfg.enable_device_from_file(str(self.recording), repeat_playback=False)
            return cfg
        serials = [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]
        if not serials:
            raise SourceError("no RealSense camera found: plug one in (USB 3 port), or pass a recorded .bag/.db3 file")
        if arg is not None:
            if arg not in serials:
                raise SourceError(f"no RealSense camera with serial {arg}; connected: {', '.join(serials)}")
            cfg.enable_device(arg)
        cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        cfg.enable_stream(rs.stream.color, width, height, rs.format.bgr8, fps)
        return cfg

    def _not_real_time(self, cfg: Any) -> None:
        """Prepare to play every recorded frame, as fast as we consume them.

        Switched on the device the pipeline is about to start (the config resolves it
        once and the pipeline reuses it), not after ``start``: playback begins with the
        first sensor that starts, so frames already pass — and the other stream's are
        dropped — while ``start`` is still starting the second. Paused until then
        (``_paired`` resumes); without it runs lost their first frames about 1 time in 20.
        """
        playback = cfg.resolve(self.rs.pipeline_wrapper(self._pipe)).get_device().as_playback()
        playback.set_real_time(False)
        playback.pause()

    def _resume_playback(self) -> None:
        """Un-pause the recording from a helper thread while this one starts taking frames.

        ``resume()`` waits for librealsense's reader thread, which can itself be waiting for
        its first frame to be taken: called here it blocked for librealsense's 10 s timeout
        in about 1 start in 5; from a thread, 0 in 160.
        """
        self._resumer = threading.Thread(target=self._playback.resume, name="realsense-resume", daemon=True)
        self._resumer.start()

    def _read_calibration(self, profile: Any, device: Any) -> tuple[float, Intrinsics]:
        rs = self.rs
        try:
            colour = profile.get_stream(rs.stream.color).as_video_stream_profile()
            profile.get_stream(rs.stream.depth)
        except RuntimeError:
            self.close()
            raise SourceError(f"{self.name}: needs both a depth and a colour stream") from None
        try:
            scale_m = float(device.first_depth_sensor().get_depth_scale())
        except RuntimeError:
            self.close()
            raise SourceError(f"{self.name}: no depth sensor with a depth scale") from None
        i = colour.get_intrinsics()
        try:
            intr = intrinsics_from_rs(i.fx, i.fy, i.ppx, i.ppy, str(i.model).split(".")[-1], i.coeffs,
                                      i.width, i.height)
        except ValueError as e:
            self.close()
            raise SourceError(f"{self.name}: {e}") from None
        # the device stores the scale as float32: 7 significant digits, so 0.0001 stays 0.0001
        self.colour_fps = float(colour.fps()) or 30.0
        return float(f"{scale_m:.7g}") * 1000.0, intr

    def _wait(self) -> Any | None:
        """The next frameset, or None when the recording is over or the camera went silent."""
        waited = 0.0
        while waited < self.timeout_s:
            try:
                ok, frames = self._pipe.try_wait_for_frames(POLL_MS)
            except RuntimeError as e:  # device unplugged mid-stream
                self.end_reason = f"camera stopped delivering frames ({str(e).splitlines()[0]})"
                return None
            if ok:
                return frames
            if self._playback is not None and self._playback.current_status() == self.rs.playback_status.stopped:
                self.end_reason = "end of recording"
                return None
            waited += POLL_MS / 1000.0
        self.end_reason = f"camera stopped delivering frames (nothing for {self.timeout_s:g} s)"
        return None

    def _paired(self) -> Iterator[Any]:
        """One frameset per colour image, holding the depth frame nearest to it in time.

        The pipeline's syncer pairs each new frame of either stream with the other's
        latest, so a colour image can come first with the previous depth and again with its
        own; it is held until a depth within half a colour frame period arrives, or passed
        on with the nearest depth seen when the next colour image shows up.
        """
        tolerance_ms = 500.0 / self.colour_fps
        pending, pending_no, done_no = None, None, None
        if self._playback is not None:
            self._resume_playback()
        while (fs := self._wait()) is not None:
            colour = fs.get_color_frame()
            number = colour.get_frame_number() if colour else None
            if number is None or number == done_no:
                continue
            if number != pending_no:
                if pending is not None:
                    yield pending
                pending, pending_no = fs, number
            elif _depth_gap_ms(fs) < _depth_gap_ms(pending):
                pending = fs
            if _depth_gap_ms(pending) <= tolerance_ms:
                yield pending
                pending, done_no = None, number
        if pending is not None:
            yield pending

    def _frames(self) -> Iterator[Frame]:
        clock = Clock()
        for index, frames in enumerate(self._paired()):
            aligned = self._align.process(frames)
            colour, depth = aligned.get_color_frame(), aligned.get_depth_frame()
            name = f"{colour.get_frame_number():06d}"
            try:
                fmt = str(colour.get_profile().format()).split(".")[-1]
                image = colour_to_bgr(np.asanyarray(colour.get_data()), fmt)
                depth_mm = depth_to_mm(np.asanyarray(depth.get_data()), self.mm_per_unit) if depth else None
                frame = Frame(name=name, image=image, depth_mm=depth_mm, intrinsics=self.intrinsics,
                              rects=Rectangles(), index=index, timestamp_s=clock.seconds(colour.get_timestamp() / 1000))
            except ValueError as e:  # unsupported pixel format, depth/colour size mismatch
                self.report(name, index, str(e))
                continue
            yield frame

    def _release(self) -> None:
        if self._resumer is not None:
            self._resumer.join(timeout=2.0)
        if self._started_pipe:
            self._started_pipe = False
            try:
                self._pipe.stop()
            except RuntimeError:
                pass  # already stopped by the device going away; nothing left to free
