"""tools/rot_budget.py: a frame's rotation error split into roll about the face normal and tilt, held
against the σ the pose claims; a circle's edge depth read from its centre's errors across views."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from ccs_pose import run
from ccs_pose.geometry import R_from_rvec, rvec_from_R
from ccs_pose.params import Params

from drawing import draw_socket

_SPEC = importlib.util.spec_from_file_location("rot_budget", Path(__file__).parents[1] / "tools" / "rot_budget.py")
rb = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(rb)


@pytest.fixture(scope="module")
def drawn():
    frame = draw_socket(9.0, -7.0, 4.0, t=(25.0, -15.0, 340.0))
    tr = run(frame, Params())
    assert tr.ok and tr.pose is not None
    return frame, tr


def _truth_off_by(tr, w_deg):
    """A truth from which the trace's pose is turned by the socket-frame rotation vector ``w_deg``."""
    R_true = np.asarray(tr.pose.R) @ R_from_rvec(np.radians(np.asarray(w_deg, float))).T  # R = R_true exp(w)
    return {"R": R_true.tolist(), "t_mm": np.ravel(tr.pose.t_mm).tolist()}


@pytest.mark.parametrize("w", [(0.0, 0.0, 0.4), (0.5, 0.0, 0.0), (0.0, -0.3, 0.2)])
def test_a_turn_about_the_face_normal_reads_as_roll_and_one_about_the_face_as_tilt(drawn, w):
    frame, tr = drawn
    out = rb.frame_budget(tr, _truth_off_by(tr, w), frame.intrinsics)
    assert out["roll"] == pytest.approx(w[2], abs=1e-6)
    assert out["tilt"] == pytest.approx(list(w[:2]), abs=1e-6)
    assert out["whole"] == pytest.approx(math.sqrt(sum(x * x for x in w)), abs=1e-6)


def test_the_claimed_roll_sigma_is_the_spread_of_turns_the_rvec_covariance_gives(drawn):
    """The trace's covariance is of the camera-side rvec; carried to the socket frame, its roll σ is what
    sampling that covariance gives about the face normal."""
    _, tr = drawn
    rvec = rvec_from_R(np.asarray(tr.pose.R)).ravel()
    C = np.asarray(tr.pose.covariance)[:3, :3]
    A = rb.rvec_to_socket(rvec)
    claim = rb._claim(A @ C @ A.T, np.zeros(3))
    rng = np.random.default_rng(5)
    R0 = R_from_rvec(rvec)
    turns = np.array([rb.rot_log(R0.T @ R_from_rvec(rvec + d)) for d in rng.multivariate_normal(np.zeros(3), C, 4000)])
    assert math.degrees(turns[:, 2].std()) == pytest.approx(claim["roll_sigma"], rel=0.05)
    assert claim["roll_sigma"] < claim["tilt_sigma"]  # eight centres across the face pin the roll, not the tilt


def test_a_centre_error_at_the_true_pose_is_what_the_trace_measured_against_the_truth(drawn):
    frame, tr = drawn
    out = rb.frame_budget(tr, _truth_off_by(tr, (0.0, 0.0, 0.0)), frame.intrinsics)
    assert set(out["circles"]) == {str(c) for c in rb.row_circles(tr)}
    e = np.array([out["circles"][str(c)]["e_px"] for c in rb.row_circles(tr)])
    # at its own pose the trace's centres miss only by their residuals: tenths of a pixel on a clean drawing
    assert np.abs(e).max() < 0.5
    # the roll the circles put into PnP sums to PnP's linearised roll
    shares = sum(v["roll_share"] for v in out["circles"].values())
    assert shares == pytest.approx(out["pnp_linear"]["roll"], abs=1e-3)


def test_an_edge_seen_deeper_than_its_object_point_is_read_from_the_parallax_across_views():
    rng = np.random.default_rng(11)
    depth, offset = 0.3, np.array([0.02, -0.05])
    rows = []
    for _ in range(200):
        d = np.array([rng.uniform(-120, 120), rng.uniform(-120, 120), -rng.uniform(250, 450)])
        e = offset - depth * d[:2] / d[2] + rng.normal(0, 0.03, 2)
        rows.append((e, d))
    est, se = rb.seen_depth(rows)
    assert abs(est - depth) < 3 * se and se < 0.05


def test_no_dataset_is_one_line_and_exit_2(capsys):
    assert rb.main([]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0


def test_a_missing_dataset_is_one_line_and_exit_2(capsys, tmp_path):
    assert rb.main([str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rot_budget: error:") and "calibration" in err and err.count("\n") == 0


def test_the_tables_name_roll_and_tilt_and_every_grouping(drawn, tmp_path):
    frame, tr = drawn
    rec = {"name": "0000", "family": "default", "condition": "led", "rim_cnr": 5.0, "distance_mm": 340.0,
           "status": "ok", "failure": None, "plane": False, "n_points": tr.n_points, "plane_sigma_deg": None,
           "centres": sorted(tr.centre_ids), "camera_socket_mm": [0.0, 0.0, -340.0],
           **rb.frame_budget(tr, _truth_off_by(tr, (0.1, 0.0, 0.2)), frame.intrinsics)}
    text = rb.report([rec], {"default"}, ["family", "cnr", "distance", "plane", "centres"])
    assert "roll" in text and "tilt" in text and "-- by centres" in text and "CNR>=3" in text


def test_averaging_a_still_holds_poses_shrinks_the_noise_and_keeps_the_bias():
    """Tilt errors independent frame to frame halve over 4 frames; a roll each hold keeps does not."""
    rng = np.random.default_rng(3)
    recs = []
    for h in range(40):
        bias = rng.choice([-0.1, 0.1])
        for _ in range(8):
            recs.append({"camera_socket_mm": [float(h), 0.0, -300.0], "roll": bias,
                         "tilt": rng.normal(0.0, 0.3, 2).tolist()})
    hs = rb.holds(recs)
    assert len(hs) == 40
    one, four = rb.window_errors(hs, 1), rb.window_errors(hs, 4)
    assert four["n"] == 80
    assert four["tilt"] == pytest.approx(one["tilt"] / 2, rel=0.15)
    assert four["roll"] == pytest.approx(one["roll"], rel=1e-9) == pytest.approx(0.1)
