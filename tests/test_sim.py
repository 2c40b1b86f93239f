"""The simulator: geometry where cv2.projectPoints puts it, depth on the right planes,
reproducible bytes, the thesis's conditions, trajectories, the source and the command."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from ccs_pose.dataset import list_names, read_frame
from ccs_pose.geometry import project, robot_from_pose, rotation_from_euler_deg
from ccs_pose.model import CENTRES_MM, CIRCLES
from ccs_pose.sim import (
    SceneConfig,
    SimSource,
    approach,
    circle_centre_3d,
    protocol_labels,
    random_poses,
    render,
    thesis_protocol,
)
from ccs_pose.sim.depth import BASELINE_MM
from ccs_pose.sim.detector import detect
from ccs_pose.sim.raster import Canvas, unique_rows
from ccs_pose.sim.trajectory import AIM_MM, in_image

K = np.array([[700.0, 0.0, 640.0], [0.0, 700.0, 360.0], [0.0, 0.0, 1.0]])


def pose(pitch: float = 0.0, yaw: float = 0.0, roll: float = 0.0, z: float = 330.0) -> tuple[np.ndarray, np.ndarray]:
    R = rotation_from_euler_deg(pitch, yaw, roll)
    return R, np.array([0.0, 0.0, z]) - R @ AIM_MM


def rim_centre_px(gray: np.ndarray, centre: np.ndarray, radius_px: float) -> np.ndarray:
    """Centre of the ellipse fitted to the strongest edge on rays across a rim, sub-pixel."""
    g = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), 1.0)
    pts = []
    for a in np.linspace(0, 2 * np.pi, 90, endpoint=False):
        d = np.array([math.cos(a), math.sin(a)])
        s = np.linspace(radius_px - 5, radius_px + 5, 41)
        xy = centre + s[:, None] * d
        prof = cv2.remap(g, xy[:, 0].astype(np.float32).reshape(1, -1), xy[:, 1].astype(np.float32).reshape(1, -1),
                         cv2.INTER_LINEAR).ravel()
        grad = np.gradient(prof)
        k = int(np.argmax(grad))  # dark inside → bright face outside
        if 0 < k < len(s) - 1:
            den = grad[k - 1] - 2 * grad[k] + grad[k + 1]
            off = 0.5 * (grad[k - 1] - grad[k + 1]) / den if den != 0 else 0.0
            pts.append(centre + (s[k] + off * (s[1] - s[0])) * d)
    pts = np.array(pts, np.float32)
    # Where the far wall is in view (tilted), it can be as bright as the face and the strongest
    # edge on those rays is the wall's foot, not the rim: fit, keep the 60 % of points closest
    # to the fit, refit (twice).
    for _ in range(3):
        (u, v), (a, b), ang = cv2.fitEllipseDirect(pts)
        tt, th = np.linspace(0, 2 * np.pi, 360, endpoint=False), math.radians(ang)
        poly = np.stack([u + 0.5 * a * np.cos(tt) * math.cos(th) - 0.5 * b * np.sin(tt) * math.sin(th),
                         v + 0.5 * a * np.cos(tt) * math.sin(th) + 0.5 * b * np.sin(tt) * math.cos(th)], axis=1)
        dist = np.min(np.linalg.norm(pts[:, None, :] - poly[None, :, :], axis=2), axis=1)
        pts = pts[dist <= np.quantile(dist, 0.6)]
    return np.array([u, v])


# --------------------------------------------------------------------------- geometry
def test_render_truth_centres_are_projectpoints_of_the_model():
    R, t = pose(6.0, -9.0, 4.0, 300.0)
    f = render(R, t, "led", 1)
    expect = cv2.projectPoints(CENTRES_MM.reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K, np.zeros(5))[0].reshape(-1, 2)
    assert np.allclose(f.truth.centres_px, expect, atol=1e-6)
    assert np.allclose(f.truth.extra["K"], K)
    assert f.truth.extra["robot"] == pytest.approx(robot_from_pose(R, t))
    for cid in (1, 7, 10):  # the image ellipse's centre, not the projected centre, under perspective
        c = CIRCLES[cid]
        rim = np.array([[c.center_mm[0] + c.radius_mm * math.cos(a), c.center_mm[1] + c.radius_mm * math.sin(a), 0.0]
                        for a in np.linspace(0, 2 * np.pi, 64, endpoint=False)])
        (eu, ev), _, _ = cv2.fitEllipseDirect(project(rim, R, t, K).astype(np.float32))
        assert f.truth.extra["ellipse_centres_px"][str(cid)] == pytest.approx([eu, ev], abs=0.01)
        want = project(np.array([[*c.center_mm, 0.0]]), R, t, K)[0]
        assert f.truth.extra["circles_px"][str(cid)] == pytest.approx(want)


@pytest.mark.parametrize("angles", [(0.0, 0.0, 0.0), (10.0, -15.0, 5.0), (-12.0, 8.0, -3.0)])
def test_render_rim_outline_is_the_projected_ellipse(angles):
    """Painted outline of the DC bores (the face's pixels end there): ellipse centre within
    0.15 px of the centre of the ellipse projectPoints gives for the rim, at any tilt."""
    from ccs_pose.sim.car import car
    from ccs_pose.sim.lighting import Shader, sample_lighting
    from ccs_pose.sim.scene import SceneDrawer
    from ccs_pose.sim.socket3d import BLACK_PLASTIC

    R, t = pose(*angles, z=300.0)
    canvas = Canvas(np.zeros((720, 1280, 3), np.uint8), R, t, K)
    shader = Shader(sample_lighting("led", np.random.default_rng(0), canvas.cam_pos, R), canvas.cam_pos)
    shader.auto_expose(car(0).paint, BLACK_PLASTIC)
    SceneDrawer(canvas, shader, car(0)).draw()
    for cid in (1, 2):
        c = CIRCLES[cid]
        rim_mm = [[c.center_mm[0] + c.radius_mm * math.cos(a), c.center_mm[1] + c.radius_mm * math.sin(a), 0.0]
                  for a in np.linspace(0, 2 * np.pi, 64, endpoint=False)]
        rim_px = project(np.array(rim_mm), R, t, K)
        (eu, ev), _, _ = cv2.fitEllipseDirect(rim_px.astype(np.float32))
        outside = project(np.array([[c.center_mm[0], c.center_mm[1] - c.radius_mm - 1.5, 0.0]]), R, t, K)[0]
        face = canvas.label[int(round(outside[1])), int(round(outside[0]))]
        u, v, r = int(eu), int(ev), int(c.radius_mm * 700 / 300) + 6
        _, comp = cv2.connectedComponents((canvas.label[v - r:v + r, u - r:u + r] != face).astype(np.uint8))
        hole = (comp == comp[int(round(ev)) - v + r, int(round(eu)) - u + r]).astype(np.uint8)
        cnt = max(cv2.findContours(hole, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0], key=len)
        (hu, hv), _, _ = cv2.fitEllipseDirect((cnt.reshape(-1, 2) + (u - r, v - r)).astype(np.float32))
        assert math.hypot(hu - eu, hv - ev) < 0.15, (cid, (hu, hv), (eu, ev))


@pytest.mark.parametrize("angles, tol", [((0.0, 0.0, 0.0), 0.5), ((10.0, -15.0, 5.0), 1.5)])
def test_render_image_shows_the_rims_at_their_projection(angles, tol):
    """In the final image (noise, blur, lights), the strongest edge round each DC bore fits an
    ellipse centred on the truth's image-ellipse centre. Tilted, the 1.4 px wide rounded rim
    is bright on some sides and dark on others, so the edge sits on either of its two
    borders: hence the looser tolerance there."""
    R, t = pose(*angles, z=300.0)
    f = render(R, t, "led", 3)
    gray = cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY)
    for cid in (1, 2):
        c = CIRCLES[cid]
        truth = np.array(f.truth.extra["ellipse_centres_px"][str(cid)])
        got = rim_centre_px(gray, truth, c.radius_mm * 700.0 / float((R @ np.array([*c.center_mm, 0.0]) + t)[2]))
        assert np.linalg.norm(got - truth) < tol, (cid, got, truth)


def test_render_parallax_moves_pins_against_rims():
    """Tilted, the DC pin tip (5 mm deep) projects away from its rim's centre, as on the real part."""
    R, t = pose(0.0, 15.0, 0.0)
    f = render(R, t, "led", 2)
    rim = np.array(f.truth.extra["circles_px"]["1"])
    pin = np.array(f.truth.extra["circles_px"]["3"])
    assert np.allclose(pin, project(circle_centre_3d(3)[None], R, t, K)[0])
    assert np.linalg.norm(pin - rim) > 1.5


# --------------------------------------------------------------------------- depth
def test_depth_on_the_flange_is_the_plane_at_the_pose_within_the_noise():
    R, t = pose(8.0, -12.0, 3.0, 320.0)
    f = render(R, t, "led", 5)
    pts = np.array([[x, y, 8.0] for x in (-30.0, 30.0) for y in (-20.0, 0.0, 30.0, 55.0)])  # flange, off the screws
    uv = project(pts, R, t, K)
    z_true = (pts @ R.T + t)[:, 2]
    got = np.array([f.depth_mm[int(round(v)), int(round(u))] for u, v in uv])
    sigma = z_true ** 2 * 0.5 / (700.0 * BASELINE_MM)
    ok = np.isfinite(got)
    assert ok.sum() >= 6
    assert np.all(np.abs(got[ok] - z_true[ok]) < 5 * sigma[ok] + 0.2)


def test_depth_bores_are_deeper_than_the_face_and_some_pixels_are_invalid():
    """Where stereo can see into the DC bores (their lit floor), the depth is ~20 mm behind the
    face; their dark texture-less parts, like other blotches, are invalid (NaN)."""
    R, t = pose(z=300.0)
    f = render(R, t, "led", 6)
    d = f.depth_mm
    face_uv = project(np.array([[0.0, 24.0, 0.0]]), R, t, K)[0]  # web between shroud ring and DC boss
    u, v = (int(round(x)) for x in face_uv)
    face = float(np.nanmedian(d[v - 2:v + 3, u - 2:u + 3]))
    assert face == pytest.approx((R @ np.array([0.0, 24.0, 3.0]) + t)[2], abs=3.0)
    for cid in (1, 2):
        c = CIRCLES[cid]
        rim = np.array([[c.center_mm[0] + 8.0 * math.cos(a), c.center_mm[1] + 8.0 * math.sin(a), 0.0]
                        for a in np.linspace(0, 2 * np.pi, 48, endpoint=False)])
        mask = np.zeros(d.shape, np.uint8)
        cv2.fillPoly(mask, [np.round(project(rim, R, t, K)).astype(np.int32)], 1)
        inside = d[mask.astype(bool)]
        assert np.nanmax(inside) - face > 12.0
        assert np.isnan(inside).mean() > 0.2
    assert np.all(d[np.isfinite(d)] > 0) and d.dtype == np.float32


# --------------------------------------------------------------------------- reproducibility
def test_render_same_seed_same_bytes_other_seed_other_bytes():
    R, t = pose(5.0, 5.0, 0.0)
    a, b, c = render(R, t, "daylight", 11), render(R, t, "daylight", 11), render(R, t, "daylight", 12)
    assert a.image.tobytes() == b.image.tobytes()
    assert np.array_equal(a.depth_mm, b.depth_mm, equal_nan=True)
    assert a.rects == b.rects and a.truth.to_dict() == b.truth.to_dict()
    assert a.image.tobytes() != c.image.tobytes()


def test_render_rejects_what_is_not_a_pose():
    R, t = pose()
    with pytest.raises(ValueError, match="rotation"):
        render(2 * R, t)
    with pytest.raises(ValueError, match="100 mm"):
        render(R, np.array([0.0, 0.0, 50.0]))
    with pytest.raises(ValueError, match="condition"):
        render(R, t, "moonlight")


# --------------------------------------------------------------------------- conditions
def test_conditions_dark_is_dark_and_glare_burns_out_part_of_the_socket():
    R, t = pose(z=300.0)
    frames = {c: render(R, t, c, 4, SceneConfig(car=1)) for c in ("led", "dark", "glare")}
    up = frames["led"].truth.extra["rects_exact"]["upper"]
    lo = frames["led"].truth.extra["rects_exact"]["lower"]
    x1, y1, x2, y2 = int(lo[0]), int(up[1]), int(lo[2]), int(lo[3])
    crop = {c: cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY)[y1:y2, x1:x2] for c, f in frames.items()}
    assert crop["dark"].mean() < 0.5 * crop["led"].mean()
    assert (crop["glare"] >= 250).mean() > 0.02 > (crop["led"] >= 250).mean()


