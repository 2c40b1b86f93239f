"""The rims' edge depth read off a face's depth, and the darkness-adapted edge image, on synthetic input."""

import cv2
import numpy as np

from ccs_pose import darkness, rim_depth
from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import rotation_from_euler_deg

INTR = Intrinsics(fx=700.0, fy=700.0, cx=640.0, cy=360.0)
R = rotation_from_euler_deg(3.0, -2.0, 1.0)  # nearly frontal
T = np.array([10.0, -5.0, 320.0])


def _face_depth(t: np.ndarray, rot: np.ndarray = R) -> np.ndarray:
    """The depth map of the socket's face plane (z = 0 in the socket frame) at the pose (rot, t)."""
    v, u = np.mgrid[0:720, 0:1280].astype(np.float64)
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], axis=-1)
    n = rot[:, 2]
    return ((n @ t) / (rays @ n)).astype(np.float32)  # z of the ray's hit on the plane n·X = n·t


def test_the_edge_depth_is_how_far_the_pose_sits_from_the_face_the_depth_map_shows():
    depth = _face_depth(T)
    assert abs(rim_depth.face_offset(depth, INTR, R, T).mm) < 0.02
    # a pose 1.5 mm behind the face along its axis: the rims' edges look 1.5 mm deep, and the shift undoes it
    behind = T + R[:, 2] * 1.5
    est = rim_depth.face_offset(depth, INTR, R, behind)
    assert abs(est.mm - 1.5) < 0.01 and est.used
    assert np.allclose(rim_depth.shift_to_face(R, behind, est), T, atol=0.01)


def test_an_edge_depth_beyond_any_rims_leaves_the_pose_and_is_reported():
    depth = _face_depth(T)
    far = T + R[:, 2] * 12.0
    pts = np.zeros((4, 3))
    t, est = rim_depth.correct_distance(pts, depth, INTR, R, far)
    assert est is not None and not est.used and np.array_equal(t, far) and not pts.any()
    assert rim_depth.trust_reasons(est, 320.0), "12 mm is beyond 4 mm + 1 % of the distance"
    t, est = rim_depth.correct_distance(pts, np.full_like(depth, np.nan), INTR, R, far)
    assert est is None and np.array_equal(t, far), "no valid depth: no estimate"


def test_the_fits_median_is_numpys():
    rng = np.random.default_rng(4)
    for n in (1, 2, 7, 254):
        x = rng.normal(size=n)
        assert rim_depth.median(x) == np.median(x)  # stats.median, as the fit reads it


def test_a_clean_crop_is_measured_as_before_and_a_dark_one_is_smoothed_and_held_to_the_dark_rules():
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:120, 0:160]
    hole = (xx - 80) ** 2 + (yy - 60) ** 2 < 30 ** 2
    clean = np.where(hole, 40, 160).astype(np.uint8)
    clean = np.clip(clean + rng.normal(0, 2, clean.shape), 0, 255).astype(np.uint8)
    image, d = darkness.edge_image(clean)
    assert not d.dark and d.smoothing_px == 1.0 and d.gain == 1.0
    assert np.array_equal(image, cv2.GaussianBlur(clean.astype(np.float32), (0, 0), 1.0))
    dark = np.clip(np.where(hole, 4, 8) + rng.normal(0, 3, clean.shape), 0, 255).astype(np.uint8)
    image, d = darkness.edge_image(dark)
    assert d.dark and d.smoothing_px > 2 and d.gain > 1
    assert darkness.size_tolerance(d, 0.25) > 0.25 and darkness.size_tolerance(None, 0.25) == 0.25
    why = darkness.dark_reasons(d, 5, False, 2.0, rim_mm=5.0, distance_gap_mm=8.0)
    assert len(why) == 5, why
    assert darkness.dark_reasons(None, 4, False, 9.0) == []


def test_a_dark_crop_whose_noise_the_camera_smoothed_away_is_still_dark_but_a_smoothed_lit_one_is_not():
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:120, 0:160]
    hole = (xx - 80) ** 2 + (yy - 60) ** 2 < 30 ** 2
    noisy = np.where(hole, 4, 8) + rng.normal(0, 3, hole.shape)
    # a denoiser or video encoder: the noise gone, the few gray levels of contrast left
    wiped = np.clip(cv2.GaussianBlur(noisy.astype(np.float32), (0, 0), 4.0), 0, 255).round().astype(np.uint8)
    _, before = darkness.edge_image(wiped)
    assert before.noise_sigma < darkness.NOISE_FLOOR and not before.dark, "the noise estimate alone reads it clean"
    _, d = darkness.edge_image(wiped, smoothed_contrast=8.0)
    assert d.dark and d.smoothed and d.noise_sigma == darkness.NOISE_FLOOR and d.gain > 1
    lit = cv2.GaussianBlur(np.where(hole, 40.0, 160.0).astype(np.float32), (0, 0), 1.0).round().astype(np.uint8)
    _, d = darkness.edge_image(lit, smoothed_contrast=8.0)
    _, before = darkness.edge_image(lit)
    assert d == before and not d.dark and d.smoothing_px == 1.0, "a smoothed crop of ample contrast is as before"


