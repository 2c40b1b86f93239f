"""With the upper box alone and neither DC bore found, a look trusted from the boxes is held against
the box's other turns (``Params.upper_box_rivals``): a roll guessed a dozen degrees off can find the
pins and sleeves on other features within their σ, and the face plane does not see the roll."""

from ccs_pose.params import BEFORE_THEY_EXISTED, Params

F13 = ("default", "chamfer0", "chamfer1", "chamfer2", "tolerance", "housing", "material", "exposure", "dark",
       "processing", "real", "distortion", "video")


def test_recordings_before_the_switch_replay_without_it():
    assert Params().upper_box_rivals == 1
    assert BEFORE_THEY_EXISTED["upper_box_rivals"] == 0
    assert Params.from_recorded("{}").upper_box_rivals == 0


def test_a_roll_twelve_degrees_off_found_on_other_features_is_not_trusted():
    """Frame 123 of ``simulate --seed 3903 --frames 208`` with the 13 families (tolerance, glare),
    upper box alone: the socket is rolled 13.2°; the look from the box at roll 0 finds all eight
    centres on other features (the DC pins' shadows, the sleeves' flanks), χ² 19 on 10 dof, and the
    face plane agrees; a turn of the box reads a pose 13° from it on as many."""
    from ccs_pose.sim.simulate import frames_alone
    from ccs_viz.commands.eval import _as_if

    from drawing import assert_rule_untrusts_a_gross_pose

    frame = _as_if(next(frames_alone(208, 3903, [123], F13)), True, False)
    assert_rule_untrusts_a_gross_pose(frame, "another look read the circles as a pose", upper_box_rivals=0)