def test_detector_encloses_the_parts_and_fails_more_in_the_dark():
    R, t = pose(4.0, -6.0, 2.0)
    canvas = Canvas(np.zeros((720, 1280, 3), np.uint8), R, t, K)
    rng = np.random.default_rng(0)
    both = detect(canvas, "led", rng, 0.0)
    centres = project(np.array([circle_centre_3d(c) for c in range(1, 11)]), R, t, K)
    assert all(both.upper.contains(*centres[c - 1]) for c in (5, 6, 7, 8, 9, 10))
    assert all(both.lower.contains(*centres[c - 1]) for c in (1, 2, 3, 4))
    assert both.lower.width > both.upper.width  # the thesis's crop takes its columns from the lower box
    counts = {c: [detect(canvas, c, rng, 2.0).count for _ in range(300)] for c in ("led", "dark")}
    assert counts["led"].count(2) > 280
    assert counts["dark"].count(1) > 20 and counts["dark"].count(0) > 10
    faint = [detect(canvas, "led", rng, 2.0, cnr=3.0).count for _ in range(300)]
    assert 100 < faint.count(0) < 200  # halfway up the Rose ramp: half the frames get nothing
    assert all(detect(canvas, "led", rng, 2.0, cnr=0.9).count == 0 for _ in range(50))


