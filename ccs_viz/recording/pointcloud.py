"""The depth around the socket as a coloured point cloud, for the 3-D view.

Back-projection with the left camera's pinhole (``X = (u - cx) z / fx``, ``Y = (v - cy) z / fy``,
``Z = z``; distortion ignored, as the ZED and RealSense deliver rectified depth), cropped to
the processed region plus a margin and to a depth band around the socket, then voxel
down-sampled. Output in the camera frame, **metres**.

open3d does the work (imported lazily); if it cannot be imported (e.g. a machine without
libusb) a numpy implementation of the same steps takes over after a one-time notice.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from ccs_pose.frame import Intrinsics, Rect, valid_depth
from ccs_pose.optional import preload_libusb

_OPEN3D: object | None = None
_OPEN3D_TRIED = False


@dataclass(frozen=True)
class CloudSettings:
    """How much of the depth the 3-D view shows."""

    margin: float = 0.25
    """Extra border around the crop, as a fraction of its larger side."""
    band_mm: float = 150.0
    """Keep points within this distance (along z) of the socket's depth."""
    voxel_m: float = 0.002
    """Voxel edge of the down-sampling, metres."""
    average: bool = True
    """Average the samples in each voxel (open3d's ``voxel_down_sample``); False: one pixel
    every ``voxel_m`` at the socket's depth, back-projected as it is (a picture of the same
    density, at a fraction of the CPU: no voxel grid to fill)."""


def load_open3d():
    """open3d, or None (with a single notice on stderr) when it cannot be imported."""
    global _OPEN3D, _OPEN3D_TRIED
    if not _OPEN3D_TRIED:
        _OPEN3D_TRIED = True
        preload_libusb()  # open3d's Linux wheels link libusb-1.0, which a fresh machine may lack
        try:
            import open3d

            _OPEN3D = open3d
        except (ImportError, OSError) as e:
            first = str(e).splitlines()[0] if str(e) else type(e).__name__
            print(f"ccs-viz: note: open3d unavailable ({first}); using numpy for the point cloud",
                  file=sys.stderr)
    return _OPEN3D


def region(crop: Rect, size: tuple[int, int], margin: float) -> Rect | None:
    """The crop grown by ``margin`` × its larger side, clipped to the (width, height) image."""
    if crop.is_inverted:
        return None
    pad = round(margin * max(crop.width, crop.height))
    w, h = size
    r = Rect(max(0, crop.x1 - pad), max(0, crop.y1 - pad), min(w, crop.x2 + pad), min(h, crop.y2 + pad))
    return None if r.is_inverted else r


def socket_cloud(depth_mm: np.ndarray, image_bgr: np.ndarray, intr: Intrinsics, crop: Rect,
                 z_ref_mm: float | None, settings: CloudSettings = CloudSettings()
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) float32 metres, camera frame, and their colours (N, 3) uint8 RGB.

    depth_mm: (H, W) float32, NaN/inf/<=0 invalid. crop: full-image pixels. z_ref_mm: the
    socket's depth; the median valid depth of the crop when None. Empty arrays when no
    valid depth remains.
    """
    h, w = depth_mm.shape
    r = region(crop, (w, h), settings.margin)
    if r is None:
        return _empty()
    if z_ref_mm is None or not np.isfinite(z_ref_mm):
        inner = depth_mm[max(crop.y1, 0):crop.y2, max(crop.x1, 0):crop.x2]
        good = inner[valid_depth(inner)]
        if good.size == 0:
            return _empty()
        z_ref_mm = float(np.median(good))
    # Pixels much finer than the voxel only cost time: keep every s-th row and column so that
    # one and a half to three samples still fall across each voxel (pixel footprint = z / f mm);
    # at 450 mm that is every second pixel: a quarter of the points, half the time to fill voxels.
    # The rows and columns are taken first, so the masks below see only the pixels kept.
    per_voxel = 1.0 if not settings.average else 2.0
    s = max(1, round(settings.voxel_m * 1000.0 / (per_voxel * z_ref_mm / intr.f_mean)))
    d = np.array(depth_mm[r.y1:r.y2:s, r.x1:r.x2:s], dtype=np.float32)
    valid = valid_depth(d)
    valid &= np.abs(d - z_ref_mm) <= settings.band_mm
    if not valid.any():
        return _empty()
    d[~valid] = 0.0
    rgb = np.ascontiguousarray(image_bgr[r.y1:r.y2:s, r.x1:r.x2:s, ::-1])
    fx, fy, cx, cy = intr.fx / s, intr.fy / s, (intr.cx - r.x1) / s, (intr.cy - r.y1) / s
    if not settings.average:
        return _cloud_grid(d, rgb, fx, fy, cx, cy)
    o3d = load_open3d()
    if o3d is not None:
        return _cloud_open3d(o3d, d, rgb, fx, fy, cx, cy, settings.voxel_m)
    return _cloud_numpy(d, rgb, fx, fy, cx, cy, settings.voxel_m)


def _empty() -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8)


def _cloud_grid(d: np.ndarray, rgb: np.ndarray, fx: float, fy: float, cx: float, cy: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Every valid sample (``d > 0``, mm) back-projected, metres, with its colour."""
    v, u = np.nonzero(d > 0)
    z = d[v, u] * np.float32(1e-3)
    pts = np.empty((len(z), 3), np.float32)
    pts[:, 0] = (u.astype(np.float32) - np.float32(cx)) * z / np.float32(fx)
    pts[:, 1] = (v.astype(np.float32) - np.float32(cy)) * z / np.float32(fy)
    pts[:, 2] = z
    return pts, rgb[v, u]


def _cloud_open3d(o3d, d: np.ndarray, rgb: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                  voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = d.shape
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(rgb), o3d.geometry.Image(d), depth_scale=1000.0, depth_trunc=1e6,
        convert_rgb_to_intensity=False)
    intr = o3d.camera.PinholeCameraIntrinsic(w, h, fx, fy, cx, cy)
    pcd = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, intr).voxel_down_sample(voxel_m)
    pts = np.asarray(pcd.points, dtype=np.float32)
    cols = np.clip(np.asarray(pcd.colors) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return pts, cols


def _cloud_numpy(d: np.ndarray, rgb: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                 voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The same back-projection and voxel averaging as open3d's, in numpy."""
    v, u = np.nonzero(d > 0)
    z = d[v, u].astype(np.float64) / 1000.0
    pts = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)
    cols = rgb[v, u].astype(np.float64)
    if not len(pts):
        return _empty()
    # open3d's grid: its origin half a voxel below the points' minimum
    keys = np.floor((pts - (pts.min(axis=0) - 0.5 * voxel_m)) / voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    n = len(counts)
    out_p = np.stack([np.bincount(inverse, pts[:, k], n) for k in range(3)], axis=1) / counts[:, None]
    out_c = np.stack([np.bincount(inverse, cols[:, k], n) for k in range(3)], axis=1) / counts[:, None]
    return out_p.astype(np.float32), np.clip(out_c + 0.5, 0, 255).astype(np.uint8)
