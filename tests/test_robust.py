"""The robust method: drawn poses come back to a fraction of a mm and degree; doubtful poses say so."""

import dataclasses

import cv2
import numpy as np
import pytest

from ccs_pose import Params, run
from ccs_pose.conics import predict_circles
from ccs_pose.frame import Rect, Rectangles
from ccs_pose.geometry import rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.match import Candidate, match
from ccs_pose.model import CIRCLES

from drawing import draw_socket

ROBUST = Params(method="robust", rim_depth_mm=0.0, pin_depth_mm=0.0)  # drawn discs: flat, no chamfers
POSES = [dict(rx=10, ry=-8, rz=5, t=(0, -10, 320)), dict(rx=15, t=(20, 0, 420)), dict(ry=12, t=(-30, 20, 260)),
         dict(rx=-20, ry=15, rz=-10, t=(0, 0, 500))]


def _truth(pose):
    return rotation_from_euler_deg(pose.get("rx", 0), pose.get("ry", 0), pose.get("rz", 0)), np.array(pose["t"], float)


@pytest.mark.parametrize("pose", POSES)
def test_robust_recovers_drawn_pose(pose):
    tr = run(draw_socket(noise=1.0, **pose), ROBUST)
    R, t = _truth(pose)
    assert tr.ok, tr.reason
    assert tr.n_points >= 7
    assert np.linalg.norm(tr.pose.t_mm - t) < 1.0
    assert rotation_angle_deg(tr.pose.R, R) < 0.6
    assert tr.pose.covariance is not None and np.all(np.isfinite(np.diag(tr.pose.covariance)))


def test_robust_is_more_accurate_than_thesis_on_the_same_frames():
    errs = {"thesis": [], "robust": []}
    for pose in POSES:
        f = draw_socket(noise=1.0, **pose)
        R, t = _truth(pose)
        for m in errs:
            tr = run(f, Params(method=m))
            errs[m].append(np.linalg.norm(tr.pose.t_mm - t) if tr.pose is not None else 99.0)
    assert np.mean(errs["robust"]) < 0.5 * np.mean(errs["thesis"])


def test_robust_one_rectangle_and_jittered_boxes():
    pose = POSES[1]
    f = draw_socket(noise=1.0, rects="upper", **pose)
    R, t = _truth(pose)
    tr = run(f, ROBUST)
    assert tr.ok and np.linalg.norm(tr.pose.t_mm - t) < 1.0
    up, lo = draw_socket(**pose).rects.upper, draw_socket(**pose).rects.lower
    shifted = Rectangles(Rect(up.x1 + 9, up.y1 - 7, up.x2 + 9, up.y2 - 7),
                         Rect(lo.x1 - 8, lo.y1 + 6, lo.x2 - 8, lo.y2 + 6))
    tr = run(dataclasses.replace(f, rects=shifted), ROBUST)
    assert tr.ok and np.linalg.norm(tr.pose.t_mm - t) < 1.0


def test_robust_without_depth_gets_scale_from_the_circles():
    pose = POSES[0]
    f = dataclasses.replace(draw_socket(noise=1.0, **pose), depth_mm=None)
    R, t = _truth(pose)
    tr = run(f, ROBUST)
    assert tr.ok, tr.reason
    assert np.linalg.norm(tr.pose.t_mm - t) < 2.0 and rotation_angle_deg(tr.pose.R, R) < 1.5
    # all 8: this view's shroud rim only with its edge polarity forced (measure._other_polarity);
    # without that, 7 (measure.rims_by_step, which would find it, looks only on frames with depth).
    # Too few centres for a frame without depth (asking for all 8 of those 7) is untrusted, and only
    # without depth
    assert tr.n_points == 8
    seven = ROBUST.replace(edge_both_polarities=0)
    assert run(f, seven).n_points == 7
    strict = seven.replace(min_points_without_depth=8)
    doubtful = run(f, strict)
    assert doubtful.failure == "untrusted" and "no face plane" in doubtful.reason, doubtful.reason
    assert run(draw_socket(noise=1.0, **pose), strict).ok


