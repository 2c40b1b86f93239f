"""PnP weighing each centre by its own σ: in the dark, where a frame's centres range from edge fits
to pins' blobs and faint rims, the weighted pose is closer to the truth; a lit frame's stays put."""

from __future__ import annotations

import cv2
import numpy as np

from ccs_pose import Params, run
from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.model import CENTRES_MM
from ccs_pose.pose import pose_covariance, weighted_lm
from ccs_pose.sim import render
from ccs_pose.sim.trajectory import AIM_MM
from ccs_pose.sim.variants import draw_variant

DARK_FRAMES = 10


def _dark_frame(k: int):
    rng = np.random.default_rng([19, 7, k])
    R = rotation_from_euler_deg(*rng.uniform(-10, 10, 3))
    t = np.array([*rng.uniform(-15, 15, 2), rng.uniform(220, 380)]) - R @ AIM_MM
    return render(R, t, "dark", [19, 7, k], variant=draw_variant("dark", np.random.default_rng([19, 7, k, 1]), True))


def _error_mm(tr, frame) -> float:
    return float(np.linalg.norm(np.asarray(tr.pose.t_mm) - frame.truth.t_mm)) if tr.pose is not None else np.inf


def test_dark_frames_weighted_pose_is_closer_to_the_truth():
    flat, weighed = [], []
    for k in range(DARK_FRAMES):
        frame = _dark_frame(k)
        a, b = run(frame, Params(weigh_centres=0)), run(frame, Params())
        assert b.pose is not None, k
        if a.pose is not None:
            flat.append(_error_mm(a, frame))
            weighed.append(_error_mm(b, frame))
    assert len(flat) >= DARK_FRAMES - 1
    flat, weighed = np.array(flat), np.array(weighed)
    assert np.median(weighed) < 0.9 * np.median(flat), (flat, weighed)  # most frames, not one gross one
    assert np.mean(weighed < flat) >= 0.6, (flat, weighed)
    assert np.sqrt(np.mean(weighed ** 2)) < np.sqrt(np.mean(flat ** 2)), (flat, weighed)


def test_a_lit_frame_keeps_its_pose():
    R = rotation_from_euler_deg(-3.0, 5.0, -2.0)
    frame = render(R, np.array([0.0, 0.0, 300.0]) - R @ AIM_MM, "daylight", 4)
    a, b = run(frame, Params(weigh_centres=0)), run(frame, Params())
    assert a.pose is not None and b.pose is not None and b.n_points == a.n_points
    assert np.linalg.norm(b.pose.t_mm - a.pose.t_mm) < 0.1
    assert rotation_angle_deg(a.pose.R, b.pose.R) < 0.05
    assert np.linalg.norm(b.pose.t_mm - frame.truth.t_mm) < 1.0


def _eight_centres(noise_px: float, seed: int):
    intr = Intrinsics(900.0, 900.0, 640.0, 360.0)
    obj = CENTRES_MM.copy().reshape(-1, 3)
    r0, t0 = np.array([0.1, -0.2, 0.05]), np.array([5.0, -3.0, 350.0])
    p, _ = cv2.projectPoints(obj, r0, t0, intr.K, intr.dist_array)
    uv = p.reshape(-1, 2) + np.random.default_rng(seed).normal(0, noise_px, (8, 2))
    return intr, obj, uv, r0, t0


def test_a_centre_said_to_be_far_off_does_not_move_the_pose():
    intr, obj, uv, r0, t0 = _eight_centres(0.05, 3)
    uv[2] += (6.0, -4.0)  # one centre pixels off, and said to be
    sigma = np.full(8, 0.1)
    sigma[2] = 50.0
    keep = [j for j in range(8) if j != 2]
    r, t = weighted_lm(uv, obj, intr, r0 + 0.02, t0 + 2.0, sigma)
    _, t7 = weighted_lm(uv[keep], obj[keep], intr, r0 + 0.02, t0 + 2.0, sigma[keep])  # as if not measured
    assert np.linalg.norm(t - t7) < 0.05
    _, t_eq = weighted_lm(uv, obj, intr, r0 + 0.02, t0 + 2.0, np.full(8, 0.1))
    assert np.linalg.norm(t_eq - t7) > 1.0  # weighed alike, it drags the pose
    # the covariance knows that centre adds nothing: as with the other seven alone
    cov = pose_covariance(uv, obj, intr, r, t, sigma_floor_px=0.05, sigma_px=sigma)
    seven = pose_covariance(uv[keep], obj[keep], intr, r, t, sigma_floor_px=0.05, sigma_px=sigma[keep])
    assert np.allclose(np.sqrt(np.diag(cov)), np.sqrt(np.diag(seven)), rtol=0.05)
