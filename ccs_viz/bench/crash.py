"""``ccs-viz bench crash``: ``kill -9`` a recording session at random moments, then replay the file.

Each trial starts a child process that records exactly as ``ccs-viz live --save`` does (the
same ``open_session``, ``log_session`` and ``record_source``, the writer thread and its
fsync), on preloaded simulator frames delivered at a camera's rate, and prints when the
pipeline finished each frame (the system-wide monotonic clock). The child is killed with
SIGKILL at a random moment, from before its first frame to a few seconds in. The file must
then open as a ccs-viz recording (or, killed before its first frame, say so in one line),
replay every frame the pipeline finished more than ``--window`` seconds before the kill
(those the log dropped, listed in the file, excepted), and each replayed frame's image
must be the one that was played.
"""

from __future__ import annotations

import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

WINDOW_S = 1.0
"""What a kill -9 may cost: the frames of the last second (issue 21)."""


@dataclass
class Trial:
    kill_after_s: float
    finished: int
    """Frames the pipeline finished before the kill."""
    required: int
    """Of those, the frames finished more than the window before the kill."""
    replayed: int
    dropped: int
    missing: list[int]
    corrupt: list[int]
    error: str | None = None

    @property
    def ok(self) -> bool:
        return not self.missing and not self.corrupt and self.error is None

    @property
    def lost_s(self) -> str:
        return f"{self.finished - self.replayed - self.dropped}"


def child(out: str, distinct: int, rate: float, seed: int) -> None:
    """The recording process of one trial (run in a child by ``run_trial``)."""
    from ccs_pose import Params

    from ..recording.blueprint import blueprint
    from ..recording.log import log_session
    from ..recording.recorder import record_source
    from ..recording.sinks import SinkOptions, open_session
    from ..threads import set_opencv_threads
    from .frames import PreloadedSource, render

    set_opencv_threads()
    pool = render(distinct, seed)
    params = Params()
    session = open_session(SinkOptions(save=Path(out)), "bench crash", blueprint())
    log_session(session.rec, params, source="preloaded")

    def done(seq: int, _trace: object) -> None:
        print("done", seq, time.monotonic(), flush=True)

    try:
        record_source(PreloadedSource(pool, 10**6, rate), session.rec, params, on_frame=done,
                      durable_file=session.file, keep_results=False)
    finally:
        session.close()


def run_trial(out: Path, kill_after_s: float, *, distinct: int, rate: float, seed: int,
              window_s: float = WINDOW_S) -> Trial:
    """One child, killed ``kill_after_s`` after its first frame ran; the file checked."""
    import threading

    from ..errors import UserError
    from ..reading.rrd import open_recording

    code = f"from ccs_viz.bench.crash import child; child({str(out)!r}, {distinct}, {rate}, {seed})"
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                         text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    done: dict[int, float] = {}
    started = threading.Event()

    def read() -> None:
        assert p.stdout is not None
        for line in p.stdout:
            parts = line.split()
            if not line.endswith("\n"):
                continue  # cut by the kill
            if parts[:1] == ["done"] and len(parts) == 3:
                done[int(parts[1])] = float(parts[2])
                started.set()  # the clock starts at the first frame: a loaded machine's start-up varies

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if not started.wait(timeout=120):
        p.kill()
        p.wait()
        raise click.ClickException("the recording child ran no frame within 120 s")
    time.sleep(kill_after_s)
    t_kill = time.monotonic()
    p.send_signal(signal.SIGKILL)
    p.wait()
    reader.join(timeout=5)
    finished = sorted(s for s, t in done.items() if t <= t_kill)
    required = {s for s in finished if done[s] <= t_kill - window_s}
    pool = None
    try:
        with open_recording(out) as rec:
            dropped = rec.dropped()
            frames = {r.seq: r.frame for r in rec.frames()}
    except UserError as e:
        if required:
            return Trial(kill_after_s, len(finished), len(required), 0, 0, sorted(required), [], str(e))
        return Trial(kill_after_s, len(finished), 0, 0, 0, [], [])  # killed before any frame was due: fine
    from .frames import render

    pool = render(distinct, seed) if frames else []
    corrupt = [s for s, f in frames.items() if not _intact(f, pool[s % distinct])]
    missing = sorted(required - set(frames) - dropped)
    return Trial(kill_after_s, len(finished), len(required), len(frames), len(dropped & set(finished)), missing,
                 corrupt)


def _intact(replayed: Any, rendered: Any) -> bool:
    """The replayed frame's exact pixels equal the rendered frame's: the whole image (``--raw
    full``, format 2) or the region the recording keeps exactly (format 3's ``stored.image``)."""
    region = getattr(replayed.stored, "image", None)
    if region is None:
        return bool((replayed.image == rendered.image).all())
    x1, y1, x2, y2 = (int(v) for v in (region.x1, region.y1, region.x2, region.y2))
    return bool((replayed.image[y1:y2, x1:x2] == rendered.image[y1:y2, x1:x2]).all())


@click.command("crash")
@click.option("--trials", type=click.IntRange(min=1), default=20, show_default=True)
@click.option("--max-s", type=click.FloatRange(min=0.1), default=4.0, show_default=True,
              help="Kill at a uniformly random moment up to this many seconds after the first frame ran.")
@click.option("--rate", type=click.FloatRange(min=1), default=30.0, show_default=True,
              help="Frames per second the preloaded source delivers (a camera's pace).")
@click.option("--distinct", type=click.IntRange(min=1), default=10, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
def bench_crash(trials: int, max_s: float, rate: float, distinct: int, seed: int) -> None:
    """kill -9 a recording session at random moments; every frame but the last second's must replay."""
    rng = random.Random(seed)
    results: list[Trial] = []
    with tempfile.TemporaryDirectory(prefix="ccs-viz-crash-") as tmp:
        for k in range(trials):
            out = Path(tmp) / f"trial{k}.rrd"
            t = run_trial(out, rng.uniform(0.0, max_s), distinct=distinct, rate=rate, seed=seed)
            results.append(t)
            click.echo(f"trial {k + 1:2d}: killed {t.kill_after_s:4.2f} s in, {t.finished:3d} frames run, "
                       f"{t.required:3d} due, {t.replayed:3d} replayed, {t.dropped} dropped from the log, "
                       f"lost {t.lost_s}: " + ("ok" if t.ok else f"FAILED missing {t.missing[:10]} corrupt "
                                                               f"{t.corrupt[:10]} {t.error or ''}"))
            out.unlink(missing_ok=True)
    lost = [t.finished - t.replayed - t.dropped for t in results]
    failed = sum(not t.ok for t in results)
    click.echo(f"{trials} trials: {trials - failed} ok, {failed} failed; frames lost to the kill: median "
               f"{statistics.median(lost):.0f}, max {max(lost)} (at {rate:g} fps, the window is "
               f"{WINDOW_S * rate:.0f} frames)")
    if failed:
        sys.exit(1)
