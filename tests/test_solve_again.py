"""PnP's failures that used to end a frame with a pose in reach. When PnP, solved again on the
centres found since, fails, the pose before stands, and the trace keeps the centres, σ and status
that pose was solved on (``solve.again``); before, the failed attempt's centres stayed beside the
earlier pose, the fusion's covariance met five centres and four σ, and the frame ended in an error
(frame 181 of ``ccs-viz simulate --frames 208 --seed 85 --boxes always --distance 250:600 --angles
22`` over the 13 families: ``material``, led). And a first look whose four centres admit no pose
goes on as one that found too few (``first_look_unsolvable``)."""

import dataclasses

import pytest

from ccs_pose import Params, run
from ccs_pose.geometry import rotation_angle_deg
from ccs_pose.sim import SceneConfig
from ccs_pose.sim.simulate import frames_alone

from drawing import PICKED_UNDER_THIS_OPENCV


def _frame():
    cfg = dataclasses.replace(SceneConfig(), distance_mm=(250.0, 600.0), max_angle_deg=22.0)
    return next(frames_alone(208, 85, [181], ("material",), cfg))


def test_a_failed_second_solve_leaves_the_pose_on_the_centres_it_was_solved_on():
    frame = _frame()
    if PICKED_UNDER_THIS_OPENCV:  # the premise: the failed attempt's centres beside the earlier pose
        with pytest.raises(ValueError, match="broadcast"):
            run(frame, Params(failed_solve_restores=0))
    tr = run(frame, Params())
    assert len(tr.image_points) == len(tr.object_points) == tr.n_points
    assert len(tr.notes.get("centre_sigma_px", {})) in (0, tr.n_points)
    if tr.ok:
        assert tr.failure is None and tr.reason is None
        assert rotation_angle_deg(tr.pose.R, frame.truth.R) < 5.0


def _lead81(i: int, family: str):
    """Frame i of ``ccs-viz simulate --frames 416 --seed 81 --boxes always`` over the 13 families."""
    return next(frames_alone(416, 81, [i], (family,)))


def test_the_fewest_centres_admitting_no_pose_are_looked_for_again_from_the_dc_bores_and_the_face_plane():
    """Frame 323 (chamfer1, glare): the boxes' first look finds four centres, one of them off its
    circle, and IPPE finds no pose in front of the camera on them; before, the frame ended there
    ("IPPE failed on 4 centres"). Looked for again from the DC bores and the face plane, all 8."""
    frame = _lead81(323, "chamfer1")
    old = run(frame, Params(first_look_unsolvable=0))
    assert old.failure == "pnp_failed" or not PICKED_UNDER_THIS_OPENCV, old.reason
    tr = run(frame, Params())
    assert tr.ok and tr.n_points >= 6, tr.reason
    assert rotation_angle_deg(tr.pose.R, frame.truth.R) < 1.0
