"""The boxes' tilt from one face-plane fit where both boxes are seen (``Params.tilt_fits``)."""

import dataclasses

import numpy as np
import pytest

from ccs_pose import Params, run
from ccs_pose.frame import Rectangles
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.robust import tilt


def _frame(pitch: float, yaw: float):
    from ccs_pose.sim import render
    from ccs_pose.sim.trajectory import AIM_MM

    R = rotation_from_euler_deg(pitch, yaw, 4.0)
    return render(R, np.array([0.0, 0.0, 330.0]) - R @ AIM_MM, "led", 11)


@pytest.fixture(scope="module")
def tilted():
    """Tilted by about 11°: beyond TILT_SETTLED_DEG, short of the ring's top slipping off the samples."""
    return _frame(8.0, -8.0)


@pytest.fixture
def fits(monkeypatch):
    """How many face-plane fits the boxes' tilt made, run by run."""
    calls: list[int] = []
    aim = tilt.aim_face_plane

    def counted(*args, **kwargs):
        calls[-1] += 1
        return aim(*args, **kwargs)

    monkeypatch.setattr(tilt, "aim_face_plane", counted)

    def count(frame, p):
        calls.append(0)
        return run(frame, p), calls[-1]

    return count


def test_with_both_boxes_one_fit_aims_the_first_look_and_the_pose_is_the_same(fits, tilted):
    f = tilted
    assert f.rects.lower is not None
    one, n_one = fits(f, Params(tilt_fits=1))
    three, n_three = fits(f, Params(tilt_fits=3))
    assert n_one == 1 and n_three >= 2  # the frontal guess's tilt moved beyond TILT_SETTLED_DEG
    assert one.ok and three.ok and one.n_points == three.n_points == 8
    # the first look only places the pattern: the pose measured again from PnP's is the same
    assert rotation_angle_deg(one.pose.R, three.pose.R) < 0.05
    assert np.linalg.norm(one.pose.t_mm - three.pose.t_mm) < 0.05
    assert rotation_angle_deg(one.pose.R, f.truth.R) < 1.0


def test_a_face_steep_enough_that_the_frontal_guess_missed_the_ring_top_is_sampled_again(fits):
    f = _frame(14.0, -14.0)
    tr, n = fits(f, Params(tilt_fits=1))
    assert n >= 2 and tr.ok and tr.n_points == 8


def test_the_ring_top_is_missed_from_about_15_degrees():
    assert not tilt.ring_top_missed(10.0, 300.0) and tilt.ring_top_missed(20.0, 300.0)
    assert tilt.ring_top_missed(14.5, 200.0) and not tilt.ring_top_missed(14.5, 450.0)  # nearer: more perspective


def test_with_the_upper_box_alone_the_plane_is_sampled_again_as_before(fits, tilted):
    alone = dataclasses.replace(tilted, rects=Rectangles(tilted.rects.upper, None))
    _, n_default = fits(alone, Params(tilt_fits=1))
    _, n_three = fits(alone, Params(tilt_fits=3))
    assert n_default == n_three >= 2


def test_recordings_made_before_it_replay_with_the_tilt_sampled_again():
    assert Params.from_recorded('{"method": "robust"}').tilt_fits == 3
    assert Params().tilt_fits == 3  # one fit moved steep far views' poses (params.tilt_fits)
    with pytest.raises(ValueError, match="tilt_fits"):
        Params(tilt_fits=0)
