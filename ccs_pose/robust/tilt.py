"""Poses to predict from before PnP has one, their tilt from the depth map's face plane.

The boxes, or two or three centres, show where the socket is, how large and how rolled, but
not how it is tilted; the face plane in the depth map shows that.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..frame import Frame, Rectangles
from ..geometry import R_from_rvec
from ..match import plane_map
from ..model import CENTRES_MM, CIRCLES, centre_index_of
from ..params import Params
from ..plane import RING_FACE_MM, aim_face_plane, align_normal, tangent_basis
from .predict import circle_z
from .solve import select_centres

TILT_SETTLED_DEG = 3.0
"""The face plane is sampled again from the tilted pose while the tilt still moves more than this."""


def tilted_box_pose(frame: Frame, M: np.ndarray, roll_to_boxes: bool = True,
                    flange: bool = True, fits: int = 3) -> tuple[np.ndarray, np.ndarray] | None:
    """The boxes' similarity as a pose, tilted to the depth map's face plane.

    The boxes give where the socket is, how large and how rolled, but they cannot show a tilt;
    seen 15° off in two axes, a frontal guess puts the J1772 circles 3–5 px off, too far for
    their edges. The face plane, sampled where the frontal guess puts the face, gives the tilt;
    ``fits`` times, sampled again where the tilt puts the face while it still moves more than
    ``TILT_SETTLED_DEG``, and beyond them (up to three) while the move took the ring's top off its
    samples (``ring_top_missed``; ``Params.tilt_fits``). None when the plane cannot be fitted.
    """
    intr = frame.intrinsics
    s = float(np.hypot(M[0, 0], M[1, 0]))  # px per mm
    roll = math.atan2(M[1, 0], M[0, 0])
    z = intr.f_mean / max(s, 1e-9)
    u0 = M[:2, 2]  # the socket frame's origin in the image
    ray = np.array([(u0[0] - intr.cx) / intr.fx, (u0[1] - intr.cy) / intr.fy, 1.0])
    R, t = np.array([[math.cos(roll), -math.sin(roll), 0.0], [math.sin(roll), math.cos(roll), 0.0],
                     [0.0, 0.0, 1.0]]), ray * z
    for k in range(3):  # a steep face seen as frontal puts samples in the bores: sample again where it is
        rv, _ = cv2.Rodrigues(R)
        plane = aim_face_plane(frame.depth_mm, intr, rv.ravel(), t, flange=flange)
        if plane is None or plane[0] @ ray <= 1e-3 or not math.isfinite(plane[1]):
            return None
        normal, offset = plane
        tilt = math.degrees(math.acos(min(max(float(R[:, 2] @ normal), -1.0), 1.0)))
        R, t = align_normal(R, normal), ray * (offset / float(normal @ ray))
        if tilt < TILT_SETTLED_DEG or (k + 1 >= fits and not ring_top_missed(tilt, float(t[2]))):
            break
    if roll_to_boxes and frame.rects.lower is not None:
        R = _roll_to_boxes(R, t, intr.K, frame.rects)
    return R, t


def ring_top_missed(tilt_deg: float, z_mm: float) -> bool:
    """Whether the face's samples on the J1772 ring's top, placed by a pose whose tilt is ``tilt_deg``
    off at ``z_mm``, miss the top: where the tilt turns the ring, its samples move by the
    foreshortening of its radius and by the perspective of its depth change, r (1 − cos θ) +
    r² sin θ / z, and beyond half the top's width no sample along the tilt's axis is on it."""
    r = 0.5 * (RING_FACE_MM[0] + RING_FACE_MM[1])
    th = math.radians(tilt_deg)
    return r * (1.0 - math.cos(th)) + r * r * math.sin(th) / max(z_mm, 1.0) > 0.5 * (RING_FACE_MM[1] - RING_FACE_MM[0])


def plane_pose(frame: Frame, p: Params, centres: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """A pose from two or more distinct circle centres and the depth map's face plane, for when PnP has too few.

    Centres alone give position, scale and roll in the image but no tilt, so the circles
    far from them (the DC bores seen from the J1772 part, 40 mm away, or the other way
    round) are predicted several pixels off on a steep face and their edges are missed.
    The face plane gives the tilt; each centre's ray meets the plane (a pin's at its depth
    below it), and the points' layout in the plane gives the roll and the position; a centre
    that does not fit that layout (``Params.plane_pose_tol_mm``) is left out.
    centres: measured image centres by circle id, at least two distinct centres. None when
    there is no depth, no plane, or no two centres that agree.
    """
    if frame.depth_mm is None:
        return None
    ks, cids = select_centres(centres)
    if len(cids) < 2:
        return None
    ks = np.asarray(ks)
    look = tilted_box_pose(frame, plane_map({c: centres[c] for c in cids}), roll_to_boxes=False,
                           flange=bool(p.depth_plane_flange))
    if look is None:
        return None
    R0, t0 = look
    n = R0[:, 2]
    Kinv = np.linalg.inv(frame.intrinsics.K)
    X = []
    for cid in cids:  # where each circle's centre line meets the face plane z = 0
        ray = Kinv @ np.array([*centres[cid], 1.0])
        dz = circle_z(cid, p)
        X.append(ray * ((n @ t0 + dz) / float(n @ ray)) - dz * n)
    X = np.array(X)
    m = CENTRES_MM[ks][:, :2]
    e1, e2 = tangent_basis(n).T  # any in-plane axes will do: the roll is found against them
    q_all = np.column_stack([X @ e1, X @ e2])
    keep = np.ones(len(X), bool)
    while True:
        # the depth gives the scale, so the points must lie as the model's do, to a couple of
        # millimetres: a centre taken from a neighbour's edge often does not, and is dropped
        # while two remain (two that disagree give no pose)
        q, mk = q_all[keep] - q_all[keep].mean(0), m[keep] - m[keep].mean(0)
        th = math.atan2(float(np.sum(mk[:, 0] * q[:, 1] - mk[:, 1] * q[:, 0])), float(np.sum(mk * q)))
        c, s = math.cos(th), math.sin(th)
        res = np.full(len(X), np.inf)
        res[keep] = np.hypot(c * mk[:, 0] - s * mk[:, 1] - q[:, 0], s * mk[:, 0] + c * mk[:, 1] - q[:, 1])
        worst = int(np.argmax(np.where(keep, res, -1.0)))
        if res[worst] <= p.plane_pose_tol_mm:
            break
        if keep.sum() <= 2:
            return None
        keep[worst] = False
    if not keep.all():  # the plane was sampled where the dropped centre helped to put the face
        kept = {int(k) for k, ok in zip(ks, keep) if ok}  # PnP centres (a bore and its pin are one)
        return plane_pose(frame, p, {c: v for c, v in centres.items() if centre_index_of(c) in kept})
    R = np.column_stack([c * e1 + s * e2, -s * e1 + c * e2, n])
    return R, X[keep].mean(0) - R @ np.array([*m[keep].mean(0), 0.0])


def _roll_to_boxes(R: np.ndarray, t: np.ndarray, K: np.ndarray, rects: Rectangles) -> np.ndarray:
    """Turn R about the face normal until the shroud → DC line projects along the boxes' centres.

    The boxes' similarity takes its roll from that line in the image; on a face tilted 15°
    in two axes, perspective turns the line by several degrees, so the roll is matched in
    the tilted plane instead (twice: the projection is not linear in the angle).
    """
    want = np.subtract(rects.lower.center, rects.upper.center)  # type: ignore[union-attr]
    ends = np.array([[0.0, CIRCLES[10].center_mm[1], 0.0], [0.0, CIRCLES[1].center_mm[1], 0.0]])

    def miss(Rr: np.ndarray) -> float:  # image angle from the projected line to the boxes' line
        uv = (K @ (ends @ Rr.T + t).T).T
        have = uv[1, :2] / uv[1, 2] - uv[0, :2] / uv[0, 2]
        return math.remainder(math.atan2(want[1], want[0]) - math.atan2(have[1], have[0]), math.tau)

    n = R[:, 2]
    a = miss(R)
    for _ in range(2):  # turned by the miss either way, the one that misses less (the first on a tie)
        turned = [R_from_rvec(s * a * n) @ R for s in (1.0, -1.0)]
        misses = [miss(Rr) for Rr in turned]
        j = 1 if abs(misses[1]) < abs(misses[0]) else 0
        R, a = turned[j], misses[j]  # the kept turn's miss is the next round's
    return R