def test_without_depth_a_frontal_tilt_is_uncertain_and_beyond_the_limit_untrusted():
    f = draw_socket(noise=1.0, t=(0, 0, 400))  # straight on: perspective barely shows the tilt
    flat = dataclasses.replace(f, depth_mm=None)
    with_depth, without = run(f, ROBUST), run(flat, ROBUST)
    sigma = {k: max(tr.notes["sigma"]["rot_deg"]) for k, tr in (("depth", with_depth), ("none", without))}
    assert with_depth.ok, "within the default limit (2°)"
    # without depth, held to its centres' σ and edge depths (not its residuals): 3.3σ pass a gross 5°
    assert without.failure == "untrusted" and "of a gross failure" in without.reason, without.reason
    assert sigma["none"] > 3 * sigma["depth"], f"the face plane should fix the tilt: {sigma}"
    strict = ROBUST.replace(max_rotation_sigma_deg=1.0)
    assert run(f, strict).ok
    tr = run(flat, strict)
    assert tr.failure == "untrusted" and "rotation uncertain" in tr.reason and "no face plane" in tr.reason, tr.reason
    assert "pose" not in tr.to_result()


def test_robust_distrusts_a_pose_the_depth_map_contradicts():
    f = draw_socket(noise=1.0, **POSES[1])
    tr = run(dataclasses.replace(f, depth_mm=f.depth_mm + 80.0), ROBUST)
    assert tr.status == "no_pose" and tr.failure == "untrusted" and "depth" in tr.reason
    assert tr.pose is not None, "the doubtful pose stays in the trace for the viewer"
    assert "pose" not in tr.to_result()


def test_perspective_correction_makes_exact_ellipse_centres_give_the_exact_pose():
    """PnP on ellipse centres is biased under perspective; correcting them with the pose removes the bias."""
    from ccs_pose.model import CENTRES_MM
    from ccs_pose.pose import refine_lm, solve_ippe
    from ccs_pose.robust.solve import perspective_offsets

    R, t = rotation_from_euler_deg(20, -15, 0), np.array([0.0, 0.0, 280.0])
    intr = draw_socket().intrinsics
    cids = [1, 2, 5, 6, 7, 8, 9, 10]
    pred = predict_circles(R, t, intr.K, {c: (*CIRCLES[c].center_mm, CIRCLES[c].radius_mm) for c in cids})
    ellipse_uv = np.array([pred[c]["ellipse"][0] for c in cids])
    assert np.linalg.norm(pred[10]["centre_px"] - pred[10]["ellipse"][0]) > 0.5
    sol = solve_ippe(ellipse_uv, CENTRES_MM, intr)[0]
    r, tv = refine_lm(ellipse_uv, CENTRES_MM, intr, sol[0], sol[1])
    naive = np.linalg.norm(tv - t)
    for _ in range(3):
        uv = ellipse_uv + perspective_offsets(r, tv, intr.K, cids, ROBUST.replace(rim_depth_mm=0.0))
        r, tv = refine_lm(uv, CENTRES_MM, intr, r, tv)
    assert naive > 0.1
    assert np.linalg.norm(tv - t) < 0.1 * naive


def test_match_ignores_a_decoy_with_the_right_size_in_the_right_box():
    """The thesis takes any small ellipse in the lower-left box for pin 3; the pattern match does not."""
    R, t = rotation_from_euler_deg(5, 5, 0), np.array([0.0, 0.0, 350.0])
    K = draw_socket().intrinsics.K
    pred = predict_circles(R, t, K, {c: (*CIRCLES[c].center_mm, CIRCLES[c].radius_mm) for c in CIRCLES})
    cands = [Candidate(i, p["ellipse"][0], sum(p["ellipse"][1]) / 2) for i, p in enumerate(pred.values())]
    ids = list(pred)
    decoy = Candidate(99, pred[3]["ellipse"][0] + np.array([-9.0, 6.0]), cands[ids.index(3)].radius)
    m = match([decoy] + cands, 9.5 * 700 / 350)
    assert m is not None
    assert m.circles[3] == ids.index(3) and 99 not in m.circles.values()
    assert len(m.circles) == 10


def _sim_frame(pitch: float, yaw: float, roll: float = 0.0, z: float = 320.0, seed: int = 3):
    from ccs_pose.sim import render
    from ccs_pose.sim.trajectory import AIM_MM

    R = rotation_from_euler_deg(pitch, yaw, roll)
    return render(R, np.array([0.0, 0.0, z]) - R @ AIM_MM, "led", seed)


