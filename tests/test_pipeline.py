"""The thesis pipeline end to end: known poses come back, every bad input has its reason."""

import dataclasses

import numpy as np
import pytest

from ccs_pose import Params, run
from ccs_pose.frame import Frame, Rect, Rectangles
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.pose import solve_iterative
from ccs_pose.trace import STAGE_IMAGES

from drawing import INTR, draw_socket

THESIS = Params(method="thesis")


@pytest.mark.parametrize("pose", [dict(rx=15, t=(20, 0, 420)), dict(rx=10, ry=-8, rz=5, t=(0, -10, 320)),
                                  dict(rx=-6, ry=5, t=(-15, 5, 380))])
def test_pipeline_thesis_recovers_drawn_pose(pose):
    """Within the gross-failure limits (10 mm, 5°): the thesis method's own accuracy, wrong
    correspondences included (e.g. circle 8 taking a neighbour's ring), is a few mm and degrees."""
    frame = draw_socket(noise=1.0, **pose)
    tr = run(frame, THESIS)
    assert tr.ok, tr.reason
    assert tr.n_points >= 4
    R = rotation_from_euler_deg(pose.get("rx", 0), pose.get("ry", 0), pose.get("rz", 0))
    assert np.linalg.norm(tr.pose.t_mm - np.array(pose["t"])) < 10.0
    assert rotation_angle_deg(tr.pose.R, R) < 5.0
    # robot frame: x towards the socket (camera z), y = camera x, z = camera y
    assert tr.pose.robot["x"] == pytest.approx(tr.pose.t_mm[2])
    assert tr.pose.robot["y"] == pytest.approx(tr.pose.t_mm[0])


def test_robust_trace_gives_every_stage_on_demand_identical_to_the_thesis_stages():
    """The robust method computes the thesis's stages only when read; they are the same images."""
    from ccs_pose.preprocess import StageImages, stages

    frame = draw_socket(noise=1.0, rx=8, t=(5, 0, 330))
    tr = run(frame, Params())
    assert isinstance(tr.images, StageImages) and tr.ok and tr.notes["match"].startswith("skipped")
    eager = stages(frame.image, tr.crop, Params())
    assert list(tr.images) == list(STAGE_IMAGES)
    for name in STAGE_IMAGES:
        assert np.array_equal(tr.images[name], eager[name])


def test_pipeline_trace_keeps_every_stage():
    tr = run(draw_socket(noise=1.0, rx=15, t=(20, 0, 420)), THESIS)
    h, w = tr.crop.height, tr.crop.width
    for name in STAGE_IMAGES:
        assert tr.images[name].shape == (h, w) and tr.images[name].dtype == np.uint8
    assert len(tr.contours) == len(tr.fits) > 0
    assert any(not f.accepted for f in tr.fits) and any(f.accepted for f in tr.fits)
    assert set(tr.subrects) >= {"lower_left", "lower_right", "upper_top_left", "upper_bottom"}
    assert set(tr.timings_ms) == {"preprocess", "contours", "fit", "classify", "pnp"}
    res = tr.to_result()
    assert res["status"] == "ok" and len(res["pose"]["R"]) == 3 and set(res["robot"]) == {
        "x", "y", "z", "roll", "pitch", "yaw"}
    assert res["n_points"] == tr.n_points and set(res["circles"]) == {str(c) for c in tr.circles}


def test_pipeline_is_deterministic():
    f = draw_socket(noise=1.0, rx=10, ry=-8, rz=5)
    a, b = run(f, THESIS).to_result(), run(f, THESIS).to_result()
    a.pop("timings_ms"), b.pop("timings_ms")
    assert a == b


def _with(frame: Frame, **changes) -> Frame:
    return dataclasses.replace(frame, **changes)


