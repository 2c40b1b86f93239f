"""The orientation budget's first term: the robust solve on exact centres is exact, and the
perspective correction is what makes it so (``bench pose-budget``)."""

import numpy as np
import pytest

from ccs_pose import trace as T
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.params import Params
from ccs_pose.robust.predict import MODEL, circle_z
from ccs_viz.bench.pose_budget import socket_axes_deg, solve_on, summary_lines, truth_centres

from drawing import draw_socket

RIMS = (1, 2, 5, 6, 7, 8, 9, 10)


def _exact_fits(R: np.ndarray, t: np.ndarray, p: Params, K: np.ndarray) -> dict[int, T.EllipseFit]:
    """Every PnP rim as an edge fit on its circle's exact image-ellipse centre at the model's depth."""
    uv = truth_centres(R, t, K, RIMS, [circle_z(c, p) for c in RIMS])
    return {c: T.EllipseFit(-1, 200, tuple(uv[j]), (MODEL[c][2] * 2.0,) * 2, 0.0, None, None, None, 0.1, "edges")
            for j, c in enumerate(RIMS)}


POSES = [((12.0, -9.0, 5.0), (-40.0, 25.0, 430.0)), ((-14.0, 11.0, -8.0), (35.0, -20.0, 230.0))]


@pytest.mark.parametrize("angles, t", POSES)
def test_the_robust_solve_on_exact_centres_gives_the_true_pose_and_needs_its_perspective_correction(angles, t):
    p = Params()
    frame = draw_socket(*angles, t=t)
    R, t = rotation_from_euler_deg(*angles), np.asarray(t, float)
    fits = _exact_fits(R, t, p, frame.intrinsics.K)
    exact = solve_on(frame, p, fits)
    assert exact is not None
    assert rotation_angle_deg(exact[0], R) < 0.01 and np.linalg.norm(exact[1] - t) < 0.01
    uncorrected = solve_on(frame, p, fits, correct=False)
    assert uncorrected is not None
    # an ellipse's centre is not its circle's: uncorrected, a tilted off-axis pattern's pose is a tenth of a degree off
    assert rotation_angle_deg(uncorrected[0], R) > 0.05


def test_the_socket_axes_split_a_turn_about_the_socket_axis_from_its_tilts():
    R = rotation_from_euler_deg(10.0, -5.0, 20.0)
    roll = R @ rotation_from_euler_deg(0.0, 0.0, 0.4)  # turned about the socket's own z axis
    assert np.allclose(socket_axes_deg(roll, R), [0.0, 0.0, 0.4], atol=1e-9)
    tilt = R @ rotation_from_euler_deg(0.3, 0.0, 0.0)
    assert np.allclose(socket_axes_deg(tilt, R), [0.3, 0.0, 0.0], atol=1e-9)


def test_the_summary_names_every_term_and_band():
    from ccs_viz.bench.pose_budget import FrameBudget

    rows = [FrameBudget(250.0 + 100 * i, 15.0, np.array([0.1, -0.2, 0.05]), np.array([1.0, 0.5, 0.05]),
                        np.zeros(3), np.array([0.1, 0.1, 0.0]), 0.2, 0.25, 1.0, 1.1, np.array([0.1, -0.1, 0.3]),
                        {1: np.array([0.1, 0.2]), 5: np.array([-0.1, 0.0])}) for i in range(3)]
    text = "\n".join(summary_lines(rows))
    for term in ("the method's pose", "PnP alone", "exact centres, corrected", "not corrected", "distance mm 0-300",
                 "distance mm 380-inf", "rim CNR 10-20"):
        assert term in text
    assert "0.229" in text  # the method's whole-angle RMS: |(0.1, -0.2, 0.05)|


def test_bench_depth_smear_on_a_folder_that_is_no_dataset_ends_in_one_line(tmp_path):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "bench", "depth-smear",
                        str(tmp_path)], capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    missing = tmp_path / "calibration.json"
    assert p.stderr.strip().splitlines() == [f"ccs-viz: error: {missing}: calibration file missing"]