def test_robust_finds_all_eight_centres_shroud_included_in_a_simulated_scene():
    """The J1772 shroud (circle 10) is measured on the arcs between its sleeves: all 8 centres."""
    f = _sim_frame(5.0, -4.0, 2.0)
    tr = run(f, Params())
    assert tr.ok, tr.reason
    assert tr.n_points == 8 and 10 in tr.circles and {3, 4} <= set(tr.circles)
    assert np.linalg.norm(tr.pose.t_mm - f.truth.t_mm) < 1.0
    assert rotation_angle_deg(tr.pose.R, f.truth.R) < 1.0


def test_robust_measures_the_pins_at_their_depth_in_a_steep_view():
    """Seen obliquely, a DC pin shows its side: its tip is found 5 mm down, on the side away from it."""
    f = _sim_frame(12.0, 10.0, z=300.0, seed=4)
    tr = run(f, Params())
    assert tr.ok, tr.reason
    for cid in (3, 4):
        assert cid in tr.circles
        fit = tr.fits[tr.circles[cid]]
        tip = np.array(f.truth.extra["ellipse_centres_px"][str(cid)])  # the pin tip's ellipse, exactly
        assert fit.source == "edges" and np.hypot(*(np.array(fit.center) - tip)) < 0.75


def test_edge_rays_inside_an_excluded_disc_are_not_cast():
    """Tubes crowding most of a rim (the sleeves in the shroud) drag an unmasked fit; masked, the
    rays between them give the centre."""
    import cv2

    from ccs_pose.edges import measure_centres

    img = np.full((200, 200), 120.0, np.float32)
    cv2.circle(img, (100 * 16, 100 * 16), 40 * 16, 20, -1, cv2.LINE_AA, 4)  # a dark bore
    tubes = []
    for a in np.radians([30, 90, 150, 220, 320]):  # five bright tubes over its rim, like sleeves 5–9
        c = (100 + 34 * np.cos(a), 100 + 34 * np.sin(a))
        cv2.circle(img, (round(c[0] * 16), round(c[1] * 16)), 14 * 16, 230, -1, cv2.LINE_AA, 4)
        tubes.append([c[0], c[1], 16.0])
    gray = cv2.GaussianBlur(img, (0, 0), 1.0)
    guess = [((101.5, 98.5), (40.0, 40.0), 0.0)]
    plain = measure_centres(gray, (0, 0), guess, n_rays=96)[0]
    masked = measure_centres(gray, (0, 0), guess, n_rays=96, exclude=[np.array(tubes)])[0]
    assert masked is not None and np.hypot(masked.center[0] - 100.0, masked.center[1] - 100.0) < 0.2
    assert masked.rms_px < 0.3 and 0.2 < len(masked.points) / 96 < 0.6  # only the free arcs
    assert plain is None or plain.rms_px > 0.6 or np.hypot(plain.center[0] - 100.0, plain.center[1] - 100.0) > 0.5


def test_rays_near_the_image_border_are_not_measured_on_replicated_pixels():
    """An ellipse whose rays cross the crop's edge keeps only the rays inside (the rest would
    read the border's replicated pixels); the shortcut that skips the per-ray test for
    ellipses clear of the border gives the same answer as the test itself."""
    from ccs_pose.edges import _clear_of_border, _segments_inside, ellipse_points, measure_centres

    img = np.full((120, 160), 200.0, np.float32)
    cv2.circle(img, (150 * 16, 60 * 16), 30 * 16, 40, -1, cv2.LINE_AA, 4)  # a bore cut by the right edge
    gray = cv2.GaussianBlur(img, (0, 0), 1.0)
    cut = measure_centres(gray, (0, 0), [((150.0, 60.0), (30.0, 30.0), 0.0)], n_rays=96, min_support=0.0)[0]
    assert cut is not None and np.all(cut.points[:, 0] <= 159.0) and len(cut.points) < 70
    rng = np.random.default_rng(3)
    n_clear = 0
    for _ in range(400):
        c = rng.uniform(0, 1, (1, 2)) * [160, 120]
        ax = np.sort(rng.uniform(2, 30, (1, 2)), axis=1)[:, ::-1]
        hw = 1.5 + 0.45 * ax.min(axis=1)
        P, N = ellipse_points(c, ax, rng.uniform(0, 180, 1), 48)
        offs = np.linspace(-1, 1, 13)[None, None, :] * hw[:, None, None]
        Sx, Sy = P[..., 0, None] + offs * N[..., 0, None], P[..., 1, None] + offs * N[..., 1, None]
        if _clear_of_border(c, ax, hw, gray.shape):
            n_clear += 1
            assert _segments_inside(Sx, Sy, 159, 119).all()
    assert n_clear > 50


