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

    def summary(self) -> str:
        parts = ", ".join(f"{n} {s}" for s, n in sorted(self.status.items()))
        return f"{self.frames} frames ({parts or 'none'})" + (", interrupted" if self.interrupted else "")


def live_items(frames: Iterable[Frame]) -> Iterator[Item]:
    """Number a source's frames on the ``frame`` timeline and stamp their capture time."""
    t0: float | None = None
    for seq, frame in enumerate(frames):
        now = time.monotonic()
        t0 = now if t0 is None else t0
        yield seq, frame, log.capture_ns(frame, now - t0)


class Prefetch:
    """Iterate ``frames`` in a background thread, ``depth`` frames ahead.

    Rendering (sim) or waiting for a camera then overlaps with the pipeline and the
    logging on the other core; NumPy, OpenCV and camera SDKs release the GIL while they
    work. The main thread keeps the signals (Ctrl-C) and all Rerun logging. An exception
    in the source is re-raised in the consumer; ``close()`` stops the thread before the
    caller closes the source.
    """

    _END = object()

    def __init__(self, frames: Iterable[Frame], depth: int = 2) -> None:
        import queue
        import threading

        self._q: queue.Queue[Any] = queue.Queue(maxsize=depth)
        self._stop = threading.Event()
        self._it = iter(frames)
        self._thread = threading.Thread(target=self._work, name="ccs-viz-source", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        import queue

        item: Any = self._END
        try:
            for item in self._it:
                while not self._stop.is_set():
                    try:
                        self._q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
            item = self._END
        except BaseException as e:  # noqa: BLE001 - handed to the consumer, which re-raises it
            item = _Raised(e)
        while not self._stop.is_set():
            try:
                self._q.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def __iter__(self) -> Iterator[Frame]:
        import queue

        while True:
            try:
                item = self._q.get(timeout=0.1)
            except queue.Empty:
                if not self._thread.is_alive() and self._q.empty():
                    return
                continue
            if item is self._END:
                return
            if isinstance(item, _Raised):
                raise item.error
            yield item

    def close(self, timeout_s: float = 10.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)


@dataclass(frozen=True)
class _Raised:
    error: BaseException


def run_pipeline(frame: Frame, params: Params) -> Trace:
    """``ccs_pose.run``; a pipeline crash becomes this frame's error trace and the session goes on."""
    from ccs_pose import run

    try:
        return run(frame, params)
    except Exception as e:  # noqa: BLE001 - a bug on one frame must not end the recording; it is reported
        tr = Trace(frame=frame.name, params=params)
        return tr.fail("pipeline_error", f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}",
                       status="error")


def record(items: Iterable[Item], rec: Any, params: Params, *, max_frames: int | None = None,
           cloud: CloudSettings = log.DEFAULT_CLOUD, on_frame: Callable[[int, Trace], None] | None = None,
           stop: StopRequest | None = None) -> Stats:
    """Run and log every item until the items end, ``max_frames``, a stop request or Ctrl-C."""
    stats = Stats()
    it = iter(items)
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
            trace = run_pipeline(frame, params)
            t2 = time.perf_counter()
            log.log_frame(rec, seq, frame, trace, t_ns, cloud)
            rec.flush(timeout_sec=0.0)  # hand the whole frame to the sinks now: a cut file loses whole frames
            t3 = time.perf_counter()
            stats.frames += 1
            stats.status[trace.status] += 1
            stats.results[seq] = trace.to_result()
            stats.pipeline_ms.append((t2 - t1) * 1e3)
            stats.log_ms.append((t3 - t2) * 1e3)
            stats.frame_ms.append((t3 - t0) * 1e3)
            if on_frame is not None:
                on_frame(seq, trace)
    except KeyboardInterrupt:
        stats.interrupted = True
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()
    return stats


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
                  stop: StopRequest | None = None, on_frame: Callable[[int, Trace], None] | None = None) -> Stats:
    """A live source's frames, read one ahead in a thread, run and logged.

    Frames the source had to skip (``src.errors``) go to the status log as they show up.
    The caller still owns (and closes) the source.
    """
    ahead = Prefetch(src)
    try:
        return record(live_items(_errors_logged(ahead, src, rec)), rec, params, max_frames=max_frames, stop=stop,
                      on_frame=on_frame)
    finally:
        ahead.close()


def record_recording(recording: Any, rec: Any, params: Params, *, stop: StopRequest | None = None,
                     on_frame: Callable[[int, Trace], None] | None = None) -> Stats:
    """Replay: a recording's frames (``ccs_viz.rrd.Recording``), read ahead, on their recorded timelines."""
    ahead = Prefetch(recording.frames())
    try:
        return record(((r.seq, r.frame, r.capture_ns) for r in ahead), rec, params, stop=stop, on_frame=on_frame)
    finally:
        ahead.close()


def _errors_logged(frames: Iterable[Frame], src: Any, rec: Any) -> Iterator[Frame]:
    seen = 0
    for frame in frames:
        errors = getattr(src, "errors", [])
        for err in errors[seen:]:
            log.log_source_error(rec, err.name, err.reason)
        seen = len(errors)
        yield frame
