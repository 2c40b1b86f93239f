"""One frame through the pipeline: the stages in order, each timed, everything kept.

``run`` never raises for bad data: inverted or outside rectangles, missing depth, no
ellipses, too few centres and a failed PnP all end as a ``Trace`` with a status, a
failure code and a one-line reason. Only a broken contract (not a ``Frame``, not a
``Params``) raises.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Callable, Iterator

from . import trace as T
from .classify import classify_thesis, mean_depth
from .ellipses import FitGates, fit_contours
from .frame import Frame, Rect, Rectangles
from .params import Params
from .pose import correspondences, initial_translation, make_pose, solve_iterative
from .preprocess import CropError, StageImages, contours, stages, thesis_crop


@contextmanager
def _timed(tr: T.Trace, stage: str) -> Iterator[None]:
    t0 = time.perf_counter()
    try:
        yield
    finally:
        tr.timings_ms[stage] = tr.timings_ms.get(stage, 0.0) + (time.perf_counter() - t0) * 1e3


def run(frame: Frame, params: Params, prior: tuple | None = None) -> T.Trace:
    """One frame through the method ``params.method`` selects.

    prior: (R, t_mm) of the socket from the previous frames (the live tracker), used by
    the robust method to find the circles when the contours alone do not, and to pick
    between the two planar PnP solutions when few centres are found. The thesis
    method ignores it.
    """
    if not isinstance(frame, Frame):
        raise TypeError(f"run() needs a Frame, got {type(frame).__name__}")
    if not isinstance(params, Params):
        raise TypeError(f"run() needs Params, got {type(params).__name__}")
    if params.method == "robust":
        from .robust import run_robust

        return run_robust(frame, params, prior)
    return run_thesis(frame, params)


def gates(p: Params) -> FitGates:
    return FitGates(p.min_contour_points, p.max_residual, p.axis_ratio_tol)


def crop_and_stages(tr: T.Trace, frame: Frame, p: Params, crop: Callable[[Rectangles, int, int], Rect],
                    lazy: bool = False) -> bool:
    """The crop (each method has its own rule) and the six stage images, timed as 'preprocess'.

    lazy: only the gray crop now, the other stages when first read (``StageImages``).
    False, with the trace failed, when the rectangles give no crop.
    """
    w, h = frame.size
    with _timed(tr, "preprocess"):
        try:
            tr.crop = crop(frame.rects, w, h)
        except CropError as e:
            tr.fail(T.BAD_RECTANGLES, str(e))
            return False
        tr.images = StageImages(frame.image, tr.crop, p) if lazy else stages(frame.image, tr.crop, p)
    return True


def run_thesis(frame: Frame, p: Params) -> T.Trace:
    """The thesis's method, faithfully (chapter 4, Appendix A)."""
    tr = T.Trace(frame=frame.name, params=p)
    if not crop_and_stages(tr, frame, p, thesis_crop):
        return tr
    with _timed(tr, "contours"):
        tr.contours = contours(tr.images["canny"], tr.crop)
    with _timed(tr, "fit"):
        tr.fits = fit_contours(tr.contours, gates(p))
    # The thesis reads the depth before fitting; fitting first lets the viewer show the
    # ellipses of a frame whose depth is missing. The results are the same.
    tr.z_mean_mm = mean_depth(frame.depth_mm, tr.crop)
    if tr.z_mean_mm is None:
        return tr.fail(T.NO_DEPTH, "no valid depth in the crop")
    if not any(f.accepted for f in tr.fits):
        return tr.fail(T.NO_ELLIPSES, f"no ellipse passed the gates ({len(tr.fits)} contours fitted)")
    with _timed(tr, "classify"):
        cls = classify_thesis(tr.fits, frame.rects, tr.z_mean_mm, frame.intrinsics.f_mean, p)
        tr.circles, tr.expected_radius_px, tr.subrects = cls.circles, cls.expected_radius_px, cls.subrects
        tr.centre_ids, tr.image_points, tr.object_points = correspondences(tr.circles, tr.fits)
    if tr.n_points < p.min_points:
        return tr.fail(T.TOO_FEW_CENTRES, f"{tr.n_points} distinct centres found, PnP needs {p.min_points}")
    with _timed(tr, "pnp"):
        tr.initial_t_mm = initial_translation(frame.rects, tr.z_mean_mm, frame.intrinsics)
        sol = solve_iterative(tr.image_points, tr.object_points, frame.intrinsics, tr.initial_t_mm)
        if sol is None:
            return tr.fail(T.PNP_FAILED, f"solvePnP failed on {tr.n_points} centres")
        tr.pose, tr.reprojected = make_pose(*sol, tr.image_points, tr.object_points, frame.intrinsics)
    tr.status = "ok"
    return tr
