"""Socket pose from the classified circle centres (thesis §4.6, Listing A.5).

Correspondences: circle centres → the eight PnP centres of ``model.CENTRES_MM``
(DC bores from the outer rim, else the concentric pin). The thesis's solver is
OpenCV's iterative (Levenberg–Marquardt) PnP started from a translation guessed from
the detector's box and the depth map, with zero rotation.
"""

from __future__ import annotations

import cv2
import numpy as np

from .frame import Intrinsics, Rectangles
from .geometry import R_from_rvec, robot_from_pose
from .model import CENTRE_SOURCES, CENTRES_MM
from .trace import EllipseFit, Pose


def correspondences(circles: dict[int, int], fits: list[EllipseFit]) -> tuple[list[int], np.ndarray, np.ndarray]:
    """(centre indices, (N, 2) image points, (N, 3) object points) from classified circles."""
    ids, uv = [], []
    for k, sources in enumerate(CENTRE_SOURCES):
        for cid in sources:
            if cid in circles:
                ids.append(k)
                uv.append(fits[circles[cid]].center)
                break
    return ids, np.asarray(uv, dtype=np.float64).reshape(-1, 2), CENTRES_MM[ids].reshape(-1, 3)


def initial_translation(rects: Rectangles, z_mm: float, intr: Intrinsics) -> np.ndarray:
    """The detector's estimate of the socket centre: the upper box centre back-projected at the mean depth.

    The upper box is centred on the J1772 part, whose centre is the socket origin's
    neighbourhood (circle 10 at y = -1.76 mm).
    """
    assert rects.upper is not None
    u, v = rects.upper.center
    return np.array([(u - intr.cx) / intr.fx * z_mm, (v - intr.cy) / intr.fy * z_mm, z_mm])


def solve_iterative(image_pts: np.ndarray, object_pts: np.ndarray, intr: Intrinsics,
                    t0: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """cv2.solvePnP(SOLVEPNP_ITERATIVE), from (0, t0) when a guess is given.

    None when it fails — including the cases OpenCV reports as success although nothing
    was solved: non-finite input, object points that do not span a plane (it then hands
    back the initial guess), or a socket behind the camera.
    """
    if not (np.all(np.isfinite(image_pts)) and np.all(np.isfinite(object_pts))) or len(image_pts) < 4:
        return None
    spread = object_pts - object_pts.mean(axis=0)
    if np.linalg.matrix_rank(spread, tol=1e-6) < 2:
        return None
    K, dist = intr.K, intr.dist_array
    obj, img = object_pts.reshape(-1, 1, 3).astype(np.float64), image_pts.reshape(-1, 1, 2).astype(np.float64)
    try:
        if t0 is None:
            ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        else:
            rvec, tvec = np.zeros((3, 1)), np.asarray(t0, dtype=np.float64).reshape(3, 1).copy()
            ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, rvec, tvec, True, flags=cv2.SOLVEPNP_ITERATIVE)
    except cv2.error:
        return None
    if not ok or not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))) or tvec[2, 0] <= 0:
        return None
    return rvec.ravel(), tvec.ravel()


def reprojection(object_pts: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, intr: Intrinsics) -> np.ndarray:
    pts, _ = cv2.projectPoints(object_pts.reshape(-1, 1, 3), rvec.reshape(3, 1), tvec.reshape(3, 1),
                               intr.K, intr.dist_array)
    return pts.reshape(-1, 2)


def make_pose(rvec: np.ndarray, tvec: np.ndarray, image_pts: np.ndarray, object_pts: np.ndarray,
              intr: Intrinsics, covariance: np.ndarray | None = None) -> tuple[Pose, np.ndarray]:
    """Pose with its robot-frame form and RMS reprojection error; also the reprojected points."""
    proj = reprojection(object_pts, rvec, tvec, intr)
    rms = float(np.sqrt(np.mean(np.sum((proj - image_pts) ** 2, axis=1)))) if len(proj) else 0.0
    R = R_from_rvec(rvec)
    return Pose(R=R, t_mm=np.asarray(tvec, dtype=np.float64), reprojection_px=rms,
                robot=robot_from_pose(R, tvec), covariance=covariance), proj
