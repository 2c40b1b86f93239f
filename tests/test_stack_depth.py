"""The face plane on a still run's mean depth (``Params.stack_depth``, ``ccs_pose.stack``): lit crops
are held for their depth, the mean is per pixel over valid samples, it claims no gain where the
depth noise repeats, and a clip or a full replay rebuilds the same mean."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from click.testing import CliRunner
from sessions import record_to

from ccs_pose import Params
from ccs_pose.frame import Frame
from ccs_pose.geometry import R_from_rvec
from ccs_pose.sim import render
from ccs_pose.sim.variants import draw_variant
from ccs_pose.stack import Stack, depth_sums
from ccs_viz.cli import cli
from ccs_viz.reading.rrd import open_recording
from ccs_viz.recording.recorder import live_items, record

from drawing import PICKED_UNDER_THIS_OPENCV

POSE = (np.array([0.12, -0.15, 0.05]), np.array([-8.0, 5.0, 380.0]))
"""A still socket 380 mm away, tilted some 11°: far enough for the face plane's noise to show."""


def _lit_hold(n: int, seed: int = 3991, same_depth: bool = False) -> list[Frame]:
    """``n`` led frames of a socket standing still, each its own noise (``same_depth``: every frame
    the first one's depth map, a camera whose depth noise repeats on a static scene)."""
    R, t = R_from_rvec(POSE[0]), POSE[1]
    variant = draw_variant("default", np.random.default_rng([seed, 0xFA]), True)
    frames = [render(R, t, "led", [seed, k], variant=variant, name=f"h{k}", index=k, timestamp_s=k / 30)
              for k in range(n)]
    if same_depth:
        frames = [Frame(f.name, f.image, frames[0].depth_mm.copy(), f.intrinsics, f.rects, f.index, f.timestamp_s,
                        f.truth) for f in frames]
    return frames


def _run(frames: list[Frame], params: Params) -> tuple[dict, dict]:
    """The live loop's results by frame, and each frame's trace notes."""
    notes = {}
    stats = record(live_items(frames), None, params, on_item=lambda it: notes.setdefault(it.trace.frame,
                                                                                        it.trace.notes or {}))
    return {r["frame"]: r for r in stats.results.values()}, notes


def _tilt_deg(result: dict, frame: Frame) -> float:
    from ccs_viz.bench.pose_budget import socket_axes_deg

    e = socket_axes_deg(np.asarray(result["pose"]["R"]), np.asarray(frame.truth.R))
    return float(math.hypot(e[0], e[1]))


def test_the_mean_depth_averages_valid_samples_only_and_leaves_the_rest_of_the_map():
    rng = np.random.default_rng(3991)
    depth = (300.0 + rng.normal(0, 1, (70, 80))).astype(np.float32)
    depth[11, 12] = np.nan  # invalid in this frame only
    depth[40, 44] = np.nan  # invalid in every frame
    member = (300.0 + rng.normal(0, 1, (60, 70))).astype(np.float32)
    member[1, 2] = 0.0  # the member's (11, 12) is invalid too: a camera's 0
    member[30, 34], member[30, 35] = np.nan, np.nan  # (40, 44) and (40, 45)
    other = (300.0 + rng.normal(0, 1, (60, 70))).astype(np.float32)
    other[30, 34] = np.inf
    moved = other + np.float32(3.0)  # the same socket 3 mm farther: left out
    stack = Stack(((0, 0, np.zeros((2, 2), np.uint8)),) * 4,
                  depths=((10, 10, *depth_sums(member)), None, (10, 10, *depth_sums(other)),
                          (10, 10, *depth_sums(moved))), dim=(False,) * 4)
    out, frames = stack.mean_depth(depth, (5, 5, 75, 65), cell_px=4)
    assert frames == 3
    assert out[20, 30] == np.float32((np.float32(depth[20, 30]) + member[10, 20] + other[10, 20]) / np.float32(3))
    assert out[11, 12] == other[1, 2]  # valid only in the third frame
    assert math.isnan(out[40, 44])
    assert out[40, 45] == np.float32((depth[40, 45] + other[30, 35]) / np.float32(2))  # the member's NaN left out
    assert out[0, 0] == depth[0, 0] and out[69, 79] == depth[69, 79] and out[7, 7] == depth[7, 7]  # outside: own
    assert out[7, 12] == depth[7, 12]  # inside the window, no member there: its own
    assert np.isnan(depth[11, 12])  # the frame's own map is left as it is
    # a stack of lit crops held for their depth leaves the gray alone
    gray = np.full((2, 2), 40, np.uint8)
    assert stack.average(gray, 0, 0) is gray


