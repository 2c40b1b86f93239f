"""The robust method: the thesis's candidates, matched by geometry, re-measured, corrected, trusted or not.

On simulated scenes the thesis's method finds most circles to well under a pixel, but in
most frames it assigns at least one circle to the wrong model point, and such a wrong
correspondence is what makes the gross pose errors. ``run_robust`` reads as the method;
each step lives in the module named for it:

* ``boxes``: the crop, and the socket plane as the detector's boxes alone place it;
* ``tilt``: poses to predict from before PnP has one, tilted to the depth map's face plane;
* ``candidates``: the thesis's contours and fits, gated by geometry, matched as one pattern;
* ``predict``: each circle's image ellipse from a plane map or a pose at depth;
* ``measure``: every circle re-measured on sub-pixel gray edges around its prediction;
* ``solve``: IPPE + LM, centres corrected for perspective, outliers dropped, each centre weighed
  by its own σ (``sigma``);
* ``fuse``: the pose corrected by the depth map's face plane, and moved to the rims' edge depth
  the depth map shows (``rim_depth``);
* ``trust``: a doubtful pose reported as 'untrusted' with its reasons;
* ``state``: what one look at the frame carries between the steps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .. import trace as T
from ..classify import mean_depth
from ..conics import plane_homography
from ..frame import Frame
from ..geometry import R_from_rvec, rotation_from_euler_deg
from ..model import LARGE_RADIUS_MM, SIZE_RATIOS
from ..params import Params
from ..pose import make_pose, pose_covariance
from ..stack import Stack
from ..stages import crop_and_stages, timed
from ..track import Prior
from . import candidates, faint, fuse, measure, pins, solve, trust
from .boxes import ONE_BOX_ROLLS_DEG, box_hypothesis, dc_swapped_pose, robust_crop
from .state import Look, Scene
from .tilt import plane_pose, tilted_box_pose

__all__ = ["Prior", "box_hypothesis", "plane_pose", "robust_crop", "run_robust", "tilted_box_pose"]


class Shortcut(NamedTuple):
    """A guess of where the circles are, tried before the contour search."""

    what: str
    H: np.ndarray
    """Socket plane → image map to predict the circles from."""
    good: Callable[[T.Trace], bool]
    """Whether the look it gives is kept (else the search runs)."""
    from_boxes: bool


def run_robust(frame: Frame, p: Params, prior: Prior | None = None, stack: Stack | None = None) -> T.Trace:
    """One frame by the robust method.

    1. crop: the union of the boxes with a margin (one box: extended to where the DC part
       must be), so jittered or single boxes still hold the socket;
    2. shortcut: look for the circles where the tracked pose (live) or the boxes put them
       (the boxes' similarity tilted to the depth map's face plane); a trusted pose from
       six or more centres ends the frame there, and the thesis's later stage images are
       computed only if someone reads them (with the upper box alone, not before the box's
       other turns have looked too: ``_rival_turns``);
    3. candidates and match: the thesis's contours and fits, matched as one pattern;
    4. measure: every circle on sub-pixel gray edges around the ellipse the guess predicts;
       on a dark crop the pins by their bright blobs (``pins``);
    5. solve: PnP on the centres, corrected for perspective; measure again from the pose (a
       dark crop's large rims by integrating along their predicted ellipses, ``faint``);
    6. fuse: the depth map's face plane corrects the tilt and distance, and its ring top the
       depth of the rims' edges (so the distance);
    7. trust: a doubtful pose is 'untrusted', with its reasons, not a pose. When the search
       finds fewer centres than a shortcut did, the shortcut's centres are reported.
    """
    look = Look(Scene(frame, p, prior, stack=stack), T.Trace(frame=frame.name, params=p))
    tr = look.scene.tr0 = look.tr
    if not crop_and_stages(tr, frame, p, robust_crop, lazy=True):
        return look.finish()
    tr.z_mean_mm = mean_depth(frame.depth_mm, tr.crop)
    if tr.z_mean_mm:
        look.scene.large_px = LARGE_RADIUS_MM * frame.intrinsics.f_mean / tr.z_mean_mm
        tr.expected_radius_px = {k: r * look.scene.large_px for k, r in SIZE_RATIOS.items()}
    frame = look.scene.with_stack_depth()  # live, a still socket: the still run's mean depth
    tried: Look | None = None  # a shortcut that found centres but no pose good enough
    earlier: list[Look] = []  # the looks before, for a rival reading of the circles (``trust.rival``)
    cuts = _shortcuts(frame, p, prior)
    for i, cut in enumerate(cuts):
        out = _locate(look, cut.H, from_boxes=cut.from_boxes, look_from=_look_from(look, cut))
        if cut.good(out.tr):
            out.match = f"skipped: circles predicted from {cut.what}"
            return _settled(out, earlier + _rival_turns(out, cuts[i + 1:])).finish()
        earlier.append(out)
        if tried is None or out.tr.n_points > tried.tr.n_points:
            out.match = f"shortcut: circles predicted from {cut.what}"
            tried = out
        look = out.next_look(f"{cut.what}: {out.tr.reason or out.tr.status}")
    H = candidates.search(look)
    if H is None:
        return look.finish()
    out = _locate(look, H)
    if not out.tr.ok and tried is not None and tried.tr.n_points > out.tr.n_points:
        # the search found less than the shortcut did: report the shortcut's centres, and its
        # failure (no pose is returned either way), rather than fewer
        tried.search_tried = f"{out.tr.reason or out.tr.status} ({out.tr.n_points} centres)"
        tried.tr.timings_ms = dict(out.tr.timings_ms)
        return tried.finish()
    return _settled(out, earlier).finish()


def _look_from(look: Look, cut: Shortcut) -> tuple | None:
    """The pose the cut's first look predicts from: the boxes' map tilted to the face plane."""
    frame, p = look.frame, look.p
    with timed(look.tr, "tilt"):
        return tilted_box_pose(frame, cut.H, flange=bool(p.depth_plane_flange), fits=_tilt_fits(frame, p)) \
            if cut.from_boxes and frame.depth_mm is not None else None


def _rival_turns(out: Look, rest: list[Shortcut]) -> list[Look]:
    """With the upper box alone (``Params.upper_box_rivals``) and neither DC bore found, the looks
    from the box's other turns that a trusted look made unneeded: a roll guessed a dozen degrees off
    can find the pins and sleeves on other features within their σ, and the face plane does not see
    the roll; ``trust.rival`` then holds the look against these."""
    if not (out.p.upper_box_rivals and out.p.rival_looks and out.frame.rects.lower is None and out.tr.ok
            and not any(bore in out.tr.circles for bore in (1, 2))):
        return []
    looks = []
    for cut in rest:
        if not cut.from_boxes:
            continue
        other = out.next_look(f"{cut.what}: a rival reading")
        other = _locate(other, cut.H, from_boxes=True, look_from=_look_from(other, cut))
        out.tr.timings_ms = dict(other.tr.timings_ms)
        looks.append(other)
    return looks


def _settled(out: Look, earlier: list[Look]) -> Look:
    """The look to report, judged against its rivals (``trust.rival``): the earlier looks, and with
    the upper box alone and one DC bore seen, a look from the pose that takes that bore for the
    other (``Params.dc_swap_look``). Which bore it is sets the roll by 34°, and the looks the
    shortcuts happen to make need not include the other reading; when that reading finds more
    centres and is trusted itself, it is the one reported."""
    tr, p = out.tr, out.p
    seen = trust.dc_seen(tr) if tr.ok and tr.pose is not None else []
    if not (p.dc_swap_look and p.rival_looks and out.frame.rects.lower is None and len(seen) == 1):
        trust.rival(out, earlier)
        return out
    R, t = dc_swapped_pose(tr.pose.R, tr.pose.t_mm, seen[0])
    swap = _locate(out.next_look(f"a pose on {tr.n_points} centres with one DC bore, read again with it taken "
                                 "for the other"),
                   plane_homography(R, t, out.frame.intrinsics.K), look_from=(R, t))
    if swap.tr.ok and swap.tr.n_points > tr.n_points:
        swap.match = f"{out.match}, the DC bore then taken for the other"
        trust.rival(swap, [*earlier, out])
        return swap
    tr.timings_ms = dict(swap.tr.timings_ms)
    trust.rival(out, [*earlier, swap])
    return out


def _shortcuts(frame: Frame, p: Params, prior: Prior | None) -> list[Shortcut]:
    """The guesses to try before the contour search: the tracked pose, then the detector's boxes.

    The upper box alone is tried only when the depth map can give the tilt; it shows no
    roll, so it is tried again turned about the shroud's centre.
    """
    cuts = []
    if prior is not None and p.refine_edges and p.track_skip_candidates:
        cuts.append(Shortcut("the tracked pose", plane_homography(prior.R, prior.t_mm, frame.intrinsics.K),
                             lambda t: t.ok or t.failure == T.UNTRUSTED, False))
    if p.refine_edges and p.boxes_first and (frame.rects.lower is not None or frame.depth_mm is not None):
        M = box_hypothesis(frame.rects)
        cuts.append(Shortcut("the detector's boxes", M, _six_trusted, True))
        if frame.rects.lower is None:
            cuts += [Shortcut(f"the upper box, turned {roll:+g}°", M @ rotation_from_euler_deg(0.0, 0.0, roll),
                              _six_trusted, True) for roll in ONE_BOX_ROLLS_DEG]
    return cuts


def _tilt_fits(frame: Frame, p: Params) -> int:
    """How many face-plane fits the boxes' tilt takes (``Params.tilt_fits``): as the parameters say
    with both boxes; with the upper box alone three, as before. There the roll is a guess (turned
    by ``ONE_BOX_ROLLS_DEG``) and the scale the one box's size, so the first look's rims start
    pixels off already and a tilt error has none of the search's margin left to spend."""
    return p.tilt_fits if frame.rects.lower is not None else 3


def _six_trusted(tr: T.Trace) -> bool:
    return tr.ok and tr.n_points >= 6


def _locate(look: Look, H: np.ndarray, from_boxes: bool = False, look_from: tuple | None = None) -> Look:
    """Measure → solve → measure again from the pose → fuse with the face plane and the rims' edge
    depth → trust, from the map H.

    from_boxes: H is the boxes' guess (a first look that only places the pattern); look_from:
    a pose to predict the first look from instead of H.
    """
    tr, frame, p = look.tr, look.frame, look.p
    look.edges = {}
    if p.refine_edges:
        measure.first_look(look, H, from_boxes, look_from)
        pins.look_for(look, lambda: pins.guess(look, H, look_from, from_boxes))  # a dark crop's pins, by their blobs
        pins.with_face_plane(look)  # too few for PnP with them: they and the face plane predict the rest
    # a pose only to predict from, when what needs the pose is measured again below: one round will do
    sol = solve.solve(look, rounds=1 if p.refine_edges and from_boxes else 2)
    if p.refine_edges and sol is not None:
        sol = measure.look_again(look, sol, from_boxes)
        sol = pins.after_pose(look, sol)
        sol = faint.after_pose(look, sol)  # a dark crop's large rims, integrated along their ellipses
        sol = measure.rims_by_step(look, sol)  # a lit crop's shroud so, where its edges did not place it
    if sol is None:
        return look
    rvec, tvec, sols = sol
    cov = None  # PnP's own covariance, made only where the plane's fusion does not make its own
    if p.fuse_depth_plane and frame.depth_mm is not None:
        with timed(tr, "fuse"):
            rvec, tvec, cov, sol = fuse.fused(look, sol)
        if p.refine_edges and p.look_from_fused and measure.look_from_fused(look, rvec, tvec):
            sol = solve.again(look, sol)
            with timed(tr, "fuse"):
                rvec, tvec, cov, sol = fuse.fused(look, sol)
        sols = sol[2]
    if cov is None:
        with timed(tr, "pnp"):
            cov = pose_covariance(tr.image_points, tr.object_points, frame.intrinsics, rvec, tvec)
            if p.no_depth_edge_doubt and frame.depth_mm is None:  # the distance is the circles' alone
                cov = fuse.with_edge_depth_doubt(cov, R_from_rvec(rvec), fuse.edge_depth_sigma(look))
    if p.rim_depth_from_depth and frame.depth_mm is not None:
        with timed(tr, "rim_depth"):
            tvec = fuse.with_rim_depth(look, rvec, tvec)
    with timed(tr, "pnp"):
        tr.pose, tr.reprojected = make_pose(rvec, tvec, tr.image_points, tr.object_points, frame.intrinsics, cov)
    look.ippe, look.covariance = sols, cov
    with timed(tr, "trust"):
        trust.judge(look, (rvec, tvec, sols))
    return look