def test_match_falls_back_to_the_dc_bores_when_nothing_else_was_found():
    R, t = rotation_from_euler_deg(12, -10, 0), np.array([0.0, 0.0, 330.0])
    K = draw_socket().intrinsics.K
    pred = predict_circles(R, t, K, {c: (*CIRCLES[c].center_mm, CIRCLES[c].radius_mm) for c in (1, 2, 3, 4)})
    cands = [Candidate(i, p["ellipse"][0], sum(p["ellipse"][1]) / 2) for i, p in enumerate(pred.values())]
    assert match(cands, 9.5 * 700 / 330) is None  # two distinct centres: no pattern by default
    pair = match(cands, 9.5 * 700 / 330, min_distinct=2)
    assert pair is not None and pair.circles == {1: 0, 2: 1, 3: 2, 4: 3}


def test_dc_pair_fallback_is_not_outscored_by_two_junk_candidates():
    """Seeded by the bores or their pins only, the fallback takes bore 2 and both pins over a junk
    pair that happens to fit two sleeves (a pin's contour runs round its bright halo: 30 % too large)."""
    R, t = rotation_from_euler_deg(4, 14, 0), np.array([0.0, 0.0, 420.0])
    K = draw_socket().intrinsics.K
    pred = predict_circles(R, t, K, {c: (*CIRCLES[c].center_mm, CIRCLES[c].radius_mm) for c in CIRCLES})
    e = {c: (pred[c]["ellipse"][0], sum(pred[c]["ellipse"][1]) / 2) for c in pred}
    cands = [Candidate(0, e[2][0], e[2][1]), Candidate(1, e[3][0], 1.3 * e[3][1]),
             Candidate(2, e[4][0], 1.3 * e[4][1]),
             Candidate(3, e[9][0] + (15.0, 9.0), e[9][1]), Candidate(4, e[5][0] + (15.0, 9.0), e[5][1])]
    junk = match(cands, 9.5 * 700 / 420, min_distinct=2)  # any anchor, the usual size tolerance
    assert junk is not None and {9, 5} <= set(junk.circles)
    pair = match(cands, 9.5 * 700 / 420, min_distinct=2, anchors=((1, 2), (3, 4)), size_tol=0.45)
    assert pair is not None and {2: 0, 3: 1, 4: 2}.items() <= pair.circles.items()
    assert not {9, 5} & set(pair.circles)


def test_plane_pose_from_the_two_dc_centres_and_the_face_plane_predicts_the_j1772_part():
    """Two centres cannot show a 14° tilt; with the depth map's face plane they predict the
    sleeves 40 mm away within a pixel and a half, close enough for their edges."""
    from ccs_pose.robust import plane_pose
    from ccs_pose.robust.predict import at_depth

    f = _sim_frame(14.0, -6.0, 4.0, z=400.0, seed=8)
    tc = {int(k): np.array(v) for k, v in f.truth.extra["ellipse_centres_px"].items()}
    R, t = plane_pose(f, Params(), {1: tc[1], 2: tc[2]})
    assert rotation_angle_deg(R, f.truth.R) < 2.0
    pred = at_depth(R, t, f.intrinsics.K, Params())
    assert max(np.hypot(*(pred[c].centre - tc[c])) for c in (5, 6, 7, 8, 9)) < 1.5
    assert plane_pose(dataclasses.replace(f, depth_mm=None), Params(), {1: tc[1], 2: tc[2]}) is None
    # a centre taken from a neighbour's edge does not lie where the others put it: it is dropped
    R2, _ = plane_pose(f, Params(), {1: tc[1], 2: tc[2], 9: tc[9] + (6.0, -5.0)})
    assert rotation_angle_deg(R2, R) < 0.5


def test_the_flange_in_the_face_plane_sharpens_the_tilt_on_simulated_scenes():
    """The depth sampled on the housing flange too, twice as far out to the sides as the face:
    on the same rendered frames (350–450 mm, where stereo depth is poorest) the socket's normal
    is closer to the truth than from the face alone."""
    from ccs_pose.sim.config import SceneConfig
    from ccs_pose.sim.sim_source import SimSource

    config = SceneConfig(conditions=("led", "daylight"), distance_mm=(350.0, 450.0))
    errors = {1: [], 0: []}
    for frame in SimSource("random", frames=16, seed=5, config=config):
        if frame.rects.upper is None:
            continue
        n_true = np.asarray(frame.truth.R)[:, 2]
        for flange, errs in errors.items():
            tr = run(frame, Params(depth_plane_flange=flange))
            if tr.pose is not None:
                errs.append(np.degrees(np.arccos(min(1.0, float(np.asarray(tr.pose.R)[:, 2] @ n_true)))))
    assert len(errors[1]) >= 12 and len(errors[0]) >= 12
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()}
    assert rms[1] < 0.75 * rms[0], rms


