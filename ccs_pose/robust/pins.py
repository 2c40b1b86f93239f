"""On a dark crop, the pins found as the bright blobs they are, near where a guess puts them.

In the dark the black face, its bores and the rims' chamfers sink into the sensor's noise,
but the metal pins still reflect the light: the DC pins (3, 4) and the pins standing in
sleeves 5–9 are the few bright blobs of the crop, each a few pixels across (the eye sees
them at once; a rim's edge, a gray step of a fraction of the noise, it does not). An edge
measurement needs the rim; a blob needs only its pixels summed, which a smoothing at the
blob's own size does: its peak stands several noise σ clear where no single pixel does.

So each pin is looked for as the strongest peak of a difference of Gaussians (the blob's
size minus its surroundings) within its hole around the predicted position; the peak
must stand clear of the same filter's noise σ by the gate its window sets (``gate``: a
false-alarm rate over the window's cells, as ``faint`` gates its rims), and lie inside
the window, not on its border (a neighbour's flank). The centre is the peak, to a fraction
of a pixel by a parabola each way. A sleeve's pin stands concentric in its hole (its tip
a little below the face), so its blob's centre is that circle's centre; a DC pin's is
its tip's (circle 3, 4 at ``pin_depth_mm``). A pin's blob only places the pattern: the
dark crop's trust rules (``darkness.dark_reasons``) still decide what its pose is worth.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from statistics import NormalDist

import cv2
import numpy as np

from .. import trace as T
from ..frame import Intrinsics
from ..geometry import R_from_rvec, to_pixels
from ..match import distinct_centres, plane_map
from ..model import CIRCLES, LARGE_RADIUS_MM
from ..stages import timed
from . import measure, predict
from . import sigma as centre_sigma
from .predict import Predictions
from .solve import Solution, again
from .state import Look
from .tilt import plane_pose

PIN_IDS = (5, 6, 7, 8, 9)
"""The circles a pin marks: the sleeves their pins stand in (a DC pin's lit ring around its dark
cap is no blob: its edges are measured as they are)."""
BLOB_RADIUS_MM = 1.2
"""The pins' blob size the filter is matched to (the sleeve pins are 0.8–1.4 mm in radius, a
DC pin's lit ring about 2–3 mm): one scale for all, as the filter's response is broad."""
SURROUND = 2.5
"""The surround Gaussian's σ, in units of the blob's."""
WINDOW = 0.9
"""Search radius as a fraction of the predicted circle's minor semi-axis: a sleeve's pin anywhere
in its hole but not in the next one."""
WINDOW_MIN_PX = 2.5
"""The least search radius: a box's jitter, and the parallax of a pin's depth on a tilted face."""
FEW_CENTRES = 6
"""A crop not dim but whose edges gave fewer centres than this has its pins looked for too."""
SOURCE = "pin"
"""``EllipseFit.source`` of a circle placed by its pin's blob."""


def look_for(look: Look, pred: Predictions | Callable[[], Predictions], with_pose: bool = False) -> bool:
    """Add, for each pin circle not yet found, its pin's blob near the prediction; True if any
    was added. Does nothing unless the crop is dark and ``Params.dark_pins`` is on. pred: the
    prediction, or what makes it (then made only when the pins are looked for: most crops are lit)."""
    if not _applies(look, with_pose):
        return False
    if callable(pred):
        pred = pred()
    tr = look.tr
    with timed(tr, "pins"):
        missing = [c for c in PIN_IDS if c in pred and c not in tr.circles]
        added = _search(look, pred, missing)
        still = [c for c in PIN_IDS if c in pred and c not in tr.circles]
        if added and still and distinct_centres(list(tr.circles)) >= 3:
            # what was found places the rest better than the first guess did
            H = plane_map(look.centres(list(tr.circles)))
            if H is not None:
                added |= _search(look, predict.from_map(H), still)
    return added


def with_face_plane(look: Look) -> bool:
    """Too few centres for PnP, some of them pins' blobs: those centres and the depth map's face plane
    make a pose (``tilt.plane_pose``; without a plane, three or more centres' affine map), every circle
    still missing is measured again from it and the pins still missing are looked for where it puts
    them; True if any was added (``Params.dark_pins_plane_pose``).

    The look before PnP predicts from the boxes, whose corners jitter by pixels, and on a far dark
    crop the blobs found there may be only the three of sleeves 7–9 (a straight row PnP cannot
    use with nothing else). The edges' own first look does this with the edges it found
    (``measure.first_look``), before the blobs are looked for; this does it with the blobs: the face
    plane gives the tilt, the blobs the position and the roll, and the rest then lies where that
    pose says to a pixel or two, not where the boxes guessed."""
    tr, p = look.tr, look.p
    if not p.dark_pins_plane_pose or not _applies(look):
        return False
    seen = [c for c, i in tr.circles.items() if tr.fits[i].source in ("edges", SOURCE)]
    if not any(tr.fits[tr.circles[c]].source == SOURCE for c in seen) or \
            not 2 <= distinct_centres(seen) < p.min_points:
        return False
    with timed(tr, "tilt"):
        pose = plane_pose(look.frame, p, look.centres(seen))
    with timed(tr, "predict"):
        if pose is not None:
            pred = predict.at_depth(*pose, look.frame.intrinsics.K, p)
        elif distinct_centres(seen) >= 3:  # no face plane (in the dark the depth map has holes): their affine map
            pred = predict.from_map(plane_map(look.centres(seen)))
        else:
            return False
    added = measure.remeasure(look, pred, [c for c in predict.MODEL if c not in seen],
                              min_contrast=p.edge_min_contrast_last_look)
    return look_for(look, pred, with_pose=True) | added


