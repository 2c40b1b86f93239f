"""A frame from a camera that is not rectified, made into the pinhole frame the method assumes.

The robust method predicts each circle's ellipse from a plane map (``K [r1 r2 t]``), corrects
centres for perspective and samples the depth map at projected points: all pinhole geometry.
A frame whose intrinsics carry lens distortion (a webcam, a RealSense colour stream, an
uncalibrated wide lens) would have those predictions off by the distortion (tens of pixels
near the corners of a wide lens), so the robust method is run on the frame rectified: image
and depth warped to the pinhole camera with the same K (``cv2.initUndistortRectifyMap``,
the rotation the identity, so the pose is the camera's own), the boxes moved with them. The
trace's pixels are then moved back onto the frame as the camera gave it, so its centres and
overlays sit on the image a user sees. The ZED's and the simulator's frames are rectified
already and pass through untouched.
"""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np

from . import trace as T
from .frame import Frame, Intrinsics, Rect, Rectangles

PINHOLE = (0.0, 0.0, 0.0, 0.0, 0.0)


@functools.lru_cache(maxsize=4)
def _maps(intr: Intrinsics, w: int, h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rectifying maps of one camera at one size (a live camera's stay cached): fixed-point
    for the image (remapped in half the time of float maps), float for the depth's nearest."""
    mx, my = cv2.initUndistortRectifyMap(intr.K, intr.dist_array, None, intr.K, (w, h), cv2.CV_32FC1)
    fixed, frac = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    return fixed, frac, mx, my


def rectified(frame: Frame) -> Frame:
    """``frame`` as the pinhole camera with its K sees it (itself when it has no distortion)."""
    intr = frame.intrinsics
    if not intr.distorted:
        return frame
    h, w = frame.image.shape[:2]
    fixed, frac, mx, my = _maps(intr, w, h)
    image = cv2.remap(frame.image, fixed, frac, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    depth = None if frame.depth_mm is None else cv2.remap(
        frame.depth_mm, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    rects = Rectangles(upper=_box(frame.rects.upper, intr, w, h), lower=_box(frame.rects.lower, intr, w, h))
    return dataclasses.replace(frame, image=image, depth_mm=depth, rects=rects,
                               intrinsics=dataclasses.replace(intr, dist=PINHOLE))


def undistort_points(uv: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(N, 2) pixels of the distorted image → the rectified image's pixels."""
    pts = np.asarray(uv, np.float64).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-8)
    return cv2.undistortImagePoints(pts, intr.K, intr.dist_array, None, crit).reshape(-1, 2)


def distort_points(uv: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(N, 2) pixels of the rectified image → where the camera's lens puts them."""
    pts = np.asarray(uv, np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return pts
    xn = np.c_[(pts[:, 0] - intr.cx) / intr.fx, (pts[:, 1] - intr.cy) / intr.fy, np.ones(len(pts))]
    out, _ = cv2.projectPoints(xn.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), intr.K, intr.dist_array)
    return out.reshape(-1, 2)


def _box(r: Rect | None, intr: Intrinsics, w: int, h: int) -> Rect | None:
    """A box → the box around its outline in the rectified image (integers, as a detector's)."""
    if r is None:
        return None
    s = np.linspace(0.0, 1.0, 9)
    x0, y0, x1, y1 = r.as_list()
    outline = np.concatenate([np.c_[x0 + (x1 - x0) * s, np.full(9, y0)], np.c_[x0 + (x1 - x0) * s, np.full(9, y1)],
                              np.c_[np.full(9, x0), y0 + (y1 - y0) * s], np.c_[np.full(9, x1), y0 + (y1 - y0) * s]])
    u = undistort_points(outline, intr)
    return Rect(int(np.floor(u[:, 0].min())), int(np.floor(u[:, 1].min())),
                int(np.ceil(u[:, 0].max())), int(np.ceil(u[:, 1].max())))


def on_the_camera_image(tr: T.Trace, intr: Intrinsics) -> T.Trace:
    """The trace of the rectified frame, its points (centres, PnP's image points, the reprojection,
    the contours) moved back onto the distorted image. Conics, axes and crops stay the rectified
    image's (the shape of a distorted circle is no conic)."""
    tr.fits = [f if f.center is None else
               dataclasses.replace(f, center=tuple(float(x) for x in distort_points(np.array([f.center]), intr)[0]))
               for f in tr.fits]
    if len(tr.image_points):
        tr.image_points = distort_points(tr.image_points, intr)
    if len(tr.reprojected):
        tr.reprojected = distort_points(tr.reprojected, intr)
    tr.contours = [np.round(distort_points(c.reshape(-1, 2), intr)).astype(c.dtype).reshape(c.shape)
                   if len(c) else c for c in tr.contours]
    tr.notes["rectified"] = True
    return tr
