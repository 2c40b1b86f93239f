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
from pathlib import Path
from typing import Any

from ccs_pose.frame import Frame
from ccs_pose.params import Params
from ccs_pose.stack import MIN_STILL, make_stacker
from ccs_pose.trace import Trace
from ccs_pose.track import Prior

from . import log
from .pointcloud import CloudSettings
from .writer import Durable, LogItem, LogWriter

Item = tuple[int, Frame, int]
"""(position on the ``frame`` timeline, the frame, capture time in ns)."""


TIMINGS_MAX = 200_000
"""Frames whose times ``Stats`` keeps at most (an hour at 60 fps is 216,000)."""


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
    writer: Any = None
    """The session's ``LogWriter`` (frames dropped from the log, logging failures), None without a log."""

    @property
    def dropped(self) -> int:
        return 0 if self.writer is None else self.writer.dropped

    def timings(self, pipeline_ms: float, log_ms: float, frame_ms: float) -> None:
        """One frame's times; past ``TIMINGS_MAX`` frames the older half goes (a session of hours)."""
        for lst, v in ((self.pipeline_ms, pipeline_ms), (self.log_ms, log_ms), (self.frame_ms, frame_ms)):
            if len(lst) >= TIMINGS_MAX:
                del lst[: TIMINGS_MAX // 2]
            lst.append(v)

    def summary(self) -> str:
        parts = ", ".join(f"{n} {s}" for s, n in sorted(self.status.items()))
        return (f"{_frames(self.frames)} ({parts or 'none'})" + (", interrupted" if self.interrupted else "")
                + (", stopped early" if self.stopped else "") + (self.writer.summary() if self.writer else ""))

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


def run_pipeline(frame: Frame, params: Params, prior: Prior | None = None, stack: Any = None) -> Trace:
    """``ccs_pose.run``; a pipeline crash becomes this frame's error trace and the session goes on.

    The trace says where the run read the frame (``trace.reads``): the recording keeps those
    pixels exactly, and a replay that read outside what its recording holds says so
    (``ccs_pose.reach``).
    """
    from ccs_pose.reach import run_watched

    try:
        trace, trace.reads = run_watched(frame, params, prior, stack)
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

    still = (params.track_still_process_mm, params.track_still_process_deg) \
        if params.track_still_process_mm > 0 else None
    return Tracker(params.track_process_mm, params.track_process_deg, restart_after=int(params.track_restart_after),
                   still_process=still)


Room = Callable[[int], "str | None"]
"""Given a frame's raw bytes: why the session must stop to keep its file whole, or None (``Session.out_of_room``)."""


def record(items: Iterable[Item], rec: Any, params: Params, *, max_frames: int | None = None,
           cloud: CloudSettings = log.DEFAULT_CLOUD, on_frame: Callable[[int, Trace], None] | None = None,
           stop: StopRequest | None = None, also: Params | None = None, room: Room | None = None,
           drop: bool = False, durable_file: Path | None = None, on_item: Callable[[LogItem], None] | None = None,
           keep_results: bool = True, errors_from: Any = None, stats: Stats | None = None,
           raw: str = "region") -> Stats:
    """Run every item through the pipeline and hand it to the log, until the items end,
    ``max_frames``, a stop request, Ctrl-C or (``room``) a disk about to fill up.

    The logging runs on a writer thread (``ccs_viz.recording.writer``); ``rec`` None logs nothing.
    ``drop``: a live session drops a frame from the log when the writer is behind (the
    pipeline never waits for the log); a replay (``drop`` False) waits instead, so it logs
    every frame. ``durable_file``: the recording's file, fsynced once a second.
    With tracking on (``make_tracker``), each frame gets the previous frames' tracked pose as
    its prior and the tracker's state is logged; a replay runs the same loop, so it gets the
    same priors. ``also``: a second method run on every frame and shown next to the first.
    ``on_item``: sees every frame's ``LogItem`` (the snapshot ring), logged or not.
    ``keep_results``: keep every frame's result in ``Stats.results`` (replay compares them;
    a live session need not hold them all). ``errors_from``: a source whose ``errors`` (frames
    it had to skip) go to the status log as they show up.
    """
    stats = stats if stats is not None else Stats()  # a caller's, to watch it while the loop runs
    writer = None if rec is None else LogWriter(rec, cloud=cloud, durable=None if durable_file is None
                                                else Durable(durable_file))
    stats.writer = writer
    it = iter(items)
    tracker = make_tracker(params)
    prior = None
    stacker = make_stacker(params)  # a still socket's crops (ccs_pose.stack)
    errors_seen = 0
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
            errors_seen = _note_errors(errors_from, errors_seen, writer)
            t1 = time.perf_counter()
            if tracker is not None and stats.frames == 0 and getattr(frame.stored, "tracker", None) is not None:
                tracker.restore(frame.stored.tracker)  # a clip: the tracker the live run had at its first frame
                prior = tracker.prior()
            before = tracker.snapshot() if tracker is not None else None
            if stacker is not None and stats.frames == 0 and getattr(frame.stored, "stack", None) is not None:
                from ..reading.clip import rebuild_stack

                rebuild_stack(stacker, frame, seq, params, rec)  # a clip: the stack the live run had at its first frame
            stack_before = stacker.state(seq) if stacker is not None else None
            stack = stacker.before(seq) if stacker is not None else None
            trace = run_pipeline(frame, params, prior, stack)
            held = stacker.after(trace, seq, frame) if stacker is not None else None
            state = tracker.update(trace, still=held is not None and len(held) >= MIN_STILL) \
                if tracker is not None else None
            prior = state.prior if state is not None else None
            other = run_pipeline(frame, also) if also is not None else None
            t2 = time.perf_counter()
            item = LogItem(seq, frame, trace, t_ns, tracked=tracker is not None, state=state, other=other,
                           raw=raw, tracker_before=before, stack_before=stack_before)
            if writer is not None:
                if drop:
                    if not writer.submit(item) and stacker is not None:
                        stacker.dropped()
                else:
                    writer.put(item)
            if on_item is not None:
                on_item(item)
            t3 = time.perf_counter()
            stats.frames += 1
            if stats.frames == 1:
                _settle_gc()
            stats.status[trace.status] += 1
            if keep_results:
                stats.results[seq] = trace.to_result()
                if state is not None:
                    stats.results[seq]["track"] = state.to_json()
            stats.timings((t2 - t1) * 1e3, (t3 - t2) * 1e3, (t3 - t0) * 1e3)
            if on_frame is not None:
                if rec is not None:  # Rerun's time is per thread: the writer sets its own, this is the loop's
                    log.set_time(rec, seq, t_ns)
                on_frame(seq, trace)
            if room is not None:
                stats.stopped = room(item.nbytes)
                if stats.stopped:
                    break
    except KeyboardInterrupt:
        stats.interrupted = True
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()
        if writer is not None:
            _note_errors(errors_from, errors_seen, writer)
            writer.close()
    return stats


def _note_errors(src: Any, seen: int, writer: LogWriter | None) -> int:
    """Hand the source's new skipped frames to the status log; how many have been handed."""
    errors = getattr(src, "errors", None) or []
    if writer is not None:
        for err in errors[seen:]:
            writer.note_source_error(err.name, err.reason)
    return len(errors)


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
                  also: Params | None = None, room: Room | None = None, durable_file: Path | None = None,
                  on_item: Callable[[LogItem], None] | None = None, keep_results: bool = True,
                  stats: Stats | None = None, raw: str = "region") -> Stats:
    """A live source's frames, run and logged, one after the other.

    A camera (``keeps_own_pace``) delivers whether or not the loop keeps up: the log drops
    frames rather than hold the pipeline back. A file, a dataset folder or the simulator
    waits for the loop, so the loop waits for the writer and the log holds every frame.
    Frames the source had to skip (``src.errors``) go to the status log as they show up.
    The caller still owns (and closes) the source.
    """
    return record(live_items(src), rec, params, max_frames=max_frames, stop=stop, on_frame=on_frame, also=also,
                  room=room, drop=keeps_own_pace(src), durable_file=durable_file, on_item=on_item,
                  keep_results=keep_results, errors_from=src, stats=stats, raw=raw)


def keeps_own_pace(src: Any) -> bool:
    """Whether ``src`` delivers frames at its own pace (a camera), not when the loop asks
    (a recorded file, a dataset folder, the simulator). ``src.realtime``, when a source has
    it, decides; an unknown source counts as a camera."""
    flag = getattr(src, "realtime", None)
    if flag is not None:
        return bool(flag)
    name = str(getattr(src, "name", ""))
    if name.startswith(("folder:", "sim:", "video:")):
        return False
    return getattr(src, "svo", None) is None and getattr(src, "recording", None) is None


def record_recording(recording: Any, rec: Any, params: Params, *, stop: StopRequest | None = None,
                     on_frame: Callable[[int, Trace], None] | None = None, also: Params | None = None,
                     room: Room | None = None, durable_file: Path | None = None) -> Stats:
    """Replay: a recording's frames (``ccs_viz.reading.rrd.Recording``) on their recorded timelines,
    every one logged (the loop waits for the writer)."""
    return record(((r.seq, r.frame, r.capture_ns) for r in recording.frames()), rec, params, stop=stop,
                  on_frame=on_frame, also=also, room=room, durable_file=durable_file)
