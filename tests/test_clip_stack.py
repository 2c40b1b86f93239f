"""A clip that starts while a stack of a still socket's crops was held (``--set stack_frames``)
replays exactly: it carries the stack's member frames as lead-in and the replay rebuilds it."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from click.testing import CliRunner
from sessions import record_to
from test_dark_pins_stack import _still_frames

from ccs_pose import Params
from ccs_viz.cli import cli
from ccs_viz.reading.rrd import open_recording
from ccs_viz.recording.recorder import record
from ccs_viz.reports.diff import diff_runs

from drawing import PICKED_UNDER_THIS_OPENCV


def _invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_a_clip_starting_inside_a_stack_replays_every_frame_exactly(tmp_path: Path):
    p = Params(stack_frames=8)
    session = tmp_path / "still.rrd"
    record_to(session, _still_frames(8), p)
    with open_recording(session) as rec:
        stacked = [r.seq for r in rec.frames() if r.frame.stored.stack is not None]
    assert stacked, "no frame of the still dark session ran with a stack"
    first = stacked[0] + 1  # inside the stack: held over two frames at least
    out = tmp_path / "bug.rrd"
    res = _invoke("clip", str(session), "--frames", f"{first}:", "-o", str(out))
    assert res.exit_code == 0 and "lead-in: the raw inputs of" in res.output, res.output

    with open_recording(out) as clip:
        frames = list(clip.frames())
        logged = clip.results()
    assert [r.seq for r in frames] == list(range(8 - first)) and sorted(logged) == [r.seq for r in frames]
    assert frames[0].frame.stored.lead_in, "the clip's first frame has no lead-in to rebuild its stack from"
    for src, again in ((out, "again.rrd"), (tmp_path / "again.rrd", "again2.rrd")):  # the replay's file keeps it
        res = _invoke("replay", str(src), "-o", str(tmp_path / again), "--compare")
        assert res.exit_code == 0 and f"{8 - first} frames: 0 differ, {8 - first} agree" in res.output, res.output

    # without its lead-in the first frame runs alone, and the clip disagrees with the session (the defect)
    bare = [(r.seq, r.frame, r.capture_ns) for r in frames]
    bare[0] = (0, replace(bare[0][1], stored=replace(bare[0][1].stored, lead_in=None)), bare[0][2])
    alone = record(bare, None, p)
    assert not all(d.agree for d in diff_runs(logged, alone.results)) or not PICKED_UNDER_THIS_OPENCV


def test_a_clip_where_no_stack_is_held_carries_no_lead_in(tmp_path: Path):
    session = tmp_path / "plain.rrd"
    record_to(session, _still_frames(3), Params(stack_frames=1))  # a session that does not stack
    res = _invoke("clip", str(session), "--frames", "1:", "-o", str(tmp_path / "c.rrd"))
    assert res.exit_code == 0 and "lead-in" not in res.output, res.output
    with open_recording(session) as rec:
        assert all(r.frame.stored.stack is None for r in rec.frames())


def test_a_recorded_stack_that_does_not_add_up_is_not_restored():
    import numpy as np

    from ccs_pose.reach import Stored
    from ccs_pose.stack import Stacker, restore_stack

    frame = _still_frames(1)[0]
    good = {"members": [[-1, 0, 0, 4, 3]], "centres": {"1": [2.0, 1.5]}}
    lead = {-1: frame}
    for state in ({"members": "x"}, {"members": [{"a": 1}]}, {"members": [[-1, 0, 0, 4]]},
                  {"members": [[2, 0, 0, 4, 3]], "centres": {}}, {"members": [[-1, 0, 0, 10 ** 6, 3]], "centres": {}},
                  {"members": [[-2, 0, 0, 4, 3]], "centres": {}}, {**good, "centres": [1, 2]}):
        f = replace(frame, stored=Stored(None, None, stack=state, lead_in=lead))
        s = Stacker(8, 1.0)
        assert not restore_stack(s, f, 5, Params(stack_frames=8)), state
        assert s.before(5) is None
    s = Stacker(8, 1.0)
    assert restore_stack(s, replace(frame, stored=Stored(None, None, stack=good, lead_in=lead)), 5, Params())
    assert s.state(5) == good  # as recorded: the member, its crop and the reference centres
    import cv2

    (x, y, g), = s._crops  # one crop held: the next frame (two still) is averaged with it
    assert (x, y) == (0, 0) and np.array_equal(g, cv2.cvtColor(frame.image[:3, :4], cv2.COLOR_BGR2GRAY))


def test_a_snapshot_starting_inside_a_stack_carries_its_members_and_replays_exactly(tmp_path: Path):
    """``live --snapshot`` around a failing frame whose crop was averaged with earlier ones: the
    ring keeps those frames beyond its seconds, the file holds their raw rows as lead-in, and the
    replay rebuilds the stack; without the lead-in the first frame runs alone and disagrees."""
    from ccs_viz.recording.recorder import live_items
    from ccs_viz.recording.snapshot import Snapshots

    # the gray stack alone: on the still run's mean depth every frame of this hold is posed, no snapshot opens
    p, frames = Params(stack_frames=8, stack_depth=0), _still_frames(8)
    held = {}
    record(live_items(frames), None, p, on_item=lambda it: held.setdefault(it.seq, it.stack_before))
    # a window of no seconds: a snapshot holds its failing frame and those after it, nothing before
    snaps = Snapshots(0.0, tmp_path / "snaps", p, "test", echo=lambda _: None)
    record(live_items(frames), None, p, on_item=snaps.see)
    snaps.close()
    inside = [w for w in snaps.written if held[w.first] is not None]
    assert not snaps.errors and inside, (snaps.written, held)  # the dark hold fails on some frames
    for w in snaps.written:
        assert w.lead_in == (len(held[w.first]["members"]) if held[w.first] else 0), w
        res = _invoke("replay", str(w.path), "-o", str(tmp_path / f"again{w.first}.rrd"), "--compare")
        assert res.exit_code == 0 and f"{w.frames} frames: 0 differ, {w.frames} agree" in res.output, res.output
    w = inside[0]
    assert "averaged with" in w.line()
    with open_recording(w.path) as snap:
        got = list(snap.frames())
        logged = snap.results()
    assert [r.seq for r in got] == list(range(w.first, w.first + w.frames)) and sorted(logged) == [r.seq for r in got]
    assert got[0].frame.stored.lead_in, "the snapshot's first frame has no lead-in to rebuild its stack from"
    bare = [(r.seq, r.frame, r.capture_ns) for r in got]
    bare[0] = (w.first, replace(bare[0][1], stored=replace(bare[0][1].stored, lead_in=None)), bare[0][2])
    alone = record(bare, None, p)
    assert not all(d.agree for d in diff_runs(logged, alone.results)) or not PICKED_UNDER_THIS_OPENCV