def test_a_socket_the_image_does_not_show_gets_no_rectangles():
    """Complete darkness: the rims sit below the noise, so the emulated network finds nothing."""
    R, t = pose(3.0, -4.0, 1.0)
    lit, dark = render(R, t, "led", 9), render(R, t, "dark", 9)
    assert lit.truth.extra["rim_cnr"] > 5.0 and lit.rects.count == 2
    assert dark.truth.extra["rim_cnr"] < 1.0 and dark.rects.count == 0


# --------------------------------------------------------------------------- trajectories and source
def test_random_poses_stay_in_range_and_in_the_image():
    poses = random_poses(60, 3, (250.0, 400.0), 12.0)
    intr = SceneConfig().intrinsics
    for R, t in poses:
        r = robot_from_pose(R, t)
        assert max(abs(r["roll"]), abs(r["pitch"]), abs(r["yaw"])) <= 12.0 + 1e-9
        assert 250.0 - 1e-6 <= (R @ AIM_MM + t)[2] <= 400.0 + 1e-6
        assert in_image(R, t, intr, 1280, 720)


def test_thesis_protocol_has_18_positions_and_opposite_angle_sweeps():
    poses, labels = thesis_protocol(), protocol_labels()
    assert len(poses) == len(labels) == 36 and labels[18] == "roll-15"
    assert all(np.allclose(R, np.eye(3)) for R, _ in poses[:18])
    assert len({tuple(np.round(t, 6)) for _, t in poses[:18]}) == 18
    for (R, t), lab in zip(poses[18:], labels[18:]):
        axis, angle = lab.rstrip("+-0123456789.") , float(lab[len(lab.rstrip("+-0123456789.")):])
        assert robot_from_pose(R, t)[axis] == pytest.approx(-angle, abs=1e-9)


