"""A pose from a noisy crop is not trusted without a face plane to check its tilt, nor one whose
distance the face plane contradicts beyond their noise with no ring depth to decide."""

import numpy as np
import pytest

from ccs_pose import Params, run
from ccs_pose.darkness import CLEAN_CNR
from ccs_pose.geometry import rotation_angle_deg

from drawing import PICKED_UNDER_THIS_OPENCV

# two denoised night frames (family `processing`, lighting `dark`) of `ccs-viz simulate --seed 1911
# --family processing --conditions dark --boxes always --distance 390:450`: frames 257, 348 and 466
_FRAMES = {
    257: ([[0.9772163703802477, -0.2014242173393575, 0.06690627870448274],
           [0.18559026209771518, 0.963868910971914, 0.1910836912881837],
           [-0.10297776495611094, -0.1743129574387509, 0.9792908519911744]],
          [-92.9729668521137, 8.746706491614585, 420.23385774116394]),
    466: ([[0.9697905843255294, 0.21682794528668295, 0.11176701076929328],
           [-0.18867153882636167, 0.9571356907159794, -0.21975968691854705],
           [-0.15462623642332113, 0.19203362127606804, 0.9691304428760654]],
          [42.12462768854079, 5.814414810447971, 395.55357055200477]),
    348: ([[0.9586460669286285, -0.20517135215848192, -0.19723700113247397],
           [0.224357549908228, 0.9712018591452555, 0.08019126256629415],
           [0.17510399242007116, -0.12112664878654711, 0.9770705843450064]],
          [-113.04986441871881, -93.18677763853378, 442.8579460206504]),
}


CLASSIFIED_AS_WRITTEN = {"dark_rim_statistics": 0, "dark_floor_by_cnr": 0, "rim_depth_mm": 1.7, "rim_depth_by_cells": 0}
"""The crop's darkness read as when these tests were written: the rims' statistics find these
frames dark, where the dark crop's rules untrust them before the rules tested here are reached;
and the rims' edge depth assumed and measured as then (1.7 mm, fitted to the renderer, now the
socket model's; the ring top needed 80 samples, where now the few a dark frame keeps can show
the circles' distance wrong before the rules tested here are asked)."""
PICKED_UNDER = {"rim_depth_mm": 1.7, "rim_depth_by_cells": 0, "face_textureless_bias_mm": 0.0, "dark_dc_ring_sigma": 0}
"""The rims' edge depth the far-off frames were picked under, as above, and the dark face plane's and
DC pin rings' σ as then, from their residuals alone: with the pins' rings held to their light from
one side (``dark_dc_ring_sigma``) PnP weighs them less and frame 114's pose is 0.5 mm off, with no
hole for the rule tested here to close."""


def _frame(i: int):
    from ccs_pose.sim import render
    from ccs_pose.sim.variants import draw_variant

    R, t = (np.array(v, dtype=np.float64) for v in _FRAMES[i])
    variant = draw_variant("processing", np.random.default_rng([1911, i, 0xFA]), True)
    return render(R, t, "dark", [1911, i], name=f"{i:04d}", index=i, variant=variant)


@pytest.mark.parametrize("i", [257, 466])
def test_a_noisy_crop_without_a_face_plane_gives_no_trusted_pose(i, monkeypatch):
    """On these frames the face has too few valid depth samples for a plane, and the crop is noisy
    (CNR 2-3: above the dark limit, below CLEAN_CNR). With the relative edge limit let onto noisy
    crops again (the entry point commit 2146d74 closed), three wrong circles agree on a pose 24-42°
    off, at a reprojection under a pixel and a rotation σ under 2°: PnP alone cannot see it. Such
    a pose is reported untrusted, saying why; without the rule it was trusted."""
    from ccs_pose.robust import measure

    monkeypatch.setattr(measure, "_soft_not_noisy", lambda d: d is None or not d.dark)
    frame = _frame(i)
    old = run(frame, Params(noisy_needs_face_plane=0, max_position_sigma_mm=0.0, no_plane_false_alarm=0.0,
                            **CLASSIFIED_AS_WRITTEN))
    hole = old.ok and rotation_angle_deg(old.pose.R, frame.truth.R) > 10.0
    assert hole or not PICKED_UNDER_THIS_OPENCV, old.reason
    now = run(frame, Params())  # the rims' statistics find it dark: the dark crop's rules
    assert not (now.ok and rotation_angle_deg(now.pose.R, frame.truth.R) > 5.0)
    tr = run(frame, Params(**CLASSIFIED_AS_WRITTEN))
    assert not (tr.ok and rotation_angle_deg(tr.pose.R, frame.truth.R) > 5.0)
    if hole:
        assert not tr.ok and tr.failure == "untrusted", tr.status
        assert "not clear of its noise" in tr.reason and "no face plane" in tr.reason, tr.reason
        assert f"< {CLEAN_CNR:g}" in tr.reason


