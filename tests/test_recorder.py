"""The recording pipeline: the writer thread, what is durable first, dropped frames, kill -9.

Headless (files only). Trial-heavy versions live in ``ccs-viz bench crash`` and ``bench soak``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rerun.chunk import RrdReader

from ccs_viz.reading.rrd import open_recording
from ccs_viz.recording import paths


def cli_env(*args: str, env: dict[str, str] | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=timeout, check=False,
                          env={**os.environ, **(env or {})})


def chunk_order(path: Path) -> list[tuple[str, bool]]:
    return [(c.entity_path.lstrip("/"), c.is_static) for c in RrdReader(str(path)).stream()]


def test_properties_reach_the_file_before_any_frame_whatever_the_batcher_timing(tmp_path):
    # a batcher that would hold small chunks for 30 s (a slow or busy machine, exaggerated):
    # the frames' raw rows are megabytes and leave at once, the properties would not
    out = tmp_path / "s.rrd"
    p = cli_env("live", "sim", "--frames", "3", "--save", str(out), env={"RERUN_FLUSH_TICK_SECS": "30"})
    assert p.returncode == 0, p.stderr
    order = chunk_order(out)
    first_frame = next(i for i, (_, static) in enumerate(order) if not static)
    props = order.index(("__properties/" + paths.PROPERTY, True))
    assert props < first_frame, order[: first_frame + 1]  # so every prefix that holds a frame is replayable
    with open_recording(out) as rec:
        assert len(list(rec.frames())) == 3


def test_kill_9_loses_at_most_the_last_second(tmp_path):
    # one of ``ccs-viz bench crash``'s trials (it runs 20 at random moments)
    from ccs_viz.bench.crash import run_trial

    t = run_trial(tmp_path / "t.rrd", 1.6, distinct=2, rate=30.0, seed=0)  # 1.6 s after its first frame
    assert t.ok, t
    assert t.required > 0 and t.replayed + t.dropped >= t.required, t


def test_snapshot_writes_a_replayable_recording_around_a_failing_frame_and_nothing_else(tmp_path):
    # sim random: frames 2, 6, 7, 10 ... fail (bad_rectangles, the detector boxes it simulates)
    snaps = tmp_path / "snaps"
    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "sim", "random",
                        "--frames", "9", "--snapshot", "60", "--snapshot-dir", str(snaps)],
                       capture_output=True, text=True, timeout=120, check=False, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert p.returncode == 0, p.stderr
    files = sorted(snaps.glob("*.rrd"))
    assert len(files) == 1, p.stderr  # one per 60 s: the later failures joined it
    assert sorted(q.name for q in tmp_path.iterdir()) == ["snaps"]  # no session file without --save
    assert f"snapshot: {files[0]}" in p.stderr and "bad_rectangles at frame 2" in p.stderr
    with open_recording(files[0]) as rec:
        results = rec.results()
        assert rec.params.to_dict() and "snapshot" in rec.properties["note"]
    assert results[2]["status"] == "no_pose" and set(range(2 + 5 + 1)) <= set(results)
    r = cli_env("replay", str(files[0]), "--compare", "-o", str(tmp_path / "replayed.rrd"))
    assert r.returncode == 0, r.stdout + r.stderr


def test_frames_the_writer_cannot_take_are_dropped_from_the_log_counted_and_skipped_by_replay(tmp_path):
    import dataclasses
    import threading
    import time

    from ccs_pose import Params, run
    from ccs_pose.sim import SimSource
    from ccs_viz.recording.log import log_session
    from ccs_viz.recording.sinks import SinkOptions, open_session
    from ccs_viz.recording.writer import LogItem, LogWriter

    frame = next(iter(SimSource("approach", frames=1, seed=0)))
    trace = run(frame, Params())
    out = tmp_path / "drops.rrd"
    session = open_session(SinkOptions(save=out), "drops", None)
    log_session(session.rec, Params(), source="test")
    hold = threading.Event()
    writer = LogWriter(session.rec, capacity=2, on_logged=lambda it: it.seq == 0 and hold.wait(10))

    def item(seq: int) -> LogItem:
        return LogItem(seq, dataclasses.replace(frame, name=f"{seq:06d}", index=seq), trace, seq * 33_000_000)

    assert writer.submit(item(0))
    while writer._q.qsize():  # frame 0 in the writer's hands, held there
        time.sleep(0.01)
    taken = [writer.submit(item(s)) for s in range(1, 10)]
    assert taken == [True, True] + [False] * 7 and writer.dropped == 7  # the queue holds two
    hold.set()
    while writer.logged < 3:
        time.sleep(0.01)
    assert writer.submit(item(10))
    writer.close()
    session.close()
    assert "7 frames not logged" in writer.summary()
    with open_recording(out) as rec:
        assert rec.dropped() == set(range(3, 10))
        assert [r.seq for r in rec.frames()] == [0, 1, 2, 10]  # no wait at the gap, nothing invented
    drops = [c for c in RrdReader(str(out)).stream() if c.entity_path.lstrip("/") == paths.LOG_DROPPED]
    assert drops  # the viewer's series of frames dropped from the log


def test_only_a_camera_has_frames_dropped_from_the_log():
    # a camera delivers whether or not the loop keeps up; a file, a folder, the simulator wait for it
    from types import SimpleNamespace as S

    from ccs_viz.recording.recorder import keeps_own_pace

    waits = [S(name="folder:data"), S(name="sim:approach"), S(name="video:a.mp4"),
             S(name="zed:a.svo", svo="a.svo"), S(name="realsense:a.bag", recording="a.bag", svo=None),
             S(name="zed:camera", svo=None, realtime=False)]
    drops = [S(name="zed:camera", svo=None), S(name="realsense:camera", recording=None), S(name="camera:0"),
             S(name="sim:approach", realtime=True)]
    assert not any(map(keeps_own_pace, waits)) and all(map(keeps_own_pace, drops))
