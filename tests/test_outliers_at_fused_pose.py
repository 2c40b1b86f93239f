"""Once the face plane has fixed the tilt, PnP's outlier rule is applied again at the fused pose
(``fuse.fused``, ``Params.outliers_at_fused_pose``, off by default): ``solve.standing_out_at``
finds the centre whose error at a given pose stands out, each in its own scatter."""

import dataclasses

import numpy as np

from ccs_pose import Params, run
from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.metrics import GROSS_DEG
from ccs_pose.model import CENTRE_SOURCES, CENTRES_MM
from ccs_pose.pose import reprojection
from ccs_pose.robust.solve import standing_out_at
from ccs_pose.sim import SceneConfig
from ccs_pose.sim.simulate import frames_alone

from drawing import PICKED_UNDER_THIS_OPENCV

INTR = Intrinsics(700.0, 700.0, 640.0, 360.0)
R = rotation_from_euler_deg(6.0, -4.0, 2.0)
T = np.array([8.0, -5.0, 340.0])
CIDS = [ids[0] for ids in CENTRE_SOURCES]


def _seen(shift_px: dict[int, float], seed: int = 3) -> np.ndarray:
    """The eight centres where the pose images them, with 0.1 px of noise and some shifted sideways."""
    import cv2

    uv = reprojection(CENTRES_MM, cv2.Rodrigues(R)[0], T, INTR)
    uv += np.random.default_rng(seed).normal(0.0, 0.1, uv.shape)
    for j, px in shift_px.items():
        uv[j, 0] += px
    return uv


def _at_truth(uv: np.ndarray, sigma: np.ndarray | None) -> int | None:
    import cv2

    return standing_out_at(uv, CENTRES_MM, INTR, cv2.Rodrigues(R)[0], T, CIDS, sigma, Params())


def test_a_centre_three_pixels_off_stands_out_at_the_right_pose_and_none_without_one():
    assert _at_truth(_seen({}), None) is None
    for j in range(8):
        assert _at_truth(_seen({j: 3.0}), None) == j


def test_a_centre_is_judged_in_its_own_scatter():
    # a dark pin's blob said to scatter ten times as much as the crisp rims is not dropped for 3 px ...
    sigma = np.full(8, 0.2)
    sigma[1] = 2.0
    assert _at_truth(_seen({1: 3.0}), sigma) is None
    # ... but a crisp rim 3 px off is, beside it
    assert _at_truth(_seen({1: 1.0, 4: 3.0}), sigma) == 4
    # below the rule's floor (outlier_min_px) nothing stands out, however tight the rest
    assert _at_truth(_seen({2: 0.6}, seed=5), None) is None


def test_a_wide_view_whose_wrong_sleeve_pnp_hid_in_its_tilt_comes_out_right_once_the_plane_fixed_the_tilt():
    """Frame 93 of ``ccs-viz simulate --frames 104 --seed 2933 --boxes always --distance 250:600 --angles 22``
    over the 13 families (``real``, daylight, 504 mm): sleeve 7's centre is off, PnP shares its error out
    over a tilt the plane then takes back, and the roll keeps it: 1.6° off, trusted."""
    cfg = dataclasses.replace(SceneConfig(), distance_mm=(250.0, 600.0), max_angle_deg=22.0)
    frame = next(frames_alone(104, 2933, [93], ("real",), cfg))
    old = run(frame, Params(outliers_at_fused_pose=0))
    if PICKED_UNDER_THIS_OPENCV:  # the premise
        assert old.ok and rotation_angle_deg(old.pose.R, frame.truth.R) > 1.2
    tr = run(frame, Params(outliers_at_fused_pose=1))
    assert not tr.ok or rotation_angle_deg(tr.pose.R, frame.truth.R) < GROSS_DEG
    if PICKED_UNDER_THIS_OPENCV:
        assert tr.ok and rotation_angle_deg(tr.pose.R, frame.truth.R) < 0.5 and 7 in tr.notes["dropped_outliers"]