def after_pose(look: Look, sol: Solution) -> Solution:
    """With PnP's pose: the pins still missing looked for where it puts them, each sleeve's blob
    moved from its pin's tip to its rim by the pose's parallax, and the pose solved again."""
    if not _applies(look, with_pose=True):
        return sol
    K, p = look.frame.intrinsics.K, look.p
    changed = look_for(look, predict.at_depth(R_from_rvec(sol[0]), sol[1], K, p), with_pose=True)
    changed |= _tips_to_rims(look, sol)
    return again(look, sol) if changed else sol


def _tips_to_rims(look: Look, sol: Solution) -> bool:
    """Each sleeve's centre where the pose images its rim. What a blob shows of a sleeve is its
    pin's tip, and so does its edge on a dark crop (the edge of the pin's smoothed glow): its image
    is moved by the offset the pose gives from the tip (``sleeve_pin_depth_mm``) to the rim
    (``rim_depth_mm``). The tip's image is kept (``Look.pin_tips``) so that moving twice does
    not move further."""
    tr, p = look.tr, look.p
    seen_as = (SOURCE, "edges") if look.scene.darkness is not None and look.scene.darkness.dark else (SOURCE,)
    ids = [c for c in PIN_IDS if c in tr.circles and tr.fits[tr.circles[c]].source in seen_as]
    if not ids:
        return False
    xy = np.array([CIRCLES[c].center_mm for c in ids], float)
    rims, tips = (project(xy, z, sol, look.frame.intrinsics) for z in (p.rim_depth_mm, p.sleeve_pin_depth_mm))
    for c, rim, tip in zip(ids, rims, tips):
        i = tr.circles[c]
        seen = look.pin_tips.get(c)
        u, v = seen[0] if seen is not None and seen[1] is tr.fits[i] else tr.fits[i].center
        tr.fits[i] = replace(tr.fits[i], center=(float(u + rim[0] - tip[0]), float(v + rim[1] - tip[1])))
        look.pin_tips[c] = ((u, v), tr.fits[i])
    return True


def project(xy: np.ndarray, z: float, sol: Solution, intr: Intrinsics) -> np.ndarray:
    """The pixels (N, 2) of socket-plane points ``xy`` at depth ``z`` below the face, at the pose ``sol``."""
    u, v, _ = to_pixels(np.column_stack([xy, np.full(len(xy), z)]).T, sol[0], sol[1], intr)
    return np.column_stack([u, v])


def guess(look: Look, H: np.ndarray, look_from: tuple | None, from_boxes: bool = False) -> Predictions:
    """Where the first look predicted the circles: from ``look_from`` or the tracked pose at
    depth (the pins at their tips), else through the plane map H. A look from the boxes
    (``from_boxes``) takes no tracked pose (``Params.prior_own_look``): the tracked pose had a
    look of its own, and failed."""
    own = from_boxes and bool(look.p.prior_own_look)
    if look_from is None and look.prior is not None and not own:
        look_from = (look.prior.R, look.prior.t_mm)
    if look_from is None:
        return predict.from_map(H)
    return predict.at_depth(np.asarray(look_from[0]), np.asarray(look_from[1]), look.frame.intrinsics.K, look.p)


def _applies(look: Look, with_pose: bool = False) -> bool:
    """Whether the pins are looked for as blobs: on a crop dim enough (``dark_pin_max_cnr``) or
    dark once its camera's smoothing is seen through (``darkness``), or on
    any crop whose edges gave too few centres for PnP, or, once PnP has a pose to predict from,
    fewer than six (black plastic behind soft edges, a camera's denoising)."""
    d = look.scene.darkness
    if not look.p.dark_pins or d is None:
        return False
    return d.cnr < look.p.dark_pin_max_cnr or d.smoothed or \
        distinct_centres(list(look.tr.circles)) < (FEW_CENTRES if with_pose else look.p.min_points)


