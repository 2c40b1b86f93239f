"""The depth map's face plane: an honest σ for correlated stereo noise, and a pose update
that corrects what went wrong together with PnP's tilt."""

import cv2
import numpy as np
import pytest

from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.model import CENTRES_MM
from ccs_pose.plane import FacePlane, fit_face_plane, update_with_plane
from ccs_pose.pose import pose_covariance

INTR = Intrinsics(fx=700.0, fy=700.0, cx=640.0, cy=360.0)
R_TRUE = rotation_from_euler_deg(8.0, -10.0, 3.0)
T_TRUE = np.array([10.0, -5.0, 380.0])


def _stereo_noise(rng: np.random.Generator, sigma_mm: float, grid_px: int = 8) -> np.ndarray:
    """Depth noise correlated like a stereo matcher's: independent on a grid_px grid, bilinearly upsampled."""
    coarse = rng.normal(0.0, sigma_mm, (720 // grid_px + 1, 1280 // grid_px + 1)).astype(np.float32)
    return cv2.resize(coarse, None, fx=grid_px, fy=grid_px, interpolation=cv2.INTER_LINEAR)[:720, :1280]


def _plane_depth(rng: np.random.Generator, sigma_mm: float) -> np.ndarray:
    """Depth of the socket's face plane, with stereo noise."""
    v, u = np.mgrid[0:720, 0:1280].astype(np.float64)
    n, d = R_TRUE[:, 2], float(R_TRUE[:, 2] @ T_TRUE)
    z = d / (n[0] * (u - INTR.cx) / INTR.fx + n[1] * (v - INTR.cy) / INTR.fy + n[2])
    return (z + _stereo_noise(rng, sigma_mm)).astype(np.float32)


def _mahalanobis2(plane: FacePlane) -> float:
    """Squared normal error in units of the plane's own covariance (2 on average when honest)."""
    e = plane.normal - R_TRUE[:, 2]
    return float(e @ np.linalg.pinv(plane.normal_cov) @ e)


def test_face_plane_sigma_is_honest_for_correlated_depth_noise():
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    m2 = {1: [], 16: []}
    for seed in range(30):
        depth = _plane_depth(np.random.default_rng(seed), sigma_mm=1.5)
        for cell, values in m2.items():
            values.append(_mahalanobis2(fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=cell)))
    # every pixel taken as independent claims several times the precision the plane has
    assert np.mean(m2[1]) > 8.0
    # one sample per correlated cell: errors the size the plane says
    assert 0.7 < np.mean(m2[16]) < 4.0


def _face_and_flange_depth(rng: np.random.Generator, sigma_mm: float, flange_behind_mm: float,
                           flange_tilt_deg: float = 0.0) -> np.ndarray:
    """Stereo depth of the inlet in front of its flange: pixels that see the ring (r ≤ 22 mm) or the
    DC boss (r ≤ 16 mm round each bore) see the face, the others a plane further back, parallel
    to it or turned by ``flange_tilt_deg`` about the socket's vertical axis."""
    v, u = np.mgrid[0:720, 0:1280].astype(np.float64)
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], axis=-1)
    n, d = R_TRUE[:, 2], float(R_TRUE[:, 2] @ T_TRUE)
    z_face = d / (rays @ n)
    xy = ((rays * z_face[..., None] - T_TRUE) @ R_TRUE)[..., :2]  # socket-frame point the pixel sees on the face
    on_inlet = np.hypot(xy[..., 0], xy[..., 1] + 1.76) <= 22.0
    for x in (-12.67, 12.67):
        on_inlet |= np.hypot(xy[..., 0] - x, xy[..., 1] - 39.79) <= 16.0
    a = np.radians(flange_tilt_deg)
    n_f = R_TRUE @ np.array([np.sin(a), 0.0, np.cos(a)])
    d_f = float(n_f @ (T_TRUE + R_TRUE @ np.array([0.0, 17.0, flange_behind_mm])))
    z = np.where(on_inlet, z_face, d_f / (rays @ n_f))
    return (z + _stereo_noise(rng, sigma_mm)).astype(np.float32)


