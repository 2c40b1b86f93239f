"""How deep below the face the rims' measured edges lie, estimated per frame from the depth map.

PnP on the circles' centres fixes the pose of the plane the *measured* edges lie in, not of
the face: a rim's strongest gradient sits wherever its chamfer, the wall seen inside it and
the light put it (on our renderer from 0.5 mm with a sharp edge to 1.1 mm with a 2 mm
chamfer; 1.6 mm less on an independent one). Moving every rim point by the same depth ``d``
along the socket's axis moves the solved pose by ``d`` along that axis and changes nothing
in the image, so the circles alone cannot tell ``d``: the error is all along the optical
axis. The depth map can. Where the face is flat and clear of every bore (the J1772 ring's
top, the DC boss round its bores: ``model.FACE_CLEAR_POINTS_MM``), it measures the face's
distance directly; the median of measured minus predicted depth there is ``−d``, and the
pose is moved by it along the socket's axis.

The depth map's own noise averages over the face's few hundred samples; its own bias (a
stereo camera's calibration) passes into the distance unchanged, as it does in the face
plane's fusion. Without depth the rims stay at ``Params.rim_depth_mm``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .frame import Intrinsics, valid_depth
from .model import FACE_CLEAR_POINTS_MM

MIN_SAMPLES = 30
MAX_EDGE_DEPTH_MM = 4.0
"""An edge deeper (or higher) than this is no rim's: twice the deepest chamfer in the socket
model's range. Beyond it the depth map and the circles disagree about the distance itself
(a biased or misregistered depth map, wrong circles), which the trust check reports; the
pose is then left where the circles put it."""
"""Fewer valid face samples than this give no estimate (the face mostly out of view or hidden)."""


@dataclass(frozen=True)
class RimDepth:
    """The edge depth found on one frame: ``mm`` below the rims' assumed depth, from ``samples``."""

    mm: float
    samples: int
    spread_mm: float
    """1.4826 × the median absolute deviation of the samples (the depth noise on the face)."""

    @property
    def sigma_mm(self) -> float:
        return self.spread_mm / max(np.sqrt(self.samples / 8.0), 1.0)


def face_offset(depth: np.ndarray, intr: Intrinsics, R: np.ndarray, t: np.ndarray) -> RimDepth | None:
    """Median (measured − predicted) depth on the clear face, as a ``RimDepth`` of its negative."""
    X = FACE_CLEAR_POINTS_MM @ R.T + t
    if intr.distorted:
        rvec, _ = cv2.Rodrigues(R)
        uv, _ = cv2.projectPoints(FACE_CLEAR_POINTS_MM.reshape(-1, 1, 3), rvec, t.reshape(3, 1), intr.K,
                                  intr.dist_array)
        u, v = uv[:, 0, 0], uv[:, 0, 1]
    else:
        u, v = X[:, 0] / X[:, 2] * intr.fx + intr.cx, X[:, 1] / X[:, 2] * intr.fy + intr.cy
    u, v = np.round(u).astype(int), np.round(v).astype(int)
    h, w = depth.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h) & (X[:, 2] > 0)
    z = depth[v[inside], u[inside]]
    ok = valid_depth(z)
    d = z[ok] - X[inside, 2][ok]
    if len(d) < MIN_SAMPLES:
        return None
    med = float(np.median(d))
    return RimDepth(mm=-med, samples=int(len(d)), spread_mm=float(1.4826 * np.median(np.abs(d - med))))


def shift_to_face(R: np.ndarray, t: np.ndarray, rim: RimDepth) -> np.ndarray:
    """The translation once the rims are ``rim.mm`` deeper than assumed: the face moves towards
    the camera along the socket's axis until its predicted depth meets the measured one."""
    axis = R[:, 2]
    return t - axis * (rim.mm / max(float(axis[2]), 0.3))


def correct_distance(notes: dict, object_points: np.ndarray | None, depth: np.ndarray, intr: Intrinsics,
                     R: np.ndarray, t: np.ndarray, rim_rows: np.ndarray | None = None) -> np.ndarray:
    """The pose's translation with the rims' edge depth found on this frame's depth map.

    Records the estimate in ``notes["rim_depth"]`` (or why there is none) and deepens the
    rims' object points by it (``rim_rows`` marks them; not the pins'), so the reprojection
    reported stays the one of the pose. Returns ``t`` unchanged when there is no estimate.
    """
    rim = face_offset(depth, intr, R, np.asarray(t, np.float64).reshape(3))
    if rim is None:
        notes["rim_depth"] = f"fewer than {MIN_SAMPLES} valid depth samples on the clear face"
        return t
    notes["rim_depth"] = {"mm": round(rim.mm, 3), "samples": rim.samples, "spread_mm": round(rim.spread_mm, 3),
                          "sigma_mm": round(rim.sigma_mm, 3), "used": abs(rim.mm) <= MAX_EDGE_DEPTH_MM}
    if abs(rim.mm) > MAX_EDGE_DEPTH_MM:
        return t
    if object_points is not None and len(object_points):
        rows = np.ones(len(object_points), bool) if rim_rows is None else rim_rows
        object_points[rows, 2] += rim.mm
    return shift_to_face(R, np.asarray(t, np.float64).reshape(3), rim).reshape(np.shape(t))