def test_a_distance_the_face_plane_contradicts_is_not_trusted_without_the_ring_top():
    """Frame 348: three of six centres wrong put the socket 15 mm too far, at a reprojection of
    0.4 px and a tilt the face plane agrees with. The plane's distance is right, 15 mm nearer:
    beyond three σ of the two, so the fusion left it out, and the ring top had too few depth
    samples to check either. Two measurements of one distance beyond their noise: untrusted."""
    frame = _frame(348)
    old = run(frame, Params(gated_distance_needs_ring=0, max_position_sigma_mm=0.0, **CLASSIFIED_AS_WRITTEN))
    hole = old.ok and np.linalg.norm(old.pose.t_mm - frame.truth.t_mm) > 10.0
    assert hole or not PICKED_UNDER_THIS_OPENCV, old.reason
    now = run(frame, Params())
    assert not (now.ok and np.linalg.norm(now.pose.t_mm - frame.truth.t_mm) > 10.0)
    tr = run(frame, Params(**CLASSIFIED_AS_WRITTEN))
    assert not (tr.ok and np.linalg.norm(tr.pose.t_mm - frame.truth.t_mm) > 10.0)
    if hole:
        assert not tr.ok and tr.failure == "untrusted", tr.status
        assert "face plane's distance differs" in tr.reason and "ring top" in tr.reason, tr.reason


# two night frames of `ccs-viz simulate --seed 43 --boxes always` (families chamfer1, tolerance; lighting
# dark; rim CNR 0.2-0.4), found in the final evaluation of the session that added the rule
_FAR_OFF = {
    114: ("chamfer1", [[0.9944243402452162, 0.09526328917558648, 0.045223193864600324],
           [-0.08079572762346059, 0.9638795430542022, -0.25378785802204573],
           [-0.06776637754566937, 0.24871898242207216, 0.9662021454422811]],
          [-5.2802026113436265, 28.952532278752358, 353.3239966865493]),
    122: ("tolerance", [[0.9921503378433446, 0.050032549851409015, -0.11460563281402596],
           [-0.027855889252988625, 0.9818700801035005, 0.18749718726282422],
           [0.12190880424014627, -0.18283295587205173, 0.9755564328606655]],
          [-99.34377441876603, -7.723800459864361, 315.9476016190675]),
}


@pytest.mark.parametrize("i", sorted(_FAR_OFF))
def test_a_pose_unsure_of_its_distance_by_millimetres_is_not_trusted(i):
    """The dark face's plane gives a tilt but its distance is not fused; the pose rests on pin blobs
    along the line of sight and says it is unsure there by 2-5 mm (1σ). It is that far off
    (3.8-4.8 mm): a plug needs a millimetre or two, so the pose is untrusted, saying why."""
    from ccs_pose.sim import render
    from ccs_pose.sim.variants import draw_variant

    family, R, t = _FAR_OFF[i]
    R, t = np.array(R, dtype=np.float64), np.array(t, dtype=np.float64)
    frame = render(R, t, "dark", [43, i], name=f"{i:04d}", index=i,
                   variant=draw_variant(family, np.random.default_rng([43, i, 0xFA]), True))
    old = run(frame, Params(max_position_sigma_mm=0.0, **PICKED_UNDER))
    hole = old.ok and np.linalg.norm(old.pose.t_mm - t) > 3.0
    assert hole or not PICKED_UNDER_THIS_OPENCV, old.reason
    tr = run(frame, Params(**PICKED_UNDER))
    assert not (tr.ok and np.linalg.norm(tr.pose.t_mm - t) > 3.0)
    now = run(frame, Params())
    assert not (now.ok and np.linalg.norm(now.pose.t_mm - t) > 3.0)
    if hole:
        assert not tr.ok and "position uncertain by" in tr.reason, tr.reason