def test_flange_narrows_the_tilt_without_moving_the_face():
    """The flange lies behind the face by an amount the fit does not assume (here 12 mm, not the
    modelled inlet's 8): it sharpens the normal, and the face's distance stays the face's."""
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    n, d = R_TRUE[:, 2], float(R_TRUE[:, 2] @ T_TRUE)
    with_f, without = [], []
    for seed in range(12):
        depth = _face_and_flange_depth(np.random.default_rng(seed), 1.5, flange_behind_mm=12.0)
        a = fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=16)
        b = fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=16, flange=False)
        assert a.n_flange > 200 and b.n_flange == 0
        assert abs(a.offset_mm - d) < 1.0
        with_f.append((a, np.degrees(np.arccos(min(1.0, float(a.normal @ n))))))
        without.append((b, np.degrees(np.arccos(min(1.0, float(b.normal @ n))))))
    def rms(fits: list) -> float:
        return float(np.sqrt(np.mean([e**2 for _, e in fits])))

    assert rms(with_f) < 0.7 * rms(without)
    assert np.median([a.sigma_rad for a, _ in with_f]) < 0.7 * np.median([b.sigma_rad for b, _ in without])
    assert 0.7 < np.mean([_mahalanobis2(a) for a, _ in with_f]) < 4.0  # and its σ still honest


def test_a_flange_not_parallel_to_the_face_is_left_out():
    """A surface round the inlet that is not parallel to its face (turned 4° here) would tilt
    the plane; its residuals give it away, and the face alone decides."""
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    for seed in range(4):
        depth = _face_and_flange_depth(np.random.default_rng(seed), 1.0, flange_behind_mm=8.0, flange_tilt_deg=4.0)
        a = fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=16)
        b = fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=16, flange=False)
        assert a.n_flange == 0
        assert np.allclose(a.normal, b.normal) and a.offset_mm == pytest.approx(b.offset_mm)
        assert np.count_nonzero(a.samples[:, 2] == 1) > 200 and not np.any(a.samples[a.samples[:, 2] == 1, 3])


def test_face_without_depth_leaves_the_flange_to_give_the_tilt_but_not_the_distance():
    """Glare or a dark face can blank the face's depth while the flange keeps it: the flange gives
    the normal, and as its distance behind the face is not known, the update fuses the tilt alone."""
    rvec0 = cv2.Rodrigues(R_TRUE)[0].ravel()
    depth = _face_and_flange_depth(np.random.default_rng(3), 1.0, flange_behind_mm=8.0)
    face_depth = _face_and_flange_depth(np.random.default_rng(3), 1.0, flange_behind_mm=0.0)
    depth[depth == face_depth] = np.nan  # the two differ only off the inlet: the face loses its depth
    plane = fit_face_plane(depth, INTR, rvec0, T_TRUE, cell_px=16)
    assert plane is not None and plane.n_flange == plane.n_points > 200
    assert np.isnan(plane.offset_mm)
    assert np.degrees(np.arccos(min(1.0, float(plane.normal @ R_TRUE[:, 2])))) < 1.0
    rvec, tvec, cov = _pnp_like_error()
    up = update_with_plane(rvec, tvec, cov, plane, np.radians(0.1), 1.0)
    assert not up.distance_used and np.all(np.isfinite(up.rvec)) and np.all(np.isfinite(up.tvec))
    before = rotation_angle_deg(cv2.Rodrigues(rvec)[0], R_TRUE)
    assert rotation_angle_deg(cv2.Rodrigues(up.rvec)[0], R_TRUE) < 0.5 * before


def _pnp_like_error():
    """PnP's pose off along its own worst-determined direction (tilt and distance together),
    with the covariance PnP would report for eight centres at 0.3 px."""
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    uv = cv2.projectPoints(CENTRES_MM, rvec, T_TRUE, INTR.K, None)[0].reshape(-1, 2)
    uv += np.random.default_rng(0).normal(0.0, 0.3, uv.shape)
    cov = pose_covariance(uv, CENTRES_MM, INTR, rvec, T_TRUE, sigma_floor_px=0.3)
    w, V = np.linalg.eigh(cov)
    x = np.concatenate([rvec, T_TRUE]) + 2.0 * np.sqrt(w[-1]) * V[:, -1]  # a 2σ error
    return x[:3], x[3:], cov


def _true_plane(offset_error_mm: float = 0.0) -> FacePlane:
    n = R_TRUE[:, 2]
    return FacePlane(n, float(n @ T_TRUE) + offset_error_mm, np.radians(0.2), 300, 1.0,
                     np.radians(0.2) ** 2 * (np.eye(3) - np.outer(n, n)))


