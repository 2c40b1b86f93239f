"""What a camera that is not a rectified ZED does to the picture: lens distortion and H.264.

* ``distort_image``: the renderer draws an exact pinhole picture; a lens with OpenCV's
  (k1, k2, p1, p2, k3) model shows at each pixel what the pinhole shows at that pixel's
  undistorted position. Warping the finished pinhole picture (and its depth map) is that,
  exactly up to the resampling, and keeps the rasteriser's per-pixel planes pinhole.
* ``h264_round_trip``: a robot's video link (the ZED's SDK streaming, a ROS image transport)
  sends libx264, yuv420p, at a low rate: block artefacts, halved chroma, and the P-frames'
  motion-compensated smear. A few slightly shifted copies are encoded as one short GOP and
  the last one decoded is kept, so the frame is a P-frame, as nearly every frame of a stream is.
"""

from __future__ import annotations

import functools
from fractions import Fraction

import cv2
import numpy as np

from ..optional import optional_import

AV_HINT = "the video family needs PyAV: pip install 'ccs-viz[video]' (or: pip install av)"


class VideoError(ValueError):
    """PyAV is missing or cannot encode; the message is one line."""


def require_av() -> None:
    """Fail before anything is rendered when the video family cannot be (PyAV missing)."""
    optional_import("av", AV_HINT, VideoError)


