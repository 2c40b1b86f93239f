"""A dim crop (lit, its contrast 2-6 noise σ) whose shroud no edge fit gives: placed by its step
integrated along the pose's ellipse, as a clear crop's is (``Params.dim_rims_by_step``), the step held
to the noise at the rims' scale."""

import pytest

from ccs_pose import Params
from ccs_pose.params import BEFORE_THEY_EXISTED
from ccs_pose.sim.simulate import frames_alone

from drawing import PICKED_UNDER_THIS_OPENCV, assert_more_centres_on_truth

FAMILIES = ("default", "chamfer1", "housing", "material", "exposure", "dark")
"""``ccs-viz simulate --frames 192 --seed 13 --boxes always`` with these families (the tuning set tune13)."""


def test_a_dim_crops_shroud_is_found_by_its_integrated_step_on_its_true_centre():
    """Frame 117 (dark family, daylight; crop CNR 3.6): the shroud's rim stands 12 σ clear on its true
    ellipse, yet no edge fit places it; by its step it is found within 3 px of its true centre, and no
    pose is lost or turned 0.3° further (frames 3 and 29, dim too: all 8 either way)."""
    assert_more_centres_on_truth(frames_alone(192, 13, (117, 3, 29), FAMILIES), Params(),
                                 Params(dim_rims_by_step=0), new_pose_within_deg=1.0, more=PICKED_UNDER_THIS_OPENCV)


def test_the_switch_is_validated_and_off_for_recordings_made_before_it():
    with pytest.raises(ValueError, match="dim_rims_by_step must be 0 or 1"):
        Params(dim_rims_by_step=2)
    assert BEFORE_THEY_EXISTED["dim_rims_by_step"] == 0