def test_a_covariance_of_the_rotation_vector_is_carried_to_the_socket_axes_it_reports_errors_in():
    from ccs_pose.geometry import R_from_rvec, rvec_from_R
    from ccs_viz.bench.pose_budget import socket_sigma_deg

    R = rotation_from_euler_deg(14.0, -9.0, 25.0)
    s = np.radians([0.2, 0.5, 0.1])  # σ about the socket's x, y, z
    rng = np.random.default_rng(3)
    turns = rng.normal(size=(4000, 3)) * s
    # the same turns as rotation vectors of the posed socket, R·exp(turn): their sample covariance
    rvecs = np.array([rvec_from_R(R @ R_from_rvec(w)) for w in turns])
    cov = np.zeros((6, 6))
    cov[:3, :3] = np.cov(rvecs.T)
    got = socket_sigma_deg(rvec_from_R(R), cov)
    assert got is not None and np.allclose(got, np.degrees(s), rtol=0.05)
    assert socket_sigma_deg(rvec_from_R(R), np.full((6, 6), np.inf)) is None


def test_the_groups_split_frames_with_a_wrong_correspondence_and_score_each_sigma():
    from ccs_viz.bench.pose_budget import FrameBudget, group_lines

    def row(wrong: bool, err: float) -> FrameBudget:
        return FrameBudget(300.0, 15.0, np.array([err, 0.0, 0.0]), np.array([2 * err, 0.0, 0.0]), None, None,
                           err, err / (2 ** 0.5), 2 * err, 2 * err, np.zeros(3), {1: np.zeros(2)}, family="real",
                           condition="led", n_centres=8, wrong=wrong, final_sigma=np.array([err, 1.0, 1.0]),
                           pnp_axes_sigma=np.array([err, 1.0, 1.0]))

    text = "\n".join(group_lines([row(False, 0.3), row(True, 2.0)]))
    assert "wrong correspondence no: n    1 |  0.300" in text
    assert "wrong correspondence yes: n    1 |  2.000" in text
    # each error is its σ on x and 0 on y: per-axis RMS of error/σ over the tilts is √½; the plane's claim is honest
    assert "||  0.71  0.00 |  1.41  0.00 |  1.00" in text


def test_the_ellipse_shape_tilt_and_the_bores_size_ratio_score_zero_on_the_truth_and_their_error_otherwise():
    from ccs_viz.bench.pose_budget import shape_tilts, size_ratio_yaw_deg, truth_axes

    p = Params()
    R, t = rotation_from_euler_deg(12.0, -9.0, 5.0), np.array([-40.0, 25.0, 430.0])
    K = np.array([[700.0, 0.0, 640.0], [0.0, 700.0, 360.0], [0.0, 0.0, 1.0]])
    tr = T.Trace(frame="x", params=p)
    for j, c in enumerate((10, 1, 2)):
        A, B = truth_axes(R, t, K, c, circle_z(c, p))
        tr.fits.append(T.EllipseFit(-1, 200, (0.0, 0.0), (A, B), 0.0, None, None, None, 0.1, "edges"))
        tr.circles[c] = j
    tilts = shape_tilts(tr, R, t, K, p)
    assert set(tilts) == {10, 1, 2}
    # the pose turns the face 15 deg, and the circles lie off the optical axis: seen 16-21 deg off theirs
    assert all(abs(e) < 1e-3 and 12.0 < true < 25.0 for e, true in tilts.values())
    assert abs(size_ratio_yaw_deg(tr, R, t, K, p)) < 1e-6
    f = tr.fits[1]  # DC- bore's image 1 % larger: ln 1.01 turned by distance over the bores' span
    tr.fits[1] = T.EllipseFit(-1, 200, (0.0, 0.0), (f.axes[0] * 1.01, f.axes[1] * 1.01), 0.0, None, None, None, 0.1,
                              "edges")
    assert size_ratio_yaw_deg(tr, R, t, K, p) == pytest.approx(np.degrees(np.log(1.01) * 430.0 / 25.34), rel=1e-6)
