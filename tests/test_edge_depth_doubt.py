"""Without depth the circles fix the plane the rims' edges lie in, not the face: the pose's σ says so."""

from __future__ import annotations

import dataclasses

import numpy as np

from ccs_pose import Params, run

from drawing import draw_socket


def test_a_pose_without_depth_is_doubted_along_the_sockets_axis_by_the_rims_edge_depth():
    frame = dataclasses.replace(draw_socket(15.0, -12.0, 2.0, t=(0.0, -10.0, 250.0), seed=3), depth_mm=None)
    p = Params(rim_depth_mm=0.0, pin_depth_mm=0.0)  # drawn discs: flat
    doubted, alone = run(frame, p), run(frame, p.replace(no_depth_edge_doubt=0))
    assert doubted.ok and alone.ok
    assert np.allclose(doubted.pose.t_mm, alone.pose.t_mm)  # the same pose, only its σ differs
    axis = doubted.pose.R[:, 2]
    along = [float(np.sqrt(axis @ np.asarray(tr.pose.covariance)[3:, 3:] @ axis)) for tr in (doubted, alone)]
    assert along[1] < 0.5 * p.rim_depth_prior_sigma_mm <= along[0]
    assert Params.from_recorded('{"method": "robust"}').no_depth_edge_doubt == 0  # older recordings as they ran
