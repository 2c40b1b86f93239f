"""The simulator's unrectified lens and H.264 link: seeded, stored with the frame, and the pose right on them."""

import dataclasses

import cv2
import numpy as np

from ccs_pose.dataset import read_frame, write_frame
from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import R_from_rvec, rotation_angle_deg
from ccs_pose.params import Params
from ccs_pose.pipeline import run
from ccs_pose.sim import render
from ccs_pose.sim.variants import Variant, draw_variant

WIDE = (-0.28, 0.06, 0.001, -0.001, 0.005)
"""A strong barrel lens (an uncalibrated wide webcam's)."""
OFF_CENTRE = (R_from_rvec(np.radians([6.0, -8.0, 3.0])), np.array([-95.0, 55.0, 320.0]))
"""The socket toward a corner, where the lens moves the circles by about 10 px."""


def _distorted(seed=2, condition="led"):
    return render(*OFF_CENTRE, condition, [seed, 1], variant=Variant(family="distortion", dist=WIDE, boxes_always=True))


def _errors(tr, truth):
    return float(np.linalg.norm(tr.pose.t_mm - truth.t_mm)), rotation_angle_deg(tr.pose.R, truth.R)


def test_a_distorted_frame_carries_its_lens_and_its_pose_comes_out_right():
    f = _distorted()
    assert f.intrinsics.dist == WIDE and f.truth.extra["family"] == "distortion"
    tr = run(f, Params())
    assert tr.ok and len(tr.centre_ids) >= 7 and tr.notes.get("rectified")
    pos, rot = _errors(tr, f.truth)
    assert pos < 1.0 and rot < 0.6, (pos, rot)
    # the trace's centres are on the image as the camera gave it: within a pixel of the truth's
    for k, uv in zip(tr.centre_ids, tr.image_points):
        assert np.hypot(*(uv - f.truth.centres_px[k])) < 2.0, k  # (1.5 px on the pinhole render too)
    ellipse_px = f.truth.extra["ellipse_centres_px"]
    for cid, i in tr.circles.items():
        assert np.hypot(*(np.array(tr.fits[i].center) - ellipse_px[str(cid)])) < 1.5, cid
    # ignoring the lens (the pinhole's intrinsics) puts the socket millimetres and degrees off
    blind = run(dataclasses.replace(f, intrinsics=dataclasses.replace(f.intrinsics, dist=(0.0,) * 5)), Params())
    assert not blind.ok or _errors(blind, f.truth)[0] > 3 * max(pos, 0.3) or _errors(blind, f.truth)[1] > 1.0


def test_the_frames_lens_is_stored_beside_it_and_read_back(tmp_path):
    f = _distorted()
    write_frame(tmp_path, f, calibration=Intrinsics.zed_mini_hd720())
    assert (tmp_path / f"{f.name}_calibration.json").is_file()
    back = read_frame(tmp_path, f.name, Intrinsics.zed_mini_hd720())
    assert back.intrinsics == f.intrinsics
    plain = render(*OFF_CENTRE, "led", [2, 1])
    plain = dataclasses.replace(plain, name="plain")
    write_frame(tmp_path, plain, calibration=Intrinsics.zed_mini_hd720())
    assert not (tmp_path / "plain_calibration.json").exists()


def test_video_frames_are_reproducible_and_show_compression():
    v = draw_variant("video", np.random.default_rng([5, 0xFA]), boxes_always=True)
    assert 28 <= v.h264_crf <= 38
    a = render(*OFF_CENTRE, "led", [5, 1], variant=v)
    b = render(*OFF_CENTRE, "led", [5, 1], variant=v)
    assert np.array_equal(a.image, b.image)
    raw = render(*OFF_CENTRE, "led", [5, 1], variant=dataclasses.replace(v, h264_crf=0)).image
    ok, buf = cv2.imencode(".jpg", raw, [cv2.IMWRITE_JPEG_QUALITY, 90])
    jpeg = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    x0, y0, x1, y1 = (int(c) for c in a.truth.extra["rects_exact"]["upper"])  # the socket, where detail is

    def diff(x):
        return float(np.abs(x[y0:y1, x0:x1].astype(np.int16) - raw[y0:y1, x0:x1]).mean())

    def detail(x):
        return float(cv2.Laplacian(cv2.cvtColor(x[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY), cv2.CV_64F).var())

    # further from the render than a good JPEG, and the fine detail (noise and edges) smoothed away
    assert diff(a.image) > 1.3 * diff(jpeg), (diff(a.image), diff(jpeg))
    assert detail(a.image) < 0.85 * detail(jpeg), (detail(a.image), detail(jpeg))
    # and the pose still comes out of it
    tr = run(a, Params())
    assert tr.ok and _errors(tr, a.truth)[0] < 2.0


def test_a_corrupt_frame_calibration_is_a_one_line_error(tmp_path):
    import pytest

    from ccs_pose.dataset import DatasetError

    f = _distorted()
    write_frame(tmp_path, f, calibration=Intrinsics.zed_mini_hd720())
    (tmp_path / f"{f.name}_calibration.json").write_text('{"fx": 700, "fy": "wide"}')
    with pytest.raises(DatasetError, match=f"{f.name}_calibration.json") as e:
        read_frame(tmp_path, f.name, Intrinsics.zed_mini_hd720())
    assert "\n" not in str(e.value)


def test_the_video_family_without_pyav_says_so_before_writing_anything(tmp_path, monkeypatch):
    import sys

    from click.testing import CliRunner

    from ccs_viz.cli import cli
    from ccs_viz.errors import UserError

    monkeypatch.setitem(sys.modules, "av", None)  # as if PyAV were not installed
    res = CliRunner().invoke(cli, ["simulate", str(tmp_path / "v"), "--frames", "2", "--family", "video", "--quiet"],
                             standalone_mode=False)
    assert isinstance(res.exception, UserError) and "PyAV" in str(res.exception), res.output
    assert "\n" not in str(res.exception)
    assert not (tmp_path / "v").exists() or not list((tmp_path / "v").glob("*.png"))