def test_approach_is_smooth_and_ends_aligned_in_front_of_the_socket():
    poses = approach(90, 4)
    steps = [np.linalg.norm(b[1] - a[1]) for a, b in zip(poses, poses[1:])]
    assert max(steps) < 12.0
    end = robot_from_pose(*poses[-1])
    assert end["x"] == pytest.approx(200.0, abs=0.5) and max(abs(end[a]) for a in ("roll", "pitch", "yaw")) < 0.3


def test_sim_source_frames_carry_index_time_truth_and_stop_on_close():
    with SimSource("random", frames=3, seed=2, fps=10.0) as src:
        frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2] and [f.timestamp_s for f in frames] == [0.0, 0.1, 0.2]
    assert all(f.truth is not None and f.depth_mm is not None for f in frames)
    assert [f.truth.condition for f in frames] == ["led", "daylight", "dark"]
    src = SimSource("approach", seed=2)
    it = iter(src)
    next(it)
    src.close()
    assert list(it) == []
    with pytest.raises(ValueError, match="trajectory"):
        SimSource("teleport")


def test_an_approach_keeps_one_car_and_one_light_and_the_next_may_change_them():
    """A robot closes in on one car: its body (and the reflection in its paint) stays for the approach."""
    frames = list(SimSource("approach", frames=6, seed=5, approach_frames=3))
    cars = [f.truth.extra["car"] for f in frames]
    conds = [f.truth.condition for f in frames]
    assert cars[0] == cars[1] == cars[2] and cars[3] == cars[4] == cars[5]
    assert conds[:3] == ["led"] * 3 and conds[3:] == ["daylight"] * 3