@pytest.mark.parametrize("roll", [-13.0, 11.0])
def test_one_box_rolled_socket_is_found_by_turning_the_box(roll):
    """One box shows no roll: the first look at roll 0 misses a socket rolled by 11–13°, and
    the looks turned by ±6° and ±12° find it, DC part included (the crop reaches it)."""
    from ccs_pose.sim import render
    from ccs_pose.sim.trajectory import AIM_MM

    R = rotation_from_euler_deg(5.0, -6.0, roll)
    t = np.array([0.0, 0.0, 330.0]) - R @ AIM_MM
    frame = render(R, t, "led", 4)
    one = dataclasses.replace(frame, rects=Rectangles(frame.rects.upper, None))
    # without the pins' blobs (robust/pins.py), which place the pattern from the box at roll 0
    tr = run(one, Params(dark_pins=0))
    assert tr.ok, tr.reason
    assert "turned" in tr.notes["match"]
    for look in (tr, run(one, Params())):
        assert look.ok, look.reason
        assert look.n_points >= 7 and {1, 2} <= set(look.circles)
        assert np.linalg.norm(look.pose.t_mm - t) < 1.5 and rotation_angle_deg(look.pose.R, R) < 1.0


def test_predicted_ellipses_are_where_the_projected_circles_are():
    """Each circle's predicted ellipse (through its dual conic) passes through the circle's projected
    points, and its centre and perspective offset are those of the projected points' ellipse."""
    from ccs_pose.conics import centre_offsets, plane_homography

    K = draw_socket().intrinsics.K
    a = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    circles = {c: (*CIRCLES[c].center_mm, CIRCLES[c].radius_mm) for c in CIRCLES}
    for pitch, yaw, roll, z in ((0, 0, 0, 300), (15, -15, 10, 220), (-22, 18, -30, 600)):
        R, t = rotation_from_euler_deg(pitch, yaw, roll), np.array([20.0, -10.0, z])
        pred = predict_circles(R, t, K, circles)
        offsets = centre_offsets(plane_homography(R, t, K), circles)
        assert set(pred) == set(circles)
        for j, (cid, (cx, cy, r)) in enumerate(circles.items()):
            X = np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a), np.zeros_like(a)]) @ R.T + t
            uv = (X / X[:, 2:]) @ K.T
            (c, (major, minor), angle) = pred[cid]["ellipse"]
            th = np.radians(angle)  # the points in the ellipse's own axes lie on its unit circle
            d = uv[:, :2] - c
            u, v = d @ [np.cos(th), np.sin(th)], d @ [-np.sin(th), np.cos(th)]
            assert np.max(np.abs(np.hypot(u / major, v / minor) - 1)) < 1e-9
            centre = np.array([cx, cy, 0.0]) @ R.T + t
            assert np.allclose(pred[cid]["centre_px"], (K @ (centre / centre[2]))[:2], atol=1e-9)
            assert np.allclose(offsets[j], pred[cid]["centre_px"] - c, atol=1e-9)


def test_a_circle_seen_square_on_has_angle_zero():
    """Where the rays start on a circle should not depend on the rounding of a zero-width axis difference."""
    K = draw_socket().intrinsics.K
    pred = predict_circles(np.eye(3), np.array([3.0, -7.0, 350.0]), K, {1: (5.0, 9.0, 6.0), 10: (0.0, -1.76, 12.0)})
    assert all(p["ellipse"][2] == 0.0 for p in pred.values())
    turned = predict_circles(rotation_from_euler_deg(0.0, 20.0, 0.0), np.array([0.0, 0.0, 350.0]), K,
                             {1: (0.0, 0.0, 6.0)})
    (major, minor), angle = turned[1]["ellipse"][1:]
    assert minor < 0.95 * major and abs(angle - 90.0) < 1.0  # turned about the vertical: the horizontal axis shrinks


