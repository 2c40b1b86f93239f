"""The tracked pose predicts its own look only (``Params.prior_own_look``): after the socket jumped,
the tracker coasts on the old pose for a few frames, and a look from the boxes that read the old pose
again found nothing, frame after frame; the boxes' own guess finds the circles as the frame alone does."""

from __future__ import annotations

import numpy as np

from ccs_pose import run
from ccs_pose.params import BEFORE_THEY_EXISTED, Params
from ccs_pose.sim.config import SceneConfig
from ccs_pose.sim.simulate import STILL_HOLD, _frame
from ccs_pose.sim.trajectory import still_holds
from ccs_pose.track import Prior

from drawing import PICKED_UNDER_THIS_OPENCV

SEED = 4205
"""``ccs-viz simulate --trajectory still --seed 4205`` with the 13 families of ``bench stack --family all``."""


def _hold_start() -> tuple:
    """Frame 181 (hold 6: chamfer0, dark; the hold's second frame) and the pose of hold 5 before it."""
    cfg = SceneConfig()
    poses = still_holds(182, np.random.default_rng([SEED, 0x7A1]), STILL_HOLD, distance_mm=cfg.distance_mm,
                        max_angle_deg=cfg.max_angle_deg, intrinsics=cfg.intrinsics, width=cfg.width,
                        height=cfg.height)
    frame = _frame(181, poses[181], SEED, cfg, ("default", "chamfer0"), True, "0181", 181 // STILL_HOLD)
    return frame, Prior(*poses[179])


def test_recordings_before_the_switch_replay_without_it():
    assert Params().prior_own_look == 1 and BEFORE_THEY_EXISTED["prior_own_look"] == 0
    assert Params.from_recorded("{}").prior_own_look == 0


def test_a_stale_tracked_pose_does_not_hide_the_circles_the_boxes_show():
    frame, stale = _hold_start()
    assert frame.truth.condition == "dark"
    alone = run(frame, Params())
    now = run(frame, Params(), stale)
    assert now.n_points == alone.n_points >= 6  # as the frame alone: the stale pose's look failed, the boxes found them
    before = run(frame, Params(prior_own_look=0), stale)
    if PICKED_UNDER_THIS_OPENCV:
        assert before.n_points < 4, before.reason  # the failure the rule removes