def test_render_into_given_arrays_gives_the_same_bytes_there():
    """The render process renders straight into shared memory: same frame, in the given arrays."""
    R, t = pose(4.0, -6.0, 3.0, 320.0)
    ref = render(R, t, "led", 7)
    image, depth = np.zeros((720, 1280, 3), np.uint8), np.zeros((720, 1280), np.float32)
    f = render(R, t, "led", 7, out=(image, depth))
    assert f.image is image and f.depth_mm is depth
    assert np.array_equal(image, ref.image) and np.array_equal(depth, ref.depth_mm, equal_nan=True)
    with pytest.raises(ValueError, match="out depth"):
        render(R, t, "led", 7, out=(image, depth[:, :-1]))


def test_render_process_gives_the_same_frames_and_stops_its_child():
    """live renders in a child process: same bytes as in-process, and nothing left running."""
    import psutil

    here = list(SimSource("approach", frames=3, seed=4))
    away = list(SimSource("approach", frames=3, seed=4, render_process=True))
    assert [f.name for f in away] == [f.name for f in here]
    for a, b in zip(here, away):
        assert np.array_equal(a.image, b.image) and np.array_equal(a.depth_mm, b.depth_mm, equal_nan=True)
        assert a.rects == b.rects and a.truth.to_dict() == b.truth.to_dict()
    it = iter(SimSource("approach", seed=4, render_process=True))  # endless, left early
    next(it)
    it.close()
    assert not [c for c in psutil.Process().children() if "ccs_pose.sim.render_child" in c.cmdline()]


def test_render_process_runs_on_one_thread():
    """It shares two cores with the pipeline and Rerun's writer: no idle BLAS threads spinning."""
    import psutil

    it = iter(SimSource("approach", seed=4, render_process=True))
    next(it)  # a frame rendered: numpy and OpenCV are loaded and have run
    try:
        child, = [c for c in psutil.Process().children() if "ccs_pose.sim.render_child" in c.cmdline()]
        assert child.num_threads() == 1
    finally:
        it.close()


def test_render_process_that_dies_ends_the_sim_source_cleanly(monkeypatch):
    from ccs_pose.sim import process
    from ccs_viz.sources import open_source

    monkeypatch.setattr(process, "CHILD", "ccs_pose.sim.no_such_module")  # the child cannot start
    with open_source("sim", frames=5, seed=1) as src:
        got = list(src)
    assert got == [] and "render process ended unexpectedly" in src.end_reason


# --------------------------------------------------------------------------- command
def test_simulate_command_writes_a_dataset_read_back_with_its_truth(tmp_path):
    from ccs_viz.commands.simulate import simulate

    out = tmp_path / "sim"
    res = CliRunner().invoke(simulate, [str(out), "--frames", "3", "--seed", "9", "--conditions", "led,dark",
                                        "--distance", "250:300", "--angles", "5", "--quiet"])
    assert res.exit_code == 0, res.output
    names = list_names(out)
    assert names == ["0000", "0001", "0002"] and (out / "gt" / "0002.json").is_file()
    for i, name in enumerate(names):
        f = read_frame(out, name)
        tr = f.truth
        assert tr.condition == ("led", "dark")[i % 2] and tr.centres_px.shape == (8, 2)
        assert np.allclose(tr.centres_px, project(CENTRES_MM, tr.R, tr.t_mm, K), atol=1e-6)
        assert 250.0 - 1e-6 <= (tr.R @ AIM_MM + tr.t_mm)[2] <= 300.0 + 1e-6
        assert f.depth_mm.shape == (720, 720 * 16 // 9) and f.rects.count in (0, 1, 2)
    again = CliRunner().invoke(simulate, [str(out), "--frames", "1"])
    assert again.exit_code != 0 and "--force" in str(again.exception or again.output)


def test_unique_rows_is_np_unique_over_rows_with_first_indices_and_inverse():
    rng = np.random.default_rng(1)
    for _ in range(200):
        key = rng.integers(-2, 3, (int(rng.integers(1, 60)), 4)).astype(float)
        key[rng.random(key.shape) < 0.15] = -0.0  # equal to 0.0: merged, the earliest row kept, as np.unique does
        want = np.unique(key, axis=0, return_index=True, return_inverse=True)
        got = unique_rows(key)
        assert got[0].tobytes() == want[0].tobytes()
        assert np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2].ravel())
