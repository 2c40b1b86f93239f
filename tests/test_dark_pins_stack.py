"""Dark frames: the pins found as blobs where the rims sink into the noise, and the crop averaged
over the frames of a still socket (live), which a replay of the recording reproduces exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from sessions import record_to

from ccs_pose import Params, run
from ccs_pose.frame import Frame
from ccs_pose.geometry import R_from_rvec, rotation_from_euler_deg
from ccs_pose.metrics import CorrespondenceTolerance, centres_detected
from ccs_pose.sim import render
from ccs_pose.sim.trajectory import AIM_MM
from ccs_pose.sim.variants import draw_variant
from ccs_pose.stack import Stack, Stacker
from ccs_viz.reading.rrd import open_recording
from ccs_viz.recording.recorder import live_items, record, record_recording
from ccs_viz.recording.sinks import SinkOptions, open_session
from ccs_viz.reports.diff import diff_runs


def _dark_frame() -> Frame:
    """A frame of the 'dark' family in the dark (rim CNR 0.3, crop mean about 13/255)."""
    R = R_from_rvec(np.array([0.0636, 0.18969, -0.21705]))
    variant = draw_variant("dark", np.random.default_rng([7, 79, 0xFA]), True)
    return render(R, np.array([-55.04, -4.68, 245.36]), "dark", [7, 79], variant=variant)


def test_a_dark_frame_gets_six_centres_from_its_pins_where_its_edges_give_one():
    frame = _dark_frame()
    assert frame.truth is not None and frame.truth.extra["rim_cnr"] < 1
    alone = run(frame, Params(dark_pins=0))
    tr = run(frame, Params())
    assert not alone.ok and centres_detected(alone.circles) < 6  # 1 under today's OpenCV, 4 under 4.10's render
    assert centres_detected(tr.circles) >= 6
    truth = frame.truth.extra["circles_px"]
    for cid, i in tr.circles.items():  # each where its circle is, not a neighbour's (eval's own tolerance)
        limit = CorrespondenceTolerance().limit_px(tr.fits[i].axes)
        assert np.hypot(*(np.array(tr.fits[i].center) - truth[str(cid)])) < limit, cid
    if tr.ok:  # a pose it hands on is close to the truth
        assert np.linalg.norm(np.ravel(tr.pose.t_mm) - frame.truth.t_mm) < 5.0


def test_a_lit_frame_is_measured_as_before():
    R = rotation_from_euler_deg(4.0, -6.0, 3.0)
    frame = render(R, np.array([0.0, 0.0, 320.0]) - R @ AIM_MM, "led", 3)
    a, b = run(frame, Params()).to_result(), run(frame, Params(dark_pins=0)).to_result()
    a.pop("timings_ms"), b.pop("timings_ms")
    assert a == b


def test_the_average_of_a_stack_lowers_the_noise_by_its_root_and_covers_only_the_overlap():
    rng = np.random.default_rng(1)
    base = np.full((40, 50), 100.0)
    crops = tuple((10, 20, (base + rng.normal(0, 8, base.shape)).astype(np.float32)) for _ in range(15))
    own = (base + rng.normal(0, 8, base.shape)).astype(np.float32)
    mean = Stack(crops).average(own, 10, 20)
    assert 8 / 4 * 0.85 < float(np.std(mean)) < 8 / 4 * 1.15  # 16 frames: σ / 4
    shifted = Stack(((30, 20, crops[0][2]),)).average(own, 10, 20)
    assert np.array_equal(shifted[:, :20], own[:, :20]), "no earlier crop covers these columns"
    assert np.allclose(shifted[:, 20:], (own[:, 20:] + crops[0][2][:, :30]) / 2)


def test_the_stack_grows_while_the_circles_stand_still_and_starts_again_when_they_move():
    from ccs_pose import trace as T
    from ccs_pose.frame import Rect

    def look(dx: float) -> T.Trace:
        tr = T.Trace(frame="f", params=Params(), crop=Rect(5, 5, 35, 35))
        tr.images = {"gray": np.zeros((30, 30), np.uint8)}
        for cid, (u, v) in enumerate(((10, 10), (20, 10), (15, 20)), start=5):
            tr.fits.append(T.EllipseFit(-1, 0, (u + dx, v), (3.0, 3.0), 0.0, None, None, None, None, "edges"))
            tr.circles[cid] = len(tr.fits) - 1
        return tr

    s = Stacker(4, 1.0)
    sizes = []
    for seq, dx in enumerate((0.0, 0.3, -0.4, 0.2, 0.1, 3.0, 3.2)):
        stack = s.before(seq)
        sizes.append(0 if stack is None else len(stack))
        s.after(look(dx), seq)
    assert sizes == [0, 0, 2, 3, 3, 3, 0]  # from two still frames on, at most 3; the move to +3 px ends it
    assert s.before(9) is None, "a frame missing (not logged, or not in the recording): no stack"


def _still_frames(n: int = 6) -> list[Frame]:
    """A socket standing still in the dark: one pose, each frame its own noise."""
    R = R_from_rvec(np.array([0.1869, -0.03835, -0.06373]))
    variant = draw_variant("default", np.random.default_rng([7, 6, 0xFA]), True)
    return [render(R, np.array([6.89, 3.5, 354.01]), "dark", [7, 6, k], variant=variant, name=f"s{k}", index=k,
                   timestamp_s=k / 30) for k in range(n)]


def test_a_still_sequence_is_averaged_live_and_its_replay_reproduces_it_exactly(tmp_path: Path):
    frames = _still_frames()
    p = Params(stack_frames=8)
    path = tmp_path / "still.rrd"
    live = record_to(path, frames, p)
    alone = record(live_items(frames), None, Params(stack_frames=1))
    assert any(diff.changes for diff in diff_runs(alone.results, live.results)), "the stack changed nothing"
    s = open_session(SinkOptions(save=tmp_path / "again.rrd"), "test", None)
    try:
        with open_recording(path) as rec:
            again = record_recording(rec, s.rec, p)
    finally:
        s.close()
    assert again.frames == live.frames == len(frames)
    diffs = diff_runs(live.results, again.results)
    assert all(d.agree for d in diffs), [d.changes for d in diffs if not d.agree]