def test_the_shift_undoes_an_edge_depth_on_a_tilted_off_axis_view():
    # the depth offset is seen along the ray to the socket, not the optical axis: at 20° and off
    # to the side, dividing by n_z alone would overshoot by a few tenths of a millimetre
    rot, t = rotation_from_euler_deg(0.0, 20.0, 0.0), np.array([60.0, 20.0, 300.0])
    behind = t + rot[:, 2] * 1.5
    est = rim_depth.face_offset(_face_depth(t, rot), INTR, rot, behind)
    assert est.used
    assert np.linalg.norm(rim_depth.shift_to_face(rot, behind, est) - t) < 0.03


def test_a_noisy_rim_depth_estimate_is_weighed_against_the_assumed_depth_a_clear_one_is_kept():
    """The rims' edge depth from a far socket's ring top (few samples, a noisy face) moves the
    pose by less than its noise; an edge 1.6 mm off the assumed depth (another make's chamfer),
    measured as a typical frame measures it, keeps all but a tenth of a millimetre of it."""
    from ccs_pose.rim_depth import RimDepth, shrunk

    clear = RimDepth(mm=1.6, samples=250, spread_mm=1.7)  # σ about 0.3 mm
    noisy = RimDepth(mm=1.6, samples=90, spread_mm=6.0)  # σ about 1.8 mm
    assert abs(shrunk(clear, 1.0).mm - 1.6) < 0.2
    assert shrunk(noisy, 1.0).mm < 0.5 * 1.6
    assert shrunk(clear, 1.0).samples == clear.samples


def _socket_depth(t: np.ndarray, rot: np.ndarray, smear_px: float = 2.0) -> np.ndarray:
    """A depth camera's map of the inlet's face at (rot, t), without its noise: the J1772 ring's and
    the DC boss's flat tops at the face, the shroud 15 mm and the DC bores 20 mm deep, the web 3 mm
    behind; smeared by σ = ``smear_px``."""
    from ccs_pose.model import CIRCLES, SHROUD_RING_OUTER_MM

    face = _face_depth(t, rot).astype(np.float64)
    v, u = np.mgrid[0:720, 0:1280].astype(np.float64)
    X = np.stack([(u - INTR.cx) / INTR.fx * face, (v - INTR.cy) / INTR.fy * face, face], axis=-1) - t
    xs, ys = (X @ rot)[..., 0], (X @ rot)[..., 1]  # socket-frame point of the face each pixel sees
    (sx, sy), (x1, y1), (x2, _) = CIRCLES[10].center_mm, CIRCLES[1].center_mm, CIRCLES[2].center_mm
    r_shroud, r_bore = np.hypot(xs - sx, ys - sy), np.minimum(np.hypot(xs - x1, ys - y1), np.hypot(xs - x2, ys - y1))
    boss = np.hypot(xs - np.clip(xs, x1, x2), ys - y1) < CIRCLES[1].radius_mm + rim_depth.DC_BOSS_MARGIN_MM
    behind = np.where((r_shroud < SHROUD_RING_OUTER_MM) | boss, 0.0, 3.0)
    behind[r_shroud < CIRCLES[10].radius_mm] = 15.0
    behind[r_bore < CIRCLES[1].radius_mm] = 20.0
    return cv2.GaussianBlur(face + behind * rot[2, 2], (0, 0), smear_px).astype(np.float32)