def test_the_robust_methods_timings_name_its_own_steps_and_add_up_to_no_more_than_the_run():
    """``bench pipeline`` reads the steps from the trace: each is timed apart (no stage inside
    another), so they show where the time goes and their sum never exceeds the run's."""
    import time

    f = _sim_frame(8.0, -5.0, 3.0, seed=4)
    t0 = time.perf_counter()
    tr = run(f, Params())
    wall_ms = (time.perf_counter() - t0) * 1e3
    assert tr.ok
    assert {"preprocess", "tilt", "predict", "edges", "pnp", "fuse", "trust"} <= set(tr.timings_ms)
    assert all(v >= 0 for v in tr.timings_ms.values()) and sum(tr.timings_ms.values()) <= wall_ms
    search = run(f, Params(boxes_first=0))  # no shortcut: the contour search's stages too
    assert {"contours", "fit", "classify", "edges", "pnp"} <= set(search.timings_ms)


def _lit_variant_frames(n: int = 16, seed: int = 19):
    """Rendered lit frames (daylight, glare) of four inlet families, 250-450 mm, tilted up to ±10°."""
    from ccs_pose.sim import render
    from ccs_pose.sim.trajectory import AIM_MM
    from ccs_pose.sim.variants import draw_variant

    rng = np.random.default_rng(seed)
    for i in range(n):
        family, condition = ("chamfer1", "housing", "material", "default")[i % 4], ("daylight", "glare")[i % 2]
        R = rotation_from_euler_deg(*rng.uniform(-10.0, 10.0, 3))
        t = np.array([0.0, 0.0, rng.uniform(250.0, 450.0)]) - R @ AIM_MM
        yield render(R, t, condition, [seed, i], variant=draw_variant(family, np.random.default_rng([seed, i]), True))


def test_on_lit_frames_the_shroud_and_the_dc_bores_are_found_from_the_pose():
    """Re-measured from PnP's pose, the shroud (10) may keep fewer rays between its sleeves and the
    large rims (1, 2, 10) a rounder edge: on rendered daylight and glare frames all but a few of
    the 160 circles are found (without those gates, as before them, fewer), and the pose stays
    within a degree."""
    # both without the rims placed by their integrated step (``measure.rims_by_step``), which finds
    # the shroud where the gates' edges do not
    now = Params(lit_rims_by_step=0)
    before = now.replace(shroud_min_support=0.0, large_rim_max_rms_px=0.0, weigh_centres=0)
    found = {"now": 0, "before": 0}
    for frame in _lit_variant_frames():
        tr = run(frame, now)
        assert tr.ok and tr.n_points >= 7, (frame.name, tr.reason, sorted(tr.circles))
        assert rotation_angle_deg(tr.pose.R, frame.truth.R) < 1.5
        found["now"] += len(tr.circles)
        found["before"] += len(run(frame, before).circles)
    # 158 of 160 under today's OpenCV, 156–157 under the oldest pyproject admits (its renders differ)
    assert found["now"] >= 16 * 10 - 5 and found["before"] < found["now"], found


def test_lit_poses_at_300_to_450_mm_keep_position_rms_within_0_6_mm_and_rotation_within_0_65_deg():
    """The accuracy a user is promised on lit frames (daylight, LED; four inlet families, ±10°,
    300–450 mm, where stereo depth is poorest): every frame gives a pose from six centres or more,
    3-D position RMS within 0.6 mm and orientation RMS within 0.65° (the face plane decides the
    tilt, PnP's centres the roll, both the distance)."""
    from ccs_pose.sim import render
    from ccs_pose.sim.trajectory import AIM_MM
    from ccs_pose.sim.variants import draw_variant

    rng = np.random.default_rng(23)
    pos, rot = [], []
    for i in range(48):
        family, condition = ("chamfer1", "chamfer2", "default", "housing")[i % 4], ("daylight", "led")[i % 2]
        R = rotation_from_euler_deg(*rng.uniform(-10.0, 10.0, 3))
        t = np.array([0.0, 0.0, rng.uniform(300.0, 450.0)]) - R @ AIM_MM
        frame = render(R, t, condition, [23, i], variant=draw_variant(family, np.random.default_rng([23, i]), True))
        tr = run(frame, Params())
        assert tr.ok and tr.n_points >= 6, (i, tr.reason)
        pos.append(np.linalg.norm(tr.pose.t_mm - frame.truth.t_mm))
        rot.append(rotation_angle_deg(tr.pose.R, frame.truth.R))
    assert np.sqrt(np.mean(np.square(pos))) < 0.6 and np.sqrt(np.mean(np.square(rot))) < 0.65, (pos, rot)
