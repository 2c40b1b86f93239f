"""The session loop shared by ``live``, ``replay`` and ``bench live``: frame → pipeline → log.

The loop owns nothing but the order of work; sinks are opened and closed by the caller
(so the file is completed on every way out). Under ``graceful_stop`` a first Ctrl-C ends
the loop after the frame in hand, so the last frame is logged whole.
"""

from __future__ import annotations

import signal
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from ccs_pose.frame import Frame
from ccs_pose.params import Params
from ccs_pose.trace import Trace
from ccs_pose.track import Prior

from . import log
from .pointcloud import CloudSettings

Item = tuple[int, Frame, int]
"""(position on the ``frame`` timeline, the frame, capture time in ns)."""


@dataclass
class Stats:
    """What a session did, for the summary line, ``--compare`` and the benchmark."""

    frames: int = 0
    status: Counter = field(default_factory=Counter)
    results: dict[int, dict[str, Any]] = field(default_factory=dict)
    frame_ms: list[float] = field(default_factory=list)
    """Wall time of each whole iteration (getting the frame, the pipeline, the logging)."""
    pipeline_ms: list[float] = field(default_factory=list)
    log_ms: list[float] = field(default_factory=list)
    interrupted: bool = False
    stopped: str | None = None
    """Why the loop stopped early on its own (the disk nearly full), else None."""

    def summary(self) -> str:
        parts = ", ".join(f"{n} {s}" for s, n in sorted(self.status.items()))
        return (f"{_frames(self.frames)} ({parts or 'none'})" + (", interrupted" if self.interrupted else "")
                + (", stopped early" if self.stopped else ""))

    def stopped_message(self, file: Any) -> str:
        """The one line for a session that stopped early: why, and that its file is whole."""
        return f"stopped after {_frames(self.frames)}: {self.stopped}" + (f"; {file} is complete" if file else "")


def _frames(n: int) -> str:
    return f"{n} frame" + ("" if n == 1 else "s")


def live_items(frames: Iterable[Frame]) -> Iterator[Item]:
    """Number a source's frames on the ``frame`` timeline and stamp their capture time."""
    t0: float | None = None
    for seq, frame in enumerate(frames):
        now = time.monotonic()
        t0 = now if t0 is None else t0
        yield seq, frame, log.capture_ns(frame, now - t0)


def run_pipeline(frame: Frame, params: Params, prior: Prior | None = None) -> Trace:
    """``ccs_pose.run``; a pipeline crash becomes this frame's error trace and the session goes on.

    The trace says where the run read the frame (``trace.reads``): the recording keeps those
    pixels exactly, and a replay that read outside what its recording holds says so
    (``ccs_pose.reach``).
    """
    from ccs_pose.reach import run_watched

    try:
        trace, trace.reads = run_watched(frame, params, prior)
        return trace
    except Exception as e:  # noqa: BLE001 - a bug on one frame must not end the recording; it is reported
        tr = Trace(frame=frame.name, params=params)
        return tr.fail("pipeline_error", f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
                       status="error")


def make_tracker(params: Params) -> Any:
    """The live tracker when the parameters ask for one (robust method, ``track`` = 1), else None."""
    if params.method != "robust" or not params.track:
        return None
    from ccs_pose.track import Tracker

    return Tracker(params.track_process_mm, params.track_process_deg)


Room = Callable[[int], "str | None"]
"""Given a frame's raw bytes: why the session must stop to keep its file whole, or None (``Session.out_of_room``)."""


