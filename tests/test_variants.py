"""Variation families: seeded, each varies what it names; eval reads them as axes; the rim depth is measured."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from ccs_pose.params import Params
from ccs_pose.pipeline import run
from ccs_pose.sim import render
from ccs_pose.sim.detector import rim_levels
from ccs_pose.sim.variants import FAMILIES, draw_variant
from ccs_viz.cli import cli

POSE = (np.eye(3), np.array([5.0, -8.0, 300.0]))


def _frame(family, seed=3, condition="led"):
    v = draw_variant(family, np.random.default_rng([seed, 0xFA]), boxes_always=True)
    return render(*POSE, condition, [seed, 1], variant=v), v


def test_a_family_draw_is_the_same_for_the_same_seed_and_unknown_names_fail():
    a, _ = _frame("real")
    b, _ = _frame("real")
    assert np.array_equal(a.image, b.image)
    with pytest.raises(ValueError, match="unknown family"):
        draw_variant("glossy-ish", np.random.default_rng(0))


def test_dark_frames_get_boxes_and_the_inlet_is_as_dark_as_the_family_says():
    f, v = _frame("dark", condition="dark")
    assert f.rects.upper is not None and f.rects.lower is not None, "boxes on every frame"
    r = f.rects.upper
    assert f.image[r.y1:r.y2, r.x1:r.x2].mean() < 20, "an inlet mean of 5–12 levels plus noise"
    assert f.truth.extra["family"] == "dark" and f.truth.extra["variant"]["target_mean"] == round(v.target_mean, 3)


def test_the_stereo_family_varies_the_depth_map_only():
    """Same seed, same noise field: the depth error scales with the disparity σ, the picture stays."""
    import dataclasses

    from ccs_pose.sim.variants import Variant

    base, _ = _frame("default")  # disparity σ 0.5 px
    diff = {}
    for sigma_px, scale in ((2.0, 3.0), (0.25, 1.0)):
        v = dataclasses.replace(Variant(family="stereo", boxes_always=True), disparity_px=sigma_px, invalid_scale=scale)
        f = render(*POSE, "led", [3, 1], variant=v)
        assert np.array_equal(f.image, base.image), "the picture is the default family's"
        diff[sigma_px] = np.nanstd(f.depth_mm - base.depth_mm)
        lost, lost0 = np.isnan(f.depth_mm).mean(), np.isnan(base.depth_mm).mean()
        assert (lost > lost0 + 0.02) if scale > 1 else (abs(lost - lost0) < 1e-3)
    # the noise moved by (σ − 0.5)/0.5 of the default's: ×3 at 2 px, ×−0.5 at 0.25 px
    assert 5.0 < diff[2.0] / diff[0.25] < 7.0


def test_real_looking_frames_have_a_dark_grey_face_and_shallow_holes():
    f, v = _frame("real")
    from ccs_pose.sim.raster import Canvas

    c = Canvas(f.image.copy(), f.truth.R, f.truth.t_mm, f.intrinsics.K, f.intrinsics.dist_array)
    face, hole = rim_levels(f.image, c)
    assert 25 <= face <= 85 and abs(face - hole) <= 40, (face, hole, v.tone)


@pytest.mark.parametrize("family", ["chamfer0", "chamfer2"])
def test_the_rim_depth_is_measured_so_a_chamfer_does_not_move_the_distance(family):
    """With the edge depth measured on the face, the distance is right whatever the chamfer."""
    errs = []
    for seed in range(3):
        f, _ = _frame(family, seed)
        tr = run(f, Params())
        assert tr.ok and isinstance(tr.notes["rim_depth"], dict)
        errs.append(tr.pose.t_mm[2] - f.truth.t_mm[2])
        assert tr.notes["rim_depth"]["used"] and abs(tr.notes["rim_depth"]["mm"]) < 4
    assert abs(np.mean(errs)) < 0.6, errs


def test_eval_by_cnr_and_family_and_the_holdout_table(tmp_path):
    ds = tmp_path / "ds"
    r = CliRunner().invoke(cli, ["simulate", str(ds), "--frames", "4", "--seed", "2", "--conditions", "led,dark",
                                 "--family", "default", "--family", "real", "--boxes", "always", "--quiet"])
    assert r.exit_code == 0, r.output
    assert json.loads((ds / "gt" / "0003.json").read_text())["family"] == "real"
    r = CliRunner().invoke(cli, ["eval", str(ds), "--quiet", "--by", "cnr", "--by", "family", "--tuned-on", "default",
                                 "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert "By rim CNR" in r.output and "By family" in r.output and "Leave one family out" in r.output
    assert "real" in r.output.split("By family")[1] and (tmp_path / "o" / "by_cnr.png").is_file()
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path / "x"), "--frames", "1", "--family", "shiny", "--quiet"])
    from ccs_viz.errors import UserError

    assert isinstance(r.exception, UserError) and "unknown family 'shiny'" in str(r.exception)  # main(): exit 2
    assert not (tmp_path / "x" / "calibration.json").exists(), "nothing written for a bad family"


def test_every_family_renders():
    for fam in FAMILIES:
        f, _ = _frame(fam)
        assert f.image.shape == (720, 1280, 3) and f.truth.extra["family"] == fam
