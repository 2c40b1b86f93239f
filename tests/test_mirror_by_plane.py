"""A planar pattern seen a few degrees off its axis fits its centres nearly as well tilted either
way; the face plane tells the two apart (``fuse.fused``, ``Params.mirror_by_plane``, off by
default). Frame 43 of
``ccs-viz simulate --frames 208 --seed 2811 --boxes always --distance 250:600 --angles 22`` over the
13 families (``real``, glare, 570 mm): PnP took IPPE's mirrored tilt, 12.9° off, the plane's normal
was 1.1° off, and the fusion, trusting PnP's tilt by its σ, stopped 5.6° off, trusted."""

import dataclasses

import numpy as np
import pytest

from ccs_pose import Params, run
from ccs_pose.geometry import R_from_rvec, rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.sim import SceneConfig
from ccs_pose.sim.simulate import frames_alone

from drawing import PICKED_UNDER_THIS_OPENCV, trusted_gross


def _wide_frame(i: int, family: str):
    cfg = dataclasses.replace(SceneConfig(), distance_mm=(250.0, 600.0), max_angle_deg=22.0)
    return next(frames_alone(208, 2811, [i], (family,), cfg))


def test_the_mirrored_tilt_the_face_plane_rules_out_is_not_fused_into_a_trusted_gross_pose():
    frame = _wide_frame(43, "real")
    old = run(frame, Params(mirror_by_plane=0))
    if PICKED_UNDER_THIS_OPENCV:  # the premise: PnP's branch fused, trusted, a gross failure
        assert trusted_gross(old, frame)
    tr = run(frame, Params(mirror_by_plane=1))
    assert not tr.ok or rotation_angle_deg(tr.pose.R, frame.truth.R) < 2.5
    if PICKED_UNDER_THIS_OPENCV:
        assert tr.ok and tr.notes["mirrored_by_plane"][0] > 3.0 >= tr.notes["mirrored_by_plane"][1]


def test_the_tilt_gap_is_measured_in_the_sigma_of_pnp_and_the_plane_together():
    from types import SimpleNamespace

    from ccs_pose.robust.fuse import tilt_gap_sigmas

    p = Params()
    R = rotation_from_euler_deg(8.0, -5.0, 30.0)
    t = np.array([10.0, -5.0, 350.0])
    s = np.radians(1.0)  # PnP's σ about every axis
    cov = np.diag([s**2] * 3 + [1.0] * 3)
    face_cov = np.zeros((3, 3))  # the plane claims none of its own: its σ is the floor alone
    floor = np.radians(p.depth_plane_sigma_floor_deg)
    both = np.hypot(s, floor)
    for k in (0.0, 2.0, 5.0):
        n = R_from_rvec(np.array([k * both, 0.0, 0.0])) @ R[:, 2]  # the plane's normal k σ away
        plane = SimpleNamespace(normal=n, normal_cov=face_cov, offset_sigma_mm=np.inf, face_centroid_mm=None)
        assert tilt_gap_sigmas(R, t, cov, plane, p) == pytest.approx(k, rel=0.02, abs=1e-6)
