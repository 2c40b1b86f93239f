"""Without a face plane (a camera without depth) nothing but the centres fixes the tilt: a pose
whose centres fit it worse than their σ allow, or whose mirrored IPPE solution fits them about as
well, is untrusted with its reason. Frames of `ccs-viz simulate --seed S --boxes always --distance
250:600 --angles 22` over the 13 families, run with their depth dropped (`eval --no-depth`)."""

import dataclasses
import math

import numpy as np
import pytest

from ccs_pose import Params, run
from ccs_pose.geometry import rotation_angle_deg
from ccs_pose.robust.trust import chi2_quantile

from drawing import PICKED_UNDER_THIS_OPENCV

# (seed, index): (family, lighting, R, t_mm)
_FRAMES = {
    (2611, 57): ("chamfer0", "daylight",
                 [[0.9988581699031521, 0.02904296311926692, 0.03793234386349649],
                  [-0.017650649789306413, 0.962164957706108, -0.27189529000043117],
                  [-0.044393816908899555, 0.27091530125789537, 0.9615789559701288]],
                 [213.0299357134158, -90.84414767655622, 595.1582568322383]),
    (2617, 263): ("default", "glare",
                  [[0.9255358542613907, 0.02416777506081122, -0.37788794784333585],
                   [-0.06224775255686232, 0.9940951649944358, -0.08888205801119202],
                   [0.3735085002757733, 0.10578620696147156, 0.9215751074320787]],
                  [104.49303870014873, 6.153000344075647, 291.6728025088571]),
    (2617, 251): ("real", "glare",
                  [[0.9330050604125669, 0.34231750481104184, 0.11099677087413284],
                   [-0.3451354913400028, 0.9385293110959521, 0.006650175279828842],
                   [-0.10189725149402806, -0.044513572241508426, 0.9937985168152862]],
                  [197.62694220256648, 32.906201440554085, 580.910611425456]),
}


def _frame(key):
    from ccs_pose.sim import render
    from ccs_pose.sim.variants import draw_variant

    seed, i = key
    family, lighting, R, t = _FRAMES[key]
    variant = draw_variant(family, np.random.default_rng([seed, i, 0xFA]), True)
    frame = render(np.array(R), np.array(t), lighting, [seed, i], name=f"{i:04d}", index=i, variant=variant)
    return dataclasses.replace(frame, depth_mm=None)


# the lit frames' edge measurement as these frames were picked under (since then it finds 2617/263's
# glare frame other centres, which fail the reprojection limit before this rule is asked), and the
# rims' edge depth then assumed (1.7 mm, fitted to the renderer; now the socket model's), with no
# rim placed by its integrated step (measure.rims_by_step: it too finds 2617/263 other centres), and
# no sleeve's σ holding a bright spot's core (measure._through_spot: 2617/251 is then untrusted first
# for its rotation σ alone)
_PICKED_UNDER = {"edge_rms_pose_false_alarm": 0.0, "edge_both_polarities": 0, "narrow_look_noise_threshold": 0,
                 "rim_depth_mm": 1.7, "lit_rims_by_step": 0, "spot_found_again": 0}


def _gross(tr, frame) -> bool:
    return tr.ok and (rotation_angle_deg(tr.pose.R, frame.truth.R) > 5.0
                      or np.linalg.norm(tr.pose.t_mm - frame.truth.t_mm) > 10.0)


@pytest.mark.parametrize(("key", "says"), [((2611, 57), "mirrored pose"), ((2617, 263), "beyond their σ"),
                                           ((2617, 251), "of a gross failure")])
def test_a_pose_only_its_centres_fixed_is_untrusted_when_they_cannot_tell(key, says):
    """2611/57, 595 mm, tilted 16°: IPPE's two tilts fit the eight centres alike (0.20 against
    0.21 px), and the one taken is 36° off at a rotation σ of 1.6°. 2617/263, glare: seven centres
    agree on a pose 12° and 12 mm off at a χ² of 98 on 8 dof. 2617/251, 581 mm: the pose says its
    rotation σ is 1.9°, so 3.3σ (a 0.001 chance) reach past a gross failure's 5°, and it is 7.6° and
    20 mm off. All three were trusted before the rule."""
    frame = _frame(key)
    old = run(frame, Params(no_plane_false_alarm=0.0, **_PICKED_UNDER))
    assert _gross(old, frame) or not PICKED_UNDER_THIS_OPENCV, old.reason
    tr = run(frame, Params(**_PICKED_UNDER))
    assert not _gross(tr, frame) and not _gross(run(frame, Params()), frame)
    if _gross(old, frame):
        assert not tr.ok and tr.failure == "untrusted", tr.status
        assert says in tr.reason and "no face plane" in tr.reason, tr.reason


def test_the_chi2_quantile_is_the_distributions():
    """Wilson–Hilferty against the χ² quantiles every table gives (0.999: 13.82 at 2 dof, 29.59 at 10)."""
    assert math.isclose(chi2_quantile(0.999, 2), 13.82, rel_tol=0.03)
    assert math.isclose(chi2_quantile(0.999, 10), 29.59, rel_tol=0.01)
    assert math.isclose(chi2_quantile(0.5, 6), 5.348, rel_tol=0.01)
