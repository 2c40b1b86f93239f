"""The rims' edge depth as an unknown of PnP with the socket model's prior, beside the DC pins' tip
depth with theirs: told apart by a pin's parallax in a steep view, left at the priors where the
rims alone cannot tell it."""

from __future__ import annotations

import cv2
import numpy as np

from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.model import CENTRES_MM
from ccs_pose.pose import weighted_lm_fit, weighted_lm_fit_depth

INTR = Intrinsics(fx=700.0, fy=700.0, cx=640.0, cy=360.0)
SIGMA_PX = 0.2


def _scene(tilt_deg: float, rim_mm: float, pin: bool, seed: int):
    """A socket 300 mm away tilted by ``tilt_deg``: its rims' centres at ``rim_mm`` below the face,
    the first DC centre a pin's tip at 5 mm (``pin``), each imaged with σ = SIGMA_PX noise."""
    R = rotation_from_euler_deg(0.0, tilt_deg, 0.3 * tilt_deg)
    t = np.array([10.0, -5.0, 300.0])
    obj = CENTRES_MM.copy()
    obj[:, 2] = rim_mm
    group = np.zeros(len(obj), np.int64)
    if pin:
        obj[0, 2], group[0] = 5.0, 1
    uv, _ = cv2.projectPoints(obj.reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t.reshape(3, 1), INTR.K, INTR.dist_array)
    uv = uv.reshape(-1, 2) + np.random.default_rng(seed).normal(0.0, SIGMA_PX, (len(obj), 2))
    assumed = obj.copy()
    assumed[group == 0, 2] = 1.0  # the socket model's middle
    return R, t, uv, assumed, group


def _start(R, t):
    return cv2.Rodrigues(R @ rotation_from_euler_deg(0.5, -0.5, 0.3))[0].ravel(), t + np.array([0.5, -0.5, 2.0])


PRIORS = np.array([1.0, 1.0])


def test_a_steep_view_tells_the_rims_depth_from_the_pins_and_turns_less():
    err_fixed, err_fit, apart = [], [], []
    for seed in range(20):
        R, t, uv, obj, group = _scene(22.0, 1.8, True, seed)
        r0, t0 = _start(R, t)
        sig = np.full(len(uv), SIGMA_PX)
        rf, _, _, _ = weighted_lm_fit(uv, obj, INTR, r0, t0, sig)
        rd, _, d, s, _, _ = weighted_lm_fit_depth(uv, obj, INTR, r0, t0, sig, group, PRIORS)
        assert 0 < s[0] < 1.0  # the pin tells more than the prior alone
        err_fixed.append(rotation_angle_deg(cv2.Rodrigues(rf)[0], R))
        err_fit.append(rotation_angle_deg(cv2.Rodrigues(rd)[0], R))
        apart.append(d[0] - d[1])
    # rims 1.8 mm deep where 1.0 was assumed, the pin where it was: 0.8 mm apart, split by the priors
    assert abs(np.mean(apart) - 0.8) < 0.25, np.mean(apart)
    assert np.sqrt(np.mean(np.square(err_fit))) < 0.8 * np.sqrt(np.mean(np.square(err_fixed)))


def test_rims_alone_keep_the_prior_and_the_pose():
    R, t, uv, obj, group = _scene(15.0, 1.0, False, 3)
    r0, t0 = _start(R, t)
    sig = np.full(len(uv), SIGMA_PX)
    rf, tf, _, _ = weighted_lm_fit(uv, obj, INTR, r0, t0, sig)
    rd, td, d, s, _, _ = weighted_lm_fit_depth(uv, obj, INTR, r0, t0, sig, group, PRIORS)
    # the depth is the distance's: only the priors hold it (the pins' unknown has no points at all)
    assert np.all(np.abs(d) < 1e-6) and np.all(np.abs(s - 1.0) < 1e-3)
    assert rotation_angle_deg(cv2.Rodrigues(rf)[0], cv2.Rodrigues(rd)[0]) < 1e-3
    assert np.linalg.norm(td - tf) < 1e-2


def test_depths_no_socket_has_are_not_kept():
    """A rim's edge above the face or below its rounding's foot, or a pin's tip beyond its tolerance,
    is no socket's: the fit that put it there is not taken (the depths stay the model's)."""
    from ccs_pose import Params
    from ccs_pose.robust.solve import _socket_depths

    p = Params()
    assert _socket_depths(np.array([0.8, -0.8]), p)
    assert not _socket_depths(np.array([-1.3, 0.0]), p)  # the rims' edge 0.3 mm above the face
    assert not _socket_depths(np.array([1.2, 0.0]), p)  # 2.2 mm deep: past any rounding of 0-2 mm
    assert not _socket_depths(np.array([0.0, 1.5]), p)  # a pin's tip 6.5 mm deep