def record(items: Iterable[Item], rec: Any, params: Params, *, max_frames: int | None = None,
           cloud: CloudSettings = log.DEFAULT_CLOUD, on_frame: Callable[[int, Trace], None] | None = None,
           stop: StopRequest | None = None, also: Params | None = None, room: Room | None = None,
           raw: str = "region") -> Stats:
    """Run and log every item until the items end, ``max_frames``, a stop request, Ctrl-C or
    (``room``) a disk about to fill up.

    With tracking on (``make_tracker``), each frame gets the previous frames' tracked pose as
    its prior and the tracker's state is logged; a replay runs the same loop, so it gets the
    same priors. ``also``: a second method run on every frame and shown next to the first.
    """
    stats = Stats()
    it = iter(items)
    tracker = make_tracker(params)
    prior = None
    try:
        while max_frames is None or stats.frames < max_frames:
            if stop:
                stats.interrupted = True
                break
            t0 = time.perf_counter()
            try:
                seq, frame, t_ns = next(it)
            except StopIteration:
                break
            t1 = time.perf_counter()
            if tracker is not None and stats.frames == 0 and getattr(frame.stored, "tracker", None) is not None:
                tracker.restore(frame.stored.tracker)  # a clip: the tracker the live run had at its first frame
                prior = tracker.prior()
            before = tracker.snapshot() if tracker is not None else None
            trace = run_pipeline(frame, params, prior)
            state = tracker.update(trace) if tracker is not None else None
            prior = state.prior if state is not None else None
            t2 = time.perf_counter()
            log.log_frame(rec, seq, frame, trace, t_ns, cloud, raw=raw, tracker=before)
            if tracker is not None:
                log.log_track(rec, state)
            if also is not None:
                log.log_other(rec, run_pipeline(frame, also))
            t3 = time.perf_counter()
            stats.frames += 1
            if stats.frames == 1:
                _settle_gc()
            stats.status[trace.status] += 1
            stats.results[seq] = trace.to_result()
            if state is not None:
                stats.results[seq]["track"] = state.to_json()
            stats.pipeline_ms.append((t2 - t1) * 1e3)
            stats.log_ms.append((t3 - t2) * 1e3)
            stats.frame_ms.append((t3 - t0) * 1e3)
            if on_frame is not None:
                on_frame(seq, trace)
            if room is not None:
                stats.stopped = room(frame.image.nbytes + (0 if frame.depth_mm is None else frame.depth_mm.nbytes))
                if stats.stopped:
                    break
    except KeyboardInterrupt:
        stats.interrupted = True
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()
    return stats


def _settle_gc() -> None:
    """After the first frame (every lazy import done, every cache filled) move what exists into
    the collector's permanent generation: those objects live as long as the session, and
    full collections that walk them again and again stall a frame by 30–80 ms each."""
    import gc

    gc.freeze()


class StopRequest:
    """Set by the first Ctrl-C (or SIGTERM): the loop finishes the frame in hand and stops."""

    def __init__(self) -> None:
        self.requested = False

    def __bool__(self) -> bool:
        return self.requested


@contextmanager
def graceful_stop() -> Iterator[StopRequest]:
    """First Ctrl-C / ``kill PID``: stop after the current frame; a second Ctrl-C: stop now.

    Either way the caller's ``finally`` closes the sinks, so the file is complete.
    """
    stop = StopRequest()

    def handler(signum: int, _frame: Any) -> None:
        if stop.requested:
            raise KeyboardInterrupt
        stop.requested = True

    try:
        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread: keep the default behaviour
        yield stop
        return
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def record_source(src: Any, rec: Any, params: Params, *, max_frames: int | None = None,
                  stop: StopRequest | None = None, on_frame: Callable[[int, Trace], None] | None = None,
                  also: Params | None = None, room: Room | None = None, raw: str = "region") -> Stats:
    """A live source's frames, run and logged, one after the other.

    Frames the source had to skip (``src.errors``) go to the status log as they show up.
    The caller still owns (and closes) the source. Reading the source in a thread was
    measured slower on two cores (bench live: 18 vs 22 frames/s): the render, the
    pipeline and Rerun's encoder threads already keep both cores busy, and a second
    Python thread only adds GIL hand-overs.
    """
    return record(live_items(_errors_logged(src, src, rec)), rec, params, max_frames=max_frames, stop=stop,
                  on_frame=on_frame, also=also, room=room, raw=raw)


def record_recording(recording: Any, rec: Any, params: Params, *, stop: StopRequest | None = None,
                     on_frame: Callable[[int, Trace], None] | None = None, also: Params | None = None,
                     room: Room | None = None) -> Stats:
    """Replay: a recording's frames (``ccs_viz.reading.rrd.Recording``) on their recorded timelines."""
    return record(((r.seq, r.frame, r.capture_ns) for r in recording.frames()), rec, params, stop=stop,
                  on_frame=on_frame, also=also, room=room)


def _errors_logged(frames: Iterable[Frame], src: Any, rec: Any) -> Iterator[Frame]:
    seen = 0
    for frame in frames:
        errors = getattr(src, "errors", [])
        for err in errors[seen:]:
            log.log_source_error(rec, err.name, err.reason)
        seen = len(errors)
        yield frame
