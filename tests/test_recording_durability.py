"""A recording cut short (kill -9, power loss, full disk) holds every frame written before the cut.

The views of a session wait in Rerun's batcher and reach the file many frames to a chunk; each
frame's raw inputs go to the file as chunks of their own as soon as the frame is logged. These
tests cut a short session's file at every message boundary and replay what is left.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from sessions import record_to

from ccs_pose import Params
from ccs_pose.sim import SimSource
from ccs_viz.reading.rrd import open_recording
from ccs_viz.rerun_internals import MESSAGE_HEADER, MessageHeaders

FRAMES = 4


@pytest.fixture(scope="module")
def short_session(tmp_path_factory) -> tuple[Path, dict[int, str]]:
    """A four-frame session recorded as ``live --save`` records it (the writer and its encoder
    thread), a session far shorter than Rerun's batching tick; and the frames' image names."""
    frames = list(SimSource("approach", frames=FRAMES, seed=7))
    path = tmp_path_factory.mktemp("short") / "short.rrd"
    stats = record_to(path, frames, Params(), app="short", durable_file=path)
    assert stats.frames == FRAMES and stats.writer.logged == FRAMES
    return path, {k: f.name for k, f in enumerate(frames)}


def _message_ends(path: Path) -> list[int]:
    with open(path, "rb") as f:
        return [off + MESSAGE_HEADER + length for off, _, length in MessageHeaders(f)]


def test_a_short_session_cut_anywhere_replays_every_frame_written_before_the_cut(short_session, tmp_path):
    from ccs_viz.reading.clip import recorded_frames

    path, names = short_session
    data = path.read_bytes()
    cuts = []
    for end in _message_ends(path):  # the raw rows each cut holds (read directly: whole messages)
        cut = tmp_path / f"cut{end}.rrd"
        cut.write_bytes(data[:end])
        cuts.append((end, recorded_frames(str(cut))))
    counts = [len(seqs) for _, seqs in cuts]
    assert counts == sorted(counts) and all(seqs == list(range(len(seqs))) for _, seqs in cuts)
    # each frame is in the file as soon as its raw inputs are written, not only when the views
    # (batched, at the end of so short a session) reach it
    assert set(range(FRAMES + 1)) <= set(counts), counts
    assert counts.index(FRAMES) < len(counts) - 1, "the whole session is in before its last views are written"
    for k in (1, FRAMES):  # and a replay of such a cut recovers exactly those frames, each the one played
        end = cuts[counts.index(k)][0]
        with open_recording(tmp_path / f"cut{end}.rrd") as rec:
            assert [(r.seq, r.frame.name) for r in rec.frames()] == [(i, names[i]) for i in range(k)]
