"""With the upper box alone the roll is the pattern's own guess: the face plane fixes the tilt, and on
a dark crop the DC pins' fits, made where that guess put them, fitted a pose 5-10° off in roll within
their σ. The roll is read again from the pins' glows in windows wide enough not to depend on it
(``robust.roll``, ``Params.free_roll_false_alarm``), and the plane-vs-PnP gate no longer widens
with PnP's σ alone (``Params.plane_gate_bounded``)."""

import math

import cv2
import numpy as np
import pytest

from ccs_pose import Params
from ccs_pose.params import BEFORE_THEY_EXISTED
from ccs_pose.robust import roll, trust
from ccs_pose.robust.state import PlaneFusion

FAMILIES = ("default", "chamfer0", "chamfer1", "chamfer2", "tolerance", "housing", "material", "exposure", "dark",
            "processing", "real", "distortion", "stereo")
"""Seed 3301's set (/work/data/31G/s3301: 208 frames, boxes always), the one this was tuned on."""


def _plane(pnp_sigma_deg: float, sigma_deg: float, gap_deg: float) -> PlaneFusion:
    return PlaneFusion([0.0, 0.0, 1.0], 400, 300, 2.0, sigma_deg, pnp_sigma_deg, gap_deg, 0.1, True, gap_deg, 0.3)


def test_the_gate_widens_with_pnps_sigma_no_further_than_the_planes_own_bound():
    # fresh157's 0394 with the upper box alone: PnP's tilt 11.6° off the plane's, PnP's σ 4.1°, the plane's 0.8°
    far = _plane(4.06, 0.80, 11.6)
    assert trust._plane_disagreement_limit(far, 6.0, 3.0) > far.disagreement_deg  # unbounded: it passed
    bounded = trust._plane_disagreement_limit(far, 6.0, 3.0, bounded=1)
    assert bounded == pytest.approx(6.0 + 3.0 * 0.80)
    assert bounded < far.disagreement_deg
    near = _plane(1.0, 0.3, 2.0)  # a lit crop: the gate is the degrees, either way
    assert trust._plane_disagreement_limit(near, 6.0, 3.0, bounded=1) == trust._plane_disagreement_limit(near, 6.0,
                                                                                                         3.0)
    some = _plane(2.2, 0.9, 6.5)  # PnP unsure by 2°: the gate still widens, up to the bound
    assert 6.0 < trust._plane_disagreement_limit(some, 6.0, 3.0, bounded=1) <= 6.0 + 3.0 * 0.9


def _judged_look(frame, monkeypatch):
    """The last look the robust method judged on ``frame`` (the reported one)."""
    from ccs_pose import run

    seen = []
    judge = trust.judge

    def keep(look, sol):
        seen.append(look)
        return judge(look, sol)

    monkeypatch.setattr(trust, "judge", keep)
    tr = run(frame, Params())
    return tr, seen[-1]


def _rolled(R: np.ndarray, t: np.ndarray, deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The pose turned by ``deg`` about the socket's axis through the shroud's centre (a roll the
    face plane does not see)."""
    from ccs_pose.model import CIRCLES

    a = math.radians(deg)
    Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    c = np.array([*CIRCLES[10].center_mm, 0.0])
    R2 = R @ Rz
    return cv2.Rodrigues(R2)[0], np.ravel(t) + R @ c - R2 @ c


@pytest.mark.parametrize("index", [2, 22])
def test_the_pins_glows_read_the_roll_free_of_the_pose_they_are_looked_for_from(index, monkeypatch):
    from ccs_pose.sim.simulate import frames_alone
    from ccs_viz.commands.eval import _as_if

    frame = _as_if(next(frames_alone(208, 3301, [index], FAMILIES)), True, False)  # dark, the upper box alone
    tr, look = _judged_look(frame, monkeypatch)
    assert roll.applies(look)
    R, t = np.asarray(frame.truth.R, float), np.asarray(frame.truth.t_mm, float)
    alpha = Params().free_roll_false_alarm
    at_truth = roll.free_roll(look, cv2.Rodrigues(R)[0], t)
    assert at_truth is not None and {3, 4} <= set(at_truth.glows)
    assert abs(at_truth.deg) < 3.0 * at_truth.sigma_deg
    assert not roll.doubts(look, cv2.Rodrigues(R)[0], t, alpha)
    for off in (-8.0, 6.0):  # the glows are where they are, wherever the pose puts their windows
        rvec, tvec = _rolled(R, t, off)
        free = roll.free_roll(look, rvec, tvec)
        assert free is not None
        assert free.deg == pytest.approx(-off, abs=max(1.5, 2.0 * free.sigma_deg))
        assert roll.doubts(look, rvec, tvec, alpha)


def test_the_switches_are_off_for_recordings_made_before_them():
    assert BEFORE_THEY_EXISTED["plane_gate_bounded"] == 0
    assert BEFORE_THEY_EXISTED["free_roll_false_alarm"] == 0.0
    with pytest.raises(ValueError):
        Params(free_roll_false_alarm=1.0)
