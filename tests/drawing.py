"""A socket drawn with plain OpenCV at a known pose: the tests' independent ground truth.

Deliberately not the simulator: flat discs and rings at the model's circles, projected
with ``cv2.projectPoints``, so the pipeline's answer can be checked against geometry
that nothing else in the project computed.
"""

from __future__ import annotations

import cv2
import numpy as np

from ccs_pose.frame import Frame, Intrinsics, Rect, Rectangles
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg, rvec_from_R
from ccs_pose.metrics import GROSS_DEG
from ccs_pose.model import CIRCLES

INTR = Intrinsics(700.0, 700.0, 640.0, 360.0)
# drawing order and grey level: bores dark, sleeves and pins lighter, on a dark face
_FILL = [(10, 30), (7, 140), (8, 140), (9, 140), (5, 140), (6, 140), (1, 30), (2, 30), (3, 150), (4, 150)]


def project_mm(pts: np.ndarray, R: np.ndarray, t: np.ndarray, intr: Intrinsics = INTR) -> np.ndarray:
    uv, _ = cv2.projectPoints(np.asarray(pts, np.float64).reshape(-1, 1, 3), rvec_from_R(R),
                              np.asarray(t, np.float64).reshape(3, 1), intr.K, intr.dist_array)
    return uv.reshape(-1, 2)


def rim(cid: int, n: int = 180) -> np.ndarray:
    c = CIRCLES[cid]
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([c.center_mm[0] + c.radius_mm * np.cos(a), c.center_mm[1] + c.radius_mm * np.sin(a),
                     np.zeros(n)], 1)


def box(uv: np.ndarray, margin: float) -> Rect:
    lo, hi = uv.min(0) - margin, uv.max(0) + margin
    return Rect(int(np.floor(lo[0])), int(np.floor(lo[1])), int(np.ceil(hi[0])), int(np.ceil(hi[1])))


def draw_socket(rx: float = 0.0, ry: float = 0.0, rz: float = 0.0, t=(0.0, -10.0, 320.0), *,
                noise: float = 2.0, seed: int = 0, rects: str = "both", name: str = "drawn") -> Frame:
    """A 1280×720 frame of the socket at R = Rz Ry Rx (degrees), t in mm."""
    R, t = rotation_from_euler_deg(rx, ry, rz), np.asarray(t, np.float64)
    img = np.full((720, 1280), 170, np.uint8)
    face = project_mm(np.array([[-30, -25, 0], [30, -25, 0], [30, 55, 0], [-30, 55, 0]], float), R, t)
    cv2.fillPoly(img, [np.round(face * 16).astype(np.int32)], 60, cv2.LINE_AA, shift=4)
    for cid, grey in _FILL:
        uv = project_mm(rim(cid), R, t)
        cv2.fillPoly(img, [np.round(uv * 16).astype(np.int32)], grey, cv2.LINE_AA, shift=4)
    rng = np.random.default_rng(seed)
    img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    up = box(project_mm(rim(10), R, t), 4)
    lo = box(np.vstack([project_mm(rim(1), R, t), project_mm(rim(2), R, t)]), 4)
    rr = {"both": Rectangles(up, lo), "upper": Rectangles(up), "none": Rectangles()}[rects]
    # depth of the socket plane along each pixel's ray: n·X = n·t with X = z K^-1 [u v 1]
    n = R[:, 2]
    u, v = np.meshgrid(np.arange(1280), np.arange(720))
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u, float)], -1)
    depth = (n @ t / (rays @ n)).astype(np.float32)
    return Frame(name, cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), depth, INTR, rr)


OPENCV = tuple(int(v) for v in cv2.__version__.split(".")[:2])
PICKED_UNDER_THIS_OPENCV = OPENCV >= (4, 11)
"""Whether frames a test names by seed render as when they were picked (OpenCV 4.11 and later).
OpenCV 4.10, the oldest pyproject admits, antialiases the simulator's drawing a little
differently: a frame picked to show a failure may not show it there. Such a test checks its
safety property under every version and the failure it guards against only under this one."""


def lit_family_frames(n: int, seed: int, family: str, tilt_deg: float, near_mm: float):
    """``n`` rendered lit frames (daylight, led, glare in turn) of a simulator family, seeded: a
    random tilt within ±``tilt_deg`` on each axis, the socket's aim ``near_mm``–450 mm away."""
    from ccs_pose.sim import render
    from ccs_pose.sim.trajectory import AIM_MM
    from ccs_pose.sim.variants import draw_variant

    rng = np.random.default_rng(seed)
    for i in range(n):
        R = rotation_from_euler_deg(*rng.uniform(-tilt_deg, tilt_deg, 3))
        t = np.array([0.0, 0.0, rng.uniform(near_mm, 450.0)]) - R @ AIM_MM
        yield render(R, t, ("daylight", "led", "glare")[i % 3], [seed, i],
                     variant=draw_variant(family, np.random.default_rng([seed, i]), True))