def test_plane_update_corrects_the_distance_that_went_wrong_with_the_tilt():
    rvec, tvec, cov = _pnp_like_error()
    tilt0 = rotation_angle_deg(cv2.Rodrigues(rvec)[0], R_TRUE)
    pos0 = np.linalg.norm(tvec - T_TRUE)
    assert tilt0 > 2.0 and pos0 > 2.0, "the set-up: PnP off by degrees and millimetres"
    up = update_with_plane(rvec, tvec, cov, _true_plane(), np.radians(0.1), 1.0)
    assert up.distance_used
    assert rotation_angle_deg(cv2.Rodrigues(up.rvec)[0], R_TRUE) < 0.25 * tilt0
    assert np.linalg.norm(up.tvec - T_TRUE) < 0.25 * pos0  # also sideways, through PnP's correlations
    assert np.trace(up.covariance) < np.trace(cov)


def test_plane_update_leaves_out_a_distance_far_from_pnps():
    rvec, tvec, cov = _pnp_like_error()
    n = R_TRUE[:, 2]
    near = update_with_plane(rvec, tvec, cov, _true_plane(), np.radians(0.1), 1.0)
    far = update_with_plane(rvec, tvec, cov, _true_plane(offset_error_mm=25.0), np.radians(0.1), 1.0)
    assert near.distance_used and not far.distance_used
    assert far.distance_gap_mm == pytest.approx(near.distance_gap_mm + 25.0, abs=1e-6)
    # the tilt is still corrected; the distance is PnP's, tilt-corrected, not pulled 25 mm
    assert rotation_angle_deg(cv2.Rodrigues(far.rvec)[0], R_TRUE) < 1.0
    assert abs(float(n @ (far.tvec - near.tvec))) < 3.0


def test_plane_update_without_a_usable_pnp_covariance_follows_the_plane():
    """pose_covariance returns inf when PnP's Jacobian is singular: the tilt and the distance
    then come from the plane, and the pose stays finite."""
    rvec, tvec, _ = _pnp_like_error()
    up = update_with_plane(rvec, tvec, np.full((6, 6), np.inf), _true_plane(), np.radians(0.1), 1.0)
    assert np.all(np.isfinite(up.rvec)) and np.all(np.isfinite(up.tvec))
    before = rotation_angle_deg(cv2.Rodrigues(rvec)[0], R_TRUE)
    assert rotation_angle_deg(cv2.Rodrigues(up.rvec)[0], R_TRUE) < 0.5 * before
    n = R_TRUE[:, 2]
    assert abs(float(n @ (up.tvec - T_TRUE))) < 1.0


def test_face_offset_sigma_is_the_frames_own_and_honest():
    """The plane's distance σ comes from the frame's depth: twice the noise, twice the σ, and the
    offsets found over many noise draws scatter as the σ says (correlated cells counted once)."""
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    truth = float(R_TRUE[:, 2] @ T_TRUE)
    found = {1.0: [], 2.0: []}
    for seed in range(30):
        for noise, out in found.items():
            plane = fit_face_plane(_plane_depth(np.random.default_rng(seed), noise), INTR, rvec, T_TRUE, cell_px=16)
            centre = plane.face_centroid_mm
            # the offset at the samples' centroid, to compare with the truth there
            out.append((plane.offset_mm - truth - float((plane.normal - R_TRUE[:, 2]) @ centre), plane.offset_sigma_mm))
    e1, s1 = np.array(found[1.0]).T
    e2, s2 = np.array(found[2.0]).T
    assert np.median(s2) == pytest.approx(2.0 * np.median(s1), rel=0.15)
    assert 0.5 < np.sqrt(np.mean(e2**2)) / np.median(s2) < 2.0


def test_edge_depth_doubt_lets_the_plane_move_the_pose_along_the_socket_axis_only():
    """PnP's pose from rims whose edges lie 1 mm deeper than assumed is 1 mm too far along the
    socket's axis, which its own covariance cannot know. With the edge depth's doubt folded in,
    the plane's distance moves it back along that axis (not sideways along the line of sight)
    and says by how much deeper the edges lie."""
    from ccs_pose.robust.fuse import edge_depth_moved, with_edge_depth_doubt
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    a = R_TRUE[:, 2]
    t_pnp = T_TRUE + 1.0 * a  # the edges' plane taken 1 mm too shallow: the pose 1 mm too far
    uv = cv2.projectPoints(CENTRES_MM, rvec, t_pnp, INTR.K, None)[0].reshape(-1, 2)
    cov = pose_covariance(uv, CENTRES_MM, INTR, rvec, t_pnp, sigma_floor_px=0.3)
    plane = FacePlane(a, float(a @ T_TRUE), np.radians(0.2), 300, 1.0,
                      np.radians(0.2) ** 2 * (np.eye(3) - np.outer(a, a)), offset_sigma_mm=0.1,
                      face_centroid_mm=T_TRUE + R_TRUE @ np.array([0.0, 22.0, 0.0]))
    doubt = with_edge_depth_doubt(cov, R_TRUE, 1.0)
    up = update_with_plane(rvec, t_pnp, doubt, plane, np.radians(0.1), 0.5, distance_from_fit=True)
    assert up.distance_used
    assert np.linalg.norm(up.tvec - T_TRUE) < 0.3  # back where it is, sideways too
    plain = update_with_plane(rvec, t_pnp, cov, plane, np.radians(0.1), 0.5, distance_from_fit=True)
    assert np.linalg.norm(plain.tvec - T_TRUE) > np.linalg.norm(up.tvec - T_TRUE)
    # deeper, by the share of the move the edge depth's doubt takes against PnP's own distance noise
    assert 0.2 < edge_depth_moved(up, R_TRUE, 1.0) <= 1.1