# ----------------------------------------------------------------------------- distortion
@functools.lru_cache(maxsize=8)
def _undistort_maps(K: tuple[float, ...], dist: tuple[float, ...], w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """For every distorted pixel, the pinhole pixel it shows (float32 maps for ``cv2.remap``)."""
    fx, _, cx, _, fy, cy = K[:6]
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    xd, yd = (u - cx) / fx, (v - cy) / fy
    k1, k2, p1, p2, k3 = (tuple(dist) + (0.0,) * 5)[:5]
    r = np.linspace(0.0, 3.0, 30001)
    rd = r * (1.0 + r * r * (k1 + r * r * (k2 + r * r * k3)))
    rising = np.concatenate([[True], np.diff(rd) > 0]).cumprod().astype(bool)  # up to the fold, if any
    r, rd = r[rising], rd[rising]
    x, y = xd.copy(), yd.copy()
    with np.errstate(invalid="ignore", over="ignore"):  # beyond a fold: inf, then NaN, then black
        x, y = _invert(x, y, xd, yd, r, rd, p1, p2)
    return _checked(x, y, xd, yd, (k1, k2, p1, p2, k3), fx, fy, cx, cy)


def _invert(x: np.ndarray, y: np.ndarray, xd: np.ndarray, yd: np.ndarray, r: np.ndarray, rd: np.ndarray,
            p1: float, p2: float) -> tuple[np.ndarray, np.ndarray]:
    for _ in range(6):  # radial: inverted from the table; tangential: a small fixed point on top
        r2 = x * x + y * y
        tx, ty = xd - (2 * p1 * x * y + p2 * (r2 + 2 * x * x)), yd - (p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
        rt = np.hypot(tx, ty)
        scale = np.interp(rt, rd, r, right=np.inf) / np.maximum(rt, 1e-12)
        scale[rt < 1e-12] = 1.0
        x, y = tx * scale, ty * scale
    return x, y


def _checked(x: np.ndarray, y: np.ndarray, xd: np.ndarray, yd: np.ndarray, dist: tuple[float, ...],
             fx: float, fy: float, cx: float, cy: float) -> tuple[np.ndarray, np.ndarray]:
    """The pinhole pixels, those that do not distort back onto their pixel (a fold) sent off the image."""
    k1, k2, p1, p2, k3 = dist
    with np.errstate(invalid="ignore", over="ignore"):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        miss = np.hypot(x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd,
                        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - yd) * fx
    bad = ~(miss <= 0.01)
    x[bad] = y[bad] = -1e4  # no ray shows there (beyond the model's fold): black
    und = np.stack([x * fx + cx, y * fy + cy], axis=-1)
    return und[..., 0].astype(np.float32), und[..., 1].astype(np.float32)


def distort_image(image: np.ndarray, K: np.ndarray, dist: tuple[float, ...], nearest: bool = False) -> np.ndarray:
    """The pinhole picture (or depth map, ``nearest``) as the lens with ``dist`` shows it."""
    h, w = image.shape[:2]
    mx, my = _undistort_maps(tuple(float(x) for x in np.ravel(K)), tuple(float(d) for d in dist), w, h)
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    border = np.nan if image.dtype.kind == "f" else 0
    return cv2.remap(image, mx, my, interp, borderMode=cv2.BORDER_CONSTANT, borderValue=border)


def distort_points(uv: np.ndarray, K: np.ndarray, dist: tuple[float, ...]) -> np.ndarray:
    """(N, 2) pinhole pixels → where the distorting lens puts them."""
    pts = np.asarray(uv, np.float64).reshape(-1, 2)
    Kinv = np.linalg.inv(K)
    xn = np.c_[pts, np.ones(len(pts))] @ Kinv.T
    out, _ = cv2.projectPoints(xn.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.asarray(dist, np.float64))
    return out.reshape(-1, 2)


def distort_box(box: np.ndarray, K: np.ndarray, dist: tuple[float, ...]) -> np.ndarray:
    """A box (x0, y0, x1, y1) → the box around its outline as the lens shows it."""
    x0, y0, x1, y1 = (float(b) for b in box)
    s = np.linspace(0.0, 1.0, 9)
    outline = np.concatenate([np.c_[x0 + (x1 - x0) * s, np.full(9, y0)], np.c_[x0 + (x1 - x0) * s, np.full(9, y1)],
                              np.c_[np.full(9, x0), y0 + (y1 - y0) * s], np.c_[np.full(9, x1), y0 + (y1 - y0) * s]])
    d = distort_points(outline, K, dist)
    return np.array([d[:, 0].min(), d[:, 1].min(), d[:, 0].max(), d[:, 1].max()])


# ----------------------------------------------------------------------------- H.264
def h264_round_trip(image: np.ndarray, crf: int, shift_px: tuple[float, float], copies: int = 4) -> np.ndarray:
    """``image`` (BGR, even size) through libx264 (yuv420p, ``crf``) as the last frame of a
    ``copies``-frame GOP whose earlier frames are the image shifted by k·``shift_px``; decoded back.

    Single-threaded with a fixed preset, so the same input gives the same bytes.
    """
    av = optional_import("av", AV_HINT, VideoError)
    h, w = image.shape[:2]
    if h % 2 or w % 2:
        raise VideoError(f"yuv420p needs an even image size, got {w}x{h}")
    enc = av.CodecContext.create("libx264", "w")
    enc.width, enc.height, enc.pix_fmt = w, h, "yuv420p"
    enc.time_base = Fraction(1, 30)
    enc.thread_count = 1
    enc.options = {"crf": str(int(crf)), "preset": "veryfast", "tune": "zerolatency",
                   "x264-params": f"keyint={copies}:min-keyint={copies}:scenecut=0:threads=1:bframes=0"}
    packets = []
    for k in range(copies - 1, -1, -1):  # the shifted copies first, the image itself last
        M = np.float32([[1, 0, k * shift_px[0]], [0, 1, k * shift_px[1]]])
        src = image if k == 0 else cv2.warpAffine(image, M, (w, h), borderMode=cv2.BORDER_REFLECT)
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(src), format="bgr24").reformat(format="yuv420p")
        frame.pts = copies - 1 - k
        packets += enc.encode(frame)
    packets += enc.encode(None)
    dec = av.CodecContext.create("h264", "r")
    dec.thread_count = 1
    last = None
    for pkt in packets:
        for f in dec.decode(pkt):
            last = f
    for f in dec.decode(None):
        last = f
    if last is None:
        raise VideoError("libx264 gave no frame back")
    return np.ascontiguousarray(last.to_ndarray(format="bgr24"))

