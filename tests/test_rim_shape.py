"""A pose no face plane checks must predict the shapes its large rims show (``robust.shape``,
``Params.no_plane_rim_shape``): the rims' edge points fitted freely (centre, scale and shape), from
rays cast from a circle with a window as wide as the shapes a face seen up to 60° can take."""

import math

import cv2
import numpy as np
import pytest

from ccs_pose import Params
from ccs_pose.params import BEFORE_THEY_EXISTED
from ccs_pose.robust import shape


def _dark_ellipse(center, axes, angle_deg, size=(160, 200), noise=2.0, seed=5) -> np.ndarray:
    """A dark hole's rim on a gray face, drawn 8× finer and shrunk (sub-pixel), blurred and noisy;
    centred at ``center`` less 7/16 px (a small pixel's centre is the 8 fine ones' middle, 3.5)."""
    h, w = size
    big = np.full((h * 8, w * 8), 120, np.uint8)
    cv2.ellipse(big, (round(center[0] * 8), round(center[1] * 8)), (round(axes[0] * 8), round(axes[1] * 8)),
                angle_deg, 0, 360, 30, -1)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    return img + np.random.default_rng(seed).normal(0.0, noise, img.shape).astype(np.float32)


@pytest.mark.parametrize("ratio, angle", [(0.9, 20.0), (0.7, -35.0), (0.55, 80.0)])
def test_the_free_fit_reads_a_rims_shape_whatever_the_shape_it_started_from(ratio, angle):
    a = 18.0
    img = _dark_ellipse((100.0, 80.0), (a, a * ratio), angle)
    r0 = a * math.sqrt(ratio) * 1.05  # a circle of about the rim's size, a little off its centre
    fit = shape._free_fit(img, (0, 0), np.array([101.5, 79.0]), r0, None)
    assert fit is not None
    x, cov = fit
    assert np.hypot(x[0] - (100.0 - 7 / 16), x[1] - (80.0 - 7 / 16)) < 0.2
    assert shape._ratio(x[3:5]) == pytest.approx(ratio, abs=0.02)
    centre, (major, minor), major_deg = shape._as_ellipse(x)
    assert (major_deg - angle + 90.0) % 180.0 - 90.0 == pytest.approx(0.0, abs=3.0)
    assert np.all(np.sqrt(np.diag(cov))[3:5] < 0.05)  # its σ says how well: a few hundredths here


def test_a_pose_predicts_a_rim_seen_at_a_view_angle_as_an_ellipse_of_axis_ratio_near_its_cosine():
    from types import SimpleNamespace

    from ccs_pose.frame import Intrinsics
    from ccs_pose.geometry import rotation_from_euler_deg

    intr = Intrinsics(fx=700.0, fy=700.0, cx=640.0, cy=360.0)
    look = SimpleNamespace(frame=SimpleNamespace(intrinsics=intr), covariance=np.diag([1e-6] * 3 + [1e-2] * 3))
    for tilt in (0.0, 25.0, 50.0):
        R = rotation_from_euler_deg(tilt, 0.0, 0.0)
        rvec = cv2.Rodrigues(R)[0]
        x, cov = shape._predicted(look, 10, rvec, np.array([0.0, 1.76, 400.0]))
        assert shape._ratio(x[3:5]) == pytest.approx(math.cos(math.radians(tilt)), abs=0.02)
        assert np.all(np.isfinite(cov))


def test_the_switch_is_off_for_recordings_made_before_it():
    assert BEFORE_THEY_EXISTED["no_plane_rim_shape"] == 0
    assert Params().no_plane_rim_shape == 1
    with pytest.raises(ValueError, match="no_plane_rim_shape must be 0 or 1"):
        Params(no_plane_rim_shape=2)


FAMILIES = ("default", "chamfer0", "chamfer1", "chamfer2", "tolerance", "housing", "material", "exposure", "dark",
            "processing", "real", "distortion", "video")
"""``ccs-viz simulate --frames 208 --seed 3101 --boxes always`` with these 13 families."""


def _judged_look(monkeypatch, i: int):
    """Frame i of seed 3101 without depth, run; the look the rims' test was asked about last."""
    import dataclasses

    from ccs_pose import run
    from ccs_pose.sim.simulate import frames_alone

    frame = dataclasses.replace(next(frames_alone(208, 3101, [i], FAMILIES)), depth_mm=None)
    looks = []
    doubts = shape.doubts

    def kept(look, rvec, tvec, alpha):
        looks.append((look, np.ravel(rvec).copy(), np.ravel(tvec).copy()))
        return doubts(look, rvec, tvec, alpha)

    monkeypatch.setattr(shape, "doubts", kept)
    return frame, run(frame, Params()), looks


def test_the_rims_seen_contradict_a_pose_tilted_away_from_the_truth_and_not_the_truth(monkeypatch):
    from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg

    frame, tr, looks = _judged_look(monkeypatch, 0)  # default, LED, a lit frame
    alpha = Params().no_plane_false_alarm
    if not looks:  # (OpenCV 4.10 may untrust it first for another reason: then nothing to ask)
        from drawing import PICKED_UNDER_THIS_OPENCV
        assert not PICKED_UNDER_THIS_OPENCV
        return
    look, _, _ = looks[-1]
    R, t = frame.truth.R, np.asarray(frame.truth.t_mm, float)
    assert shape.doubts(look, cv2.Rodrigues(R)[0], t, alpha) == []
    for tilt in ((40.0, 0.0, 0.0), (0.0, -40.0, 0.0)):  # the face turned 40° about an in-image axis
        turned = R @ rotation_from_euler_deg(*tilt)
        assert rotation_angle_deg(turned, R) > 35.0
        why = shape.doubts(look, cv2.Rodrigues(turned)[0], t, alpha)
        assert why and "rims' shapes contradict the pose" in why[0]