def assert_new_circles_on_truth(tr, old, frame, tolerance_px: float = 3.0) -> None:
    """Every circle ``tr`` classified and ``old`` did not lies within ``tolerance_px`` (eval's
    tolerance) of its true projected centre."""
    truth = frame.truth.extra["ellipse_centres_px"]
    for cid in set(tr.circles) - set(old.circles):
        off = np.hypot(*(np.array(tr.fits[tr.circles[cid]].center) - truth[str(cid)]))
        assert off < tolerance_px, (frame.name, cid, off)


def assert_more_centres_on_truth(frames, now, before, new_pose_within_deg: float | None = None,
                                 more: bool = True) -> None:
    """``now`` (Params) finds more centres than ``before`` over ``frames``, each new one on its true
    centre (``assert_new_circles_on_truth``); no pose is lost, none turned 0.3° further from the
    truth, and a pose only ``now`` gives lies within ``new_pose_within_deg`` of it (None: not asked).
    more=False: the safety alone, where the frames need not show the gain they were picked for
    (``PICKED_UNDER_THIS_OPENCV``)."""
    from ccs_pose import run
    from ccs_pose.geometry import rotation_angle_deg

    found = {"now": 0, "before": 0}
    for frame in frames:
        tr, old = run(frame, now), run(frame, before)
        assert tr.ok or not old.ok, (frame.name, tr.reason)
        if tr.ok:
            err = rotation_angle_deg(tr.pose.R, frame.truth.R)
            if old.ok:
                assert err < rotation_angle_deg(old.pose.R, frame.truth.R) + 0.3, frame.name
            elif new_pose_within_deg is not None:
                assert err < new_pose_within_deg, frame.name
        assert_new_circles_on_truth(tr, old, frame)
        found["now"] += len(tr.centre_ids)
        found["before"] += len(old.centre_ids)
    assert found["now"] > found["before"] or not more, found


def dim_trace(centres: dict, sigma: float | None = None, x0: int = 0, large_px: float | None = None):
    """A dim 40×40 crop's trace at x0, these circles' centres found on their edges (and, as the
    pipeline notes it, their σ); large_px: the DC bore's radius expected at the crop's depth."""
    from ccs_pose.params import Params
    from ccs_pose.trace import EllipseFit, Trace

    tr = Trace(frame="f", params=Params())
    if sigma is not None:
        tr.notes["centre_sigma_px"] = {str(c): sigma for c in centres}
    tr.crop = Rect(x0, 0, x0 + 40, 40)
    if large_px is not None:
        tr.expected_radius_px = {"large": large_px}
    tr.images = {"gray": (np.random.default_rng(0).normal(10, 8, (40, 40))).clip(0, 255).astype(np.uint8)}
    for c, uv in centres.items():
        tr.fits.append(EllipseFit(-1, 0, (float(uv[0]), float(uv[1])), (5.0, 5.0), 0.0, None, None, None, None,
                                  "edges"))
        tr.circles[c] = len(tr.fits) - 1
    return tr


def stack_sizes(stacker, looks) -> list[int]:  # noqa: ANN001 - a Stacker, Traces
    """How many crops the stacker hands each of ``looks`` (frames 0, 1, ...) to average with, each
    look then taken (``Stacker.after``): 0 where the frame runs alone."""
    sizes = []
    for seq, tr in enumerate(looks):
        stack = stacker.before(seq)
        sizes.append(0 if stack is None else len(stack))
        stacker.after(tr, seq)
    return sizes


def trusted_gross(tr, frame: Frame) -> bool:  # noqa: ANN001 - a Trace
    """Whether the trace hands on a pose beyond a gross failure's rotation (``metrics.GROSS_DEG``)
    from the frame's truth: what a trust rule must never let through."""
    return bool(tr.ok) and rotation_angle_deg(tr.pose.R, frame.truth.R) > GROSS_DEG


def assert_rule_untrusts_a_gross_pose(frame: Frame, reason: str, **before) -> None:  # noqa: ANN003 - Params fields
    """The frame hands on no trusted gross pose; on a frame picked under this OpenCV, because of the
    rule whose reason names ``reason``, and with the parameters from before that rule (``before``)
    the pose it hands on is a trusted gross one."""
    from ccs_pose import run
    from ccs_pose.params import Params

    tr = run(frame, Params())
    assert not trusted_gross(tr, frame)
    if PICKED_UNDER_THIS_OPENCV:
        assert reason in (tr.reason or "")
        assert trusted_gross(run(frame, Params(**before)), frame)