def _noisy(depth: np.ndarray, rng: np.random.Generator, noise_mm: float) -> np.ndarray:
    """The depth with errors shared over 8 px (a coarse field, bilinearly upsampled), as a stereo
    matcher's window makes them."""
    coarse = rng.standard_normal((720 // 8 + 2, 1280 // 8 + 2)).astype(np.float32) * noise_mm
    big = cv2.resize(coarse, (coarse.shape[1] * 8, coarse.shape[0] * 8), interpolation=cv2.INTER_LINEAR)
    return depth + big[8:728, 8:1288]


def test_the_dc_boss_sharpens_the_rims_edge_depth_and_each_tops_sigma_is_honest():
    """With the DC boss's top read too, each top weighed by its own fit's σ (errors shared within
    24 px cells), the face's depth under a smoothed, noisy depth map errs less than from the ring
    top alone, and the σ each estimate claims is its real scatter to within a factor of two."""
    rot, t = rotation_from_euler_deg(6.0, -8.0, 3.0), np.array([15.0, -10.0, 340.0])
    rng, clean = np.random.default_rng(19), _socket_depth(t, rot)
    assert abs(rim_depth.face_offset(clean, INTR, rot, t, 2.0, cell_px=24).mm) < 0.1  # the smears fitted away
    ring, both, both_sigma = [], [], []
    for _ in range(16):
        depth = _noisy(clean, rng, noise_mm=2.0)
        alone = rim_depth.face_offset(depth, INTR, rot, t, 2.0, cell_px=0)
        est = rim_depth.face_offset(depth, INTR, rot, t, 2.0, cell_px=24)
        ring.append(alone.mm)
        both.append(est.mm)
        both_sigma.append(est.sigma_mm)
    rms_ring, rms_both = float(np.sqrt(np.mean(np.square(ring)))), float(np.sqrt(np.mean(np.square(both))))
    assert rms_both < 0.85 * rms_ring
    assert 0.5 < rms_both / float(np.median(both_sigma)) < 2.0


def test_a_dark_frames_few_face_pixels_next_to_the_holes_still_give_the_faces_depth():
    """In the dark a stereo camera matches only by the lit pins: the face keeps a few patches of
    depth, each next to a hole and smeared deep by it. Their plain median puts the face too far;
    fitted with the smear once they fill enough independent cells (``by_cells``), the estimate
    finds the face, within the σ it claims, and a pose 1 mm off along its axis is seen 1 mm off."""
    rot, t = rotation_from_euler_deg(4.0, -6.0, 2.0), np.array([10.0, -5.0, 330.0])
    clean = _socket_depth(t, rot)
    ok, _, u, v, _ = rim_depth._sampled(clean, INTR, rot, t, rim_depth._TOPS_MM, 2.0)
    medians, found, behind = [], [], []
    for seed in range(8):
        rng = np.random.default_rng([27, seed])
        keep = np.zeros(clean.shape, bool)
        for i in rng.choice(np.flatnonzero(ok), 10, replace=False):  # ten 5 px patches somewhere on the tops
            keep[v[i] - 2:v[i] + 3, u[i] - 2:u[i] + 3] = True
        sparse = np.where(keep, _noisy(clean, rng, noise_mm=0.3), np.nan).astype(np.float32)
        got, d, *_ = rim_depth._sampled(sparse, INTR, rot, t, rim_depth._TOPS_MM, 2.0)
        assert got.sum() < rim_depth.MIN_SAMPLES
        assert rim_depth.face_offset(sparse, INTR, rot, t, 2.0, cell_px=24) is None  # too few samples
        est = rim_depth.face_offset(sparse, INTR, rot, t, 2.0, cell_px=24, by_cells=True)
        if est is None:
            continue  # the patches fill too few cells
        medians.append(float(np.median(d[got])))
        found.append((est.mm, est.sigma_mm))
        behind.append(rim_depth.face_offset(sparse, INTR, rot, t + rot[:, 2], 2.0, cell_px=24, by_cells=True).mm)
    assert len(found) >= 5
    mm, sigma = np.array(found).T
    assert np.mean(medians) > 0.5  # the smear: the plain samples read the face half a millimetre deep
    assert abs(mm.mean()) < 0.2 and np.all(np.abs(mm) < 3 * sigma + 0.1)
    assert abs(np.mean(behind) - 1.0) < 0.2


def test_the_depth_cameras_smoothing_is_read_off_the_faces_flat_tops_whatever_it_is():
    """A camera that smooths its depth by 1 px or by 3.5 px: the σ the tops' profiles fit best is
    its own, to a fraction of a pixel under noise, at the true distance or 1 mm off it (the
    tops' depth is fitted with it), so ``depth_smoothing_px`` can be measured, not assumed."""
    rot, t = rotation_from_euler_deg(6.0, -8.0, 3.0), np.array([15.0, -10.0, 340.0])
    rng = np.random.default_rng(31)
    for smear in (1.0, 3.5):
        clean = _socket_depth(t, rot, smear)
        assert abs(rim_depth.smear_sigma_px(clean, INTR, rot, t + rot[:, 2]) - smear) < 0.2
        found = [rim_depth.smear_sigma_px(_noisy(clean, rng, noise_mm=2.0), INTR, rot, t) for _ in range(3)]
        assert abs(float(np.median(found)) - smear) < 0.4, (smear, found)
    assert rim_depth.smear_sigma_px(np.full_like(clean, np.nan), INTR, rot, t) is None