@pytest.mark.parametrize("rects,failure,words", [
    (Rectangles(Rect(680, 300, 600, 370), Rect(580, 400, 690, 450)), "bad_rectangles", "inverted"),
    (Rectangles(Rect(600, 300, 680, 370), Rect(690, 400, 580, 450)), "bad_rectangles", "inverted"),
    (Rectangles(Rect(1400, 300, 1480, 370)), "bad_rectangles", "outside"),
    (Rectangles(), "bad_rectangles", "no rectangles"),
    (Rectangles(None, Rect(580, 400, 690, 450)), "bad_rectangles", "no upper"),
    (Rectangles(Rect(600, 300, 600, 370)), "bad_rectangles", "empty"),
    (Rectangles(Rect(float("nan"), 300, 680, 370)), "bad_rectangles", "not a number"),  # a broken detector's
    (Rectangles(Rect(600, 300, 680, 370), Rect(580, 400, float("inf"), 450)), "bad_rectangles", "not a number"),
])
@pytest.mark.parametrize("method", ["thesis", "robust"])
def test_pipeline_bad_rectangles_give_reason(rects, failure, words, method):
    tr = run(_with(draw_socket(), rects=rects), Params(method=method))
    assert tr.status == "no_pose" and tr.failure == failure and words in tr.reason
    assert "\n" not in tr.reason


def test_pipeline_all_nan_depth_gives_reason():
    f = draw_socket(rx=15, t=(20, 0, 420))
    tr = run(_with(f, depth_mm=np.full_like(f.depth_mm, np.nan)), THESIS)
    assert tr.failure == "no_depth" and "depth" in tr.reason
    assert tr.fits, "the ellipses are still fitted so the viewer can show them"
    tr = run(_with(f, depth_mm=None), THESIS)
    assert tr.failure == "no_depth"


@pytest.mark.parametrize("invalid", [0.0, np.inf, -1.0])
def test_robust_takes_zero_inf_and_negative_depth_as_missing_like_nan(invalid):
    # cameras mark invalid depth as 0 (PNG, RealSense), ±inf (ZED) or NaN; a map entirely of one
    # of them is no depth at all: not a face 320 mm off, nor a NaN pose
    f = draw_socket(noise=1.0, rx=10, ry=-8, rz=5, t=(0, -10, 320))
    nan = run(_with(f, depth_mm=np.full_like(f.depth_mm, np.nan)), Params())
    other = run(_with(f, depth_mm=np.full_like(f.depth_mm, invalid)), Params())
    assert nan.ok and other.ok, other.reason
    assert np.array_equal(other.pose.t_mm, nan.pose.t_mm) and np.array_equal(other.pose.R, nan.pose.R)


def test_pipeline_blank_image_has_no_ellipses():
    f = draw_socket()
    tr = run(_with(f, image=np.full_like(f.image, 128)), THESIS)
    assert tr.status == "no_pose" and tr.failure == "no_ellipses"


def test_pipeline_too_few_centres():
    f = draw_socket(rects="upper", noise=1.0)
    tr = run(f, THESIS)
    assert tr.failure == "too_few_centres" and "PnP needs 4" in tr.reason
    assert tr.pose is None and "pose" not in tr.to_result()


@pytest.mark.parametrize("obj,img", [
    (np.zeros((4, 3)), np.tile([[640.0, 360.0]], (4, 1))),  # OpenCV "succeeds" with the guess
    (np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float), np.tile([[640.0, 360.0]], (4, 1))),
    (np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]], float),
     np.array([[640, 360], [650, 360], [np.nan, 370], [650, 370]], float)),
])
def test_pnp_degenerate_input_returns_none(obj, img):
    """A failed PnP is None (the frame's 'pnp_failed'), never an exception or the guess passed off as a pose."""
    assert solve_iterative(img, obj, INTR, np.array([0, 0, 300.0])) is None


def test_pipeline_rejects_broken_contract():
    with pytest.raises(TypeError):
        run("frame.png", THESIS)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="uint8"):
        Frame("x", np.zeros((10, 10, 3), np.float32), None, INTR, Rectangles())