def used(look: Look) -> bool:
    """Whether a centre PnP used was placed by a pin's blob (its pose is then held to the dark
    crop's rules, ``darkness.dark_reasons``)."""
    tr = look.tr
    return any(c in tr.circles and tr.fits[tr.circles[c]].source == SOURCE for c in PIN_IDS)


def _search(look: Look, pred: Predictions, ids: list[int]) -> bool:
    if not ids:
        return False
    tr = look.tr
    assert tr.crop is not None
    dog, sigma = blob_image(look)
    x0, y0 = int(tr.crop.x1), int(tr.crop.y1)
    h, w = dog.shape
    added = False
    for cid in ids:
        c, (_, minor), angle = pred[cid].ellipse
        reach = max(WINDOW_MIN_PX, WINDOW * minor)
        peak = strongest(dog, c[0] - x0, c[1] - y0, reach, w, h)
        if peak is None or peak[2] < gate(look, reach) * sigma:
            continue
        centre = (peak[0] + x0, peak[1] + y0)
        fit = T.EllipseFit(-1, 0, centre, tuple(pred[cid].axes), float(angle), None, None, None, None, SOURCE)
        tr.fits.append(fit)
        tr.circles[cid] = len(tr.fits) - 1
        look.centre_sigma[cid] = (SOURCE, centre_sigma.of_pin(peak[2] / sigma))
        added = True
    return added


def gate(look: Look, reach_px: float) -> float:
    """The noise σ a pin's peak must stand clear within a window of radius ``reach_px``: with
    ``Params.dark_pin_false_alarm``, the one-sided Gaussian quantile of that rate over the window's
    independent cells (the window's area over a disc of the filter's width, its inner σ each way:
    the response of two points farther apart reads mostly other pixels), as ``faint`` gates its
    rims; else the fixed ``Params.dark_pin_sigmas``."""
    p = look.p
    if not p.dark_pin_false_alarm > 0:
        return p.dark_pin_sigmas
    s = max(1.0, BLOB_RADIUS_MM / LARGE_RADIUS_MM * (look.scene.large_px or 20.0))
    cells = max(1.0, (reach_px / s) ** 2 / 4.0)
    return NormalDist().inv_cdf(1.0 - p.dark_pin_false_alarm / cells)


def blob_image(look: Look) -> tuple[np.ndarray, float]:
    """The crop's difference of Gaussians at the pins' size, and its noise σ (made once a frame)."""
    scene = look.scene
    if scene.pin_blobs is not None:
        return scene.pin_blobs
    large = scene.large_px or 20.0
    scene.pin_blobs = dog_at(scene.gray().astype(np.float32), max(1.0, BLOB_RADIUS_MM / LARGE_RADIUS_MM * large))
    return scene.pin_blobs


def dog_at(gray: np.ndarray, s: float) -> tuple[np.ndarray, float]:
    """The difference of Gaussians of inner σ ``s`` px (its surround ``SURROUND`` times wider), and its
    noise σ: the median absolute deviation over every other pixel, which the few blobs do not move."""
    inner = cv2.GaussianBlur(gray, (0, 0), s)
    dog = inner - cv2.GaussianBlur(inner, (0, 0), s * math.sqrt(SURROUND ** 2 - 1))
    sample = dog[::2, ::2].ravel()
    return dog, max(1.4826 * float(np.median(np.abs(sample - np.median(sample)))), 1e-3)


def strongest(dog: np.ndarray, u: float, v: float, reach: float, w: int, h: int) -> tuple[float, float, float] | None:
    """The strongest response within ``reach`` px of (u, v) (crop px), refined by parabolas: (u, v,
    response); None when it lies on the window's border or the window leaves the crop."""
    r = int(math.ceil(reach))
    iu, iv = int(round(u)), int(round(v))
    if iu - r - 1 < 0 or iv - r - 1 < 0 or iu + r + 2 > w or iv + r + 2 > h:
        return None
    win = dog[iv - r:iv + r + 1, iu - r:iu + r + 1]
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    inside = (xx + iu - u) ** 2 + (yy + iv - v) ** 2 <= reach * reach
    masked = np.where(inside, win, -np.inf)
    k = int(np.argmax(masked))
    ky, kx = divmod(k, win.shape[1])
    if not all(inside[ky + dy, kx + dx] for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1))
               if 0 <= ky + dy < win.shape[0] and 0 <= kx + dx < win.shape[1]) \
            or kx in (0, win.shape[1] - 1) or ky in (0, win.shape[0] - 1):
        return None  # the window's border: a neighbour's flank, not a blob of its own
    py, px = iv - r + ky, iu - r + kx
    return (px + _vertex(dog[py, px - 1], dog[py, px], dog[py, px + 1]),
            py + _vertex(dog[py - 1, px], dog[py, px], dog[py + 1, px]), float(dog[py, px]))


def _vertex(a: float, b: float, c: float) -> float:
    den = a - 2 * b + c
    return 0.0 if abs(den) < 1e-9 else float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))