def test_a_member_whose_depth_stands_off_beyond_its_noise_is_left_out():
    from ccs_pose.stack import depth_moved

    rng = np.random.default_rng(3993)
    own = (350.0 + rng.normal(0, 2, (240, 240))).astype(np.float32)
    ok = np.ones_like(own)
    same = [depth_moved(own, (350.0 + rng.normal(0, 2, own.shape)).astype(np.float32), ok, 24) for _ in range(200)]
    assert sum(same) <= 3  # 1e-3 asked; a few of 200 at most
    def off(mm: float) -> np.ndarray:
        return (350.0 - mm + rng.normal(0, 2, own.shape)).astype(np.float32)

    assert depth_moved(own, off(1.5), ok, 24)  # 1.5 mm: 100 cells of 2.8 mm noise tell it (3.29 sigma: 1.2 mm)
    assert not depth_moved(own, off(0.1), ok, 24)
    assert depth_moved(own[:8, :8], own[:8, :8], ok[:8, :8], 24)  # too few samples to tell: left out


def test_a_lit_still_hold_fits_its_face_plane_on_the_mean_depth_and_tilts_less():
    frames = _lit_hold(10)
    alone, _ = _run(frames, Params(stack_frames=8, stack_depth=0))
    mean, notes = _run(frames, Params(stack_frames=8))
    averaged = [f for f in frames if notes[f.name].get("stack_depth_frames", 1) > 1]
    assert len(averaged) >= 6, {f.name: notes[f.name].get("stack_depth_frames") for f in frames}
    assert max(notes[f.name]["stack_depth_frames"] for f in averaged) == 8
    assert all(alone[f.name]["status"] == "ok" and mean[f.name]["status"] == "ok" for f in frames)
    late = frames[6:]  # a full stack, or nearly
    rms = {k: math.sqrt(np.mean([_tilt_deg(r[f.name], f) ** 2 for f in late])) for k, r in (("alone", alone),
                                                                                           ("mean", mean))}
    assert rms["mean"] < rms["alone"] or not PICKED_UNDER_THIS_OPENCV, rms


def test_a_depth_noise_that_repeats_frame_to_frame_gains_no_confidence():
    """Every frame of the hold carries the same depth map: its mean is that map, so the σ the face
    plane claims is one frame's, however many frames are averaged (the pose itself still moves by
    the pixels its samples fall on, as a frame alone's does)."""
    frames = _lit_hold(8, same_depth=True)
    _, alone = _run(frames, Params(stack_frames=8, stack_depth=0))
    _, notes = _run(frames, Params(stack_frames=8))
    averaged = [f.name for f in frames if notes[f.name].get("stack_depth_frames", 1) > 1 and "plane" in notes[f.name]]
    assert len(averaged) >= 4, notes
    for name in averaged:
        assert notes[name]["plane"]["sigma_deg"] >= 0.97 * alone[name]["plane"]["sigma_deg"], name
        assert abs(notes[name]["plane"]["rms_mm"] - alone[name]["plane"]["rms_mm"]) <= 0.02, name


def test_a_clip_and_a_full_replay_rebuild_the_same_mean_depth(tmp_path: Path):
    frames = _lit_hold(8)
    p = Params(stack_frames=8)
    session = tmp_path / "lit.rrd"
    notes = {}
    record_to(session, frames, p, on_item=lambda it: notes.setdefault(it.seq, it.trace.notes or {}))
    assert sum(n.get("stack_depth_frames", 1) > 1 for n in notes.values()) >= 4, notes
    with open_recording(session) as rec:
        held = [r.seq for r in rec.frames() if r.frame.stored.stack is not None]
    assert held, "no lit frame ran with a stack"
    first = held[0] + 2
    clip = tmp_path / "clip.rrd"
    run = CliRunner().invoke
    res = run(cli, ["clip", str(session), "--frames", f"{first}:", "-o", str(clip)], catch_exceptions=False)
    assert res.exit_code == 0 and "lead-in: the raw inputs of" in res.output, res.output
    for src, n in ((session, 8), (clip, 8 - first)):
        res = run(cli, ["replay", str(src), "--no-log", "--compare"], catch_exceptions=False)
        assert res.exit_code == 0 and f"{n} frames: 0 differ, {n} agree" in res.output, res.output


def test_a_socket_coming_nearer_is_not_averaged_into_its_distance():
    """An approach along the camera's axis at 1 mm a frame (30 mm/s), which the circles and the crop's
    pixels barely see: the members' depth stands off the frame's, so the distance does not lag."""
    R, t = R_from_rvec(POSE[0]), POSE[1]
    variant = draw_variant("default", np.random.default_rng([3991, 0xFA]), True)
    frames = [render(R, t - np.array([0.0, 0.0, 1.0 * k]), "led", [3991, k], variant=variant, name=f"a{k}", index=k,
                     timestamp_s=k / 30) for k in range(10)]
    alone, _ = _run(frames, Params(stack_frames=8, stack_depth=0))
    mean, notes = _run(frames, Params(stack_frames=8))
    assert sum(notes[f.name].get("stack_depth_frames", 1) > 2 for f in frames) <= 1, notes

    def along(r: dict, f: Frame) -> float:
        return float(np.subtract(r[f.name]["pose"]["t_mm"], f.truth.t_mm)[2])

    lag = np.mean([along(mean, f) - along(alone, f) for f in frames[2:]])
    assert abs(lag) < 0.15, lag  # averaged in, 7 frames of it would lag by some 3 mm