def test_plane_update_can_keep_pnps_roll():
    """keep_roll: the plane corrects the tilt as before, and the pose reaches it from PnP's by the least
    turn (its axis in the plane of the two normals), so the roll about the socket's axis stays PnP's."""
    rvec, tvec, cov = _pnp_like_error()
    free = update_with_plane(rvec, tvec, cov, _true_plane(), np.radians(0.1), 1.0)
    kept = update_with_plane(rvec, tvec, cov, _true_plane(), np.radians(0.1), 1.0, keep_roll=True)
    R0, R1 = cv2.Rodrigues(rvec)[0], cv2.Rodrigues(kept.rvec)[0]
    assert np.degrees(np.arccos(min(1.0, float(R1[:, 2] @ cv2.Rodrigues(free.rvec)[0][:, 2])))) < 1e-6
    axis = cv2.Rodrigues(R1 @ R0.T)[0].ravel()
    assert abs(float(axis @ R0[:, 2])) < 1e-9 and abs(float(axis @ R1[:, 2])) < 1e-9


def test_a_face_with_depth_on_a_few_cells_claims_no_exact_tilt():
    """A dark face keeps depth on a patch or two: a plane through a handful of correlated cells
    nearly interpolates them. cell_dof counts the cells' degrees of freedom, so the normal's σ it
    claims covers its error on most noise draws; counting samples, it is overconfident."""
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    v, u = np.mgrid[0:720, 0:1280]
    patch = (u >= 608) & (u < 672) & (v >= 396) & (v < 444)  # a few cells round the DC bosses' face
    m2 = {False: [], True: []}
    for seed in range(30):
        depth = _plane_depth(np.random.default_rng(100 + seed), sigma_mm=1.5)
        depth[~patch] = np.nan
        for dof, out in m2.items():
            plane = fit_face_plane(depth, INTR, rvec, T_TRUE, cell_px=16, flange=False, cell_dof=dof)
            if plane is not None:
                out.append(_mahalanobis2(plane))
    assert len(m2[True]) >= 20
    assert np.median(m2[True]) < np.median(m2[False])
    assert np.median(m2[True]) < 3.0


@pytest.mark.parametrize("corner", [(-1, -1), (1, 1)])
def test_a_face_partly_out_of_the_image_is_sampled_where_it_is_in_it(corner):
    """The face points whose pixel lies off the image (left and above: negative pixels; right and
    below: past the last column and row) are left out, every other one with depth is kept."""
    from ccs_pose.geometry import to_pixels
    from ccs_pose.plane import _FACE_T, _SAMPLES_T, _face_samples

    depth = np.full((720, 1280), 380.0, np.float32)
    depth[::7, ::5] = np.nan  # some samples without depth
    sx, sy = corner
    t = np.array([sx * 660.0 * 380.0 / 700.0, sy * 370.0 * 380.0 / 700.0, 380.0])  # the socket on a corner
    rvec = cv2.Rodrigues(R_TRUE)[0].ravel()
    px, X, n_face, _, _ = _face_samples(depth, INTR, rvec, t)
    u, v, _ = to_pixels(_SAMPLES_T, rvec, t, INTR)
    pu, pv = np.rint(u).astype(int), np.rint(v).astype(int)
    inside = (pu >= 0) & (pu < 1280) & (pv >= 0) & (pv < 720)
    assert 0 < inside.sum() < len(pu)  # the corner cuts the face
    keep = inside.copy()
    keep[inside] = np.isfinite(depth[pv[inside], pu[inside]])
    assert np.array_equal(px, np.stack([pu[keep], pv[keep]]))
    assert n_face == int(keep[:_FACE_T.shape[1]].sum())
    assert np.allclose(X[2], 380.0)
