"""One frame through the pipeline: the stages in order, each timed, everything kept.

``run`` never raises for bad data: inverted or outside rectangles, missing depth, no
ellipses, too few centres and a failed PnP all end as a ``Trace`` with a status, a
failure code and a one-line reason. Only a broken contract (not a ``Frame``, not a
``Params``) raises.
"""

from __future__ import annotations

from . import trace as T
from .classify import classify_thesis, mean_depth
from .ellipses import FitGates, fit_contours
from .frame import Frame
from .params import Params
from .pose import correspondences, initial_translation, make_pose, solve_iterative
from .preprocess import contours, thesis_crop
from .rectify import on_the_camera_image, rectified
from .robust import run_robust
from .stack import Stack
from .stages import crop_and_stages, timed
from .track import Prior


def run(frame: Frame, params: Params, prior: Prior | tuple | None = None, stack: Stack | None = None) -> T.Trace:
    """One frame through the method ``params.method`` selects.

    prior: the socket's pose from the previous frames (the live tracker's ``Prior``, or a
    bare ``(R, t_mm)``), used by the robust method to find the circles when the contours
    alone do not, and to pick between the two planar PnP solutions when few centres are
    found. stack: earlier frames' crops of a still socket (live, ``stack.Stacker``), averaged
    with this frame's by the robust method. The thesis method ignores both.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"run() needs a Frame, got {type(frame).__name__}")
    if not isinstance(params, Params):
        raise TypeError(f"run() needs Params, got {type(params).__name__}")
    if params.method == "robust":
        if params.rectify and frame.intrinsics.distorted:  # the method's geometry is the pinhole's
            tr = run_robust(rectified(frame), params, Prior.of(prior), stack)
            return on_the_camera_image(tr, frame.intrinsics)
        return run_robust(frame, params, Prior.of(prior), stack)
    return run_thesis(frame, params)


def gates(p: Params) -> FitGates:
    return FitGates(p.min_contour_points, p.max_residual, p.axis_ratio_tol)


def run_thesis(frame: Frame, p: Params) -> T.Trace:
    """The thesis's method, faithfully (chapter 4, Appendix A)."""
    tr = T.Trace(frame=frame.name, params=p)
    if not crop_and_stages(tr, frame, p, thesis_crop):
        return tr
    with timed(tr, "contours"):
        tr.contours = contours(tr.images["canny"], tr.crop)
    with timed(tr, "fit"):
        tr.fits = fit_contours(tr.contours, gates(p))
    # The thesis reads the depth before fitting; fitting first lets the viewer show the
    # ellipses of a frame whose depth is missing. The results are the same.
    tr.z_mean_mm = mean_depth(frame.depth_mm, tr.crop)
    if tr.z_mean_mm is None:
        return tr.fail(T.NO_DEPTH, "no valid depth in the crop")
    if not any(f.accepted for f in tr.fits):
        return tr.fail(T.NO_ELLIPSES, f"no ellipse passed the gates ({len(tr.fits)} contours fitted)")
    with timed(tr, "classify"):
        cls = classify_thesis(tr.fits, frame.rects, tr.z_mean_mm, frame.intrinsics.f_mean, p)
        tr.circles, tr.expected_radius_px, tr.subrects = cls.circles, cls.expected_radius_px, cls.subrects
        tr.centre_ids, tr.image_points, tr.object_points = correspondences(tr.circles, tr.fits)
    if tr.n_points < p.min_points:
        return tr.fail(T.TOO_FEW_CENTRES, f"{tr.n_points} distinct centres found, PnP needs {p.min_points}")
    with timed(tr, "pnp"):
        tr.initial_t_mm = initial_translation(frame.rects, tr.z_mean_mm, frame.intrinsics)
        sol = solve_iterative(tr.image_points, tr.object_points, frame.intrinsics, tr.initial_t_mm)
        if sol is None:
            return tr.fail(T.PNP_FAILED, f"solvePnP failed on {tr.n_points} centres")
        tr.pose, tr.reprojected = make_pose(*sol, tr.image_points, tr.object_points, frame.intrinsics)
    tr.status = "ok"
    return tr
