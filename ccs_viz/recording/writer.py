"""Logging off the critical path: the pipeline hands each frame to a writer thread.

The session loop (``ccs_viz.recording.recorder``) runs the pipeline and puts what it produced
(``LogItem``) into a bounded queue; the writer thread turns it into Rerun entities
(``ccs_viz.recording.log``), its ``Encoder`` thread encoding the frame's raw inputs meanwhile,
and Rerun's own threads encode and write them. The arrays are not copied: frames and traces
are never mutated after the pipeline, so the writer reads them as they are.

With a camera's frames (``submit``), when the writer falls behind, the queue is full and the
newest frame is dropped from the LOG, never from the pipeline (so is a frame that waited
more than ``MAX_LAG_S``); a replay, a file or the simulator waits instead (``put``). A
dropped frame's result still counts, the tracker still saw it. Each drop is counted; the
count is a series in the viewer (``paths.LOG_DROPPED``), the frames dropped are listed in the recording
(``paths.RAW_DROPPED``, so a replay knows the gap is not a cut) and the console summary
says how many. Nothing here grows without bound: the queue holds ``LOG_QUEUE_FRAMES``
frames, the dropped frames are kept as ranges, and every ``FLUSH_EVERY_S`` the writer waits
for Rerun to hand everything logged to the file (``rec.flush``), so Rerun's own queues
(its batcher, its file sink's channel) hold at most about that much.

Durability: what was logged before the first frame (the recording's properties: marker,
parameters, runtime) is flushed and fsynced before any frame is logged, so a file cut at
any byte either holds them or holds no frame. Each frame's raw inputs leave for the file as
a chunk of their own once the frame is logged (``log.send_raw``); its views follow within
Rerun's batching tick. A ``kill -9`` loses what had not reached the file: at most
``MAX_LAG_S`` in the queue and the frame in hand, under a second (``ccs-viz bench crash``);
a file cut at any byte replays every frame whose raw chunk it holds whole, however short
the session. For a power cut, ``Durable`` fsyncs the file once a
second on a thread of its own: the disk holds everything up to the last fsync, so a power
cut loses at most about 1.8 s (those windows plus ``SYNC_EVERY_S``), and ``ccs-viz replay``
recovers every complete frame before it.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ccs_pose.frame import Frame
from ccs_pose.trace import Trace

from . import log
from .pointcloud import CloudSettings, load_open3d

LOG_QUEUE_FRAMES = 8
"""Frames waiting for the writer at most: ~50 MB of 1280×720 frames with depth, ~130 ms at 60 fps."""
MAX_LAG_S = 0.3
"""A live frame that waited longer than this for the writer is dropped from the log: what the log
holds is never more than this behind the pipeline, so a kill -9 costs at most about a second."""
FLUSH_EVERY_S = 0.5
"""How often the writer waits for Rerun to hand everything logged to the file (bounds Rerun's queues)."""
SYNC_EVERY_S = 1.0
"""How often the file is fsynced (by a thread of its own: an fsync may take a while)."""
FLUSH_TIMEOUT_S = 30.0
NOTES_MAX = 256
"""Source-error lines waiting for the writer at most (more are counted, not kept)."""


@dataclass(frozen=True)
class LogItem:
    """What one frame of a session logs: the frame, its trace, the tracker's state, ``--also``'s trace."""

    seq: int
    frame: Frame
    trace: Trace
    t_ns: int
    tracked: bool = False
    """The session tracks (``state`` is then logged, None meaning 'no track')."""
    state: Any = None
    other: Trace | None = None
    raw: str = "region"
    """What of the frame is recorded exactly: ``region`` (where the pipeline reads) or ``full``."""
    tracker_before: dict | None = None
    """The tracker's state before this frame (``Tracker.snapshot``), so a clip starting here replays."""
    stack_before: dict | None = None
    """The stack this frame runs with (``ccs_pose.stack.Stacker.state``), for the same reason."""

    @property
    def nbytes(self) -> int:
        """The raw bytes the item holds alive (image and depth)."""
        d = self.frame.depth_mm
        return self.frame.image.nbytes + (0 if d is None else d.nbytes)


def log_item(rec: Any, item: LogItem, cloud: CloudSettings = log.DEFAULT_CLOUD, encoder: Executor | None = None
             ) -> None:
    """Everything one frame logs, in the order the loop always logged it (``encoder``: see ``log.log_frame``)."""
    log.log_frame(rec, item.seq, item.frame, item.trace, item.t_ns, cloud, raw=item.raw, tracker=item.tracker_before,
                  encoder=encoder, stack=item.stack_before)
    if item.tracked:
        log.log_track(rec, item.state)
    if item.other is not None:
        log.log_other(rec, item.other)


class Durable:
    """fsync of the recording file once a second, on a thread of its own, through a second
    read-only descriptor (Rerun owns the writing one; an fsync of any descriptor of a file
    writes all of its data). ``sync()`` fsyncs now."""

    def __init__(self, path: Path, every_s: float = SYNC_EVERY_S) -> None:
        self.path, self.every_s = path, every_s
        self._fd: int | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.syncs = 0

    def sync(self) -> None:
        """fsync what Rerun has written so far; the first call also fsyncs the folder (the file's name)."""
        with self._lock:
            try:
                if self._fd is None:
                    self._fd = os.open(self.path, os.O_RDONLY)
                    _fsync_dir(self.path.parent)
                os.fsync(self._fd)
                self.syncs += 1
            except OSError:
                pass  # a file system without fsync (or the file gone): durability is best effort, the log goes on

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="ccs-viz-fsync", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            self.sync()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        with self._lock:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def flush_durably(rec: Any, durable: Durable | None) -> None:
    """Everything logged so far into the file (Rerun's batcher and file sink), then onto the disk."""
    rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    if durable is not None:
        durable.sync()


class Drops:
    """Frames dropped from the log, as ranges (bounded however long the writer stays behind)."""

    def __init__(self) -> None:
        self.total = 0
        self._pending: list[list[int]] = []
        self._lock = threading.Lock()

    def add(self, seq: int) -> None:
        with self._lock:
            self.total += 1
            if self._pending and self._pending[-1][1] == seq - 1:
                self._pending[-1][1] = seq
            else:
                self._pending.append([seq, seq])

    def take(self) -> tuple[list[list[int]], int]:
        """The ranges dropped since the last call, and the total so far."""
        with self._lock:
            out, self._pending = self._pending, []
            return out, self.total


class Encoder(ThreadPoolExecutor):
    """The writer's second thread: it encodes each frame's raw inputs (``log.encode_raw``: the
    context JPEG and the exact regions' bytes; cv2 lets go of the GIL) while the writer logs the
    frame's views, so on two cores the log keeps up with more frames. ``cpu_s``: the CPU time of that work."""

    def __init__(self) -> None:
        super().__init__(max_workers=1, thread_name_prefix="ccs-viz-encode")
        self.cpu_s = 0.0

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        def timed() -> Any:
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu_s += time.thread_time() - t0

        return super().submit(timed)


class LogWriter:
    """A thread that logs ``LogItem``s to ``rec`` in order; ``submit`` never waits.

    ``close()`` logs what is still queued, flushes and fsyncs, and stops the thread. A frame
    whose logging raises is counted (``failed``, first message in ``failure``) and the
    writer goes on with the next.
    """

    def __init__(self, rec: Any, *, capacity: int = LOG_QUEUE_FRAMES, cloud: CloudSettings = log.DEFAULT_CLOUD,
                 durable: Durable | None = None, flush_every_s: float = FLUSH_EVERY_S,
                 on_logged: Callable[[LogItem], None] | None = None) -> None:
        self.rec, self.cloud, self.durable, self.flush_every_s = rec, cloud, durable, flush_every_s
        self.on_logged = on_logged
        self.drops = Drops()
        self.logged = 0
        self.failed = 0
        self.failure: str | None = None
        self.notes_dropped = 0
        self.max_queued = 0
        self.log_ms: deque[float] = deque(maxlen=10_000)
        """Wall time of logging each of the last frames, on the writer thread."""
        self.cpu_s = 0.0
        """The writer thread's CPU time (set when it ends)."""
        self.encoder = Encoder()
        self._q: queue.Queue[tuple[float, LogItem, bool] | None] = queue.Queue(maxsize=capacity)
        self._notes: queue.Queue[tuple[str, str]] = queue.Queue(maxsize=NOTES_MAX)
        self._thread = threading.Thread(target=self._run, name="ccs-viz-log", daemon=True)
        self._closed = False
        self._last: LogItem | None = None
        self._drops_shown: int | None = None
        flush_durably(rec, durable)  # the properties (logged before) are the first thing on the disk
        if durable is not None:
            durable.start()
        if cloud.average:
            load_open3d()  # its import (a second or more) before the first frame, not while frames wait and age
        self._thread.start()

    @property
    def dropped(self) -> int:
        return self.drops.total

    def submit(self, item: LogItem) -> bool:
        """Queue a frame for the log; False (and counted) when the writer is behind and it was dropped."""
        try:
            self._q.put_nowait((time.monotonic(), item, True))
        except queue.Full:
            self.drops.add(item.seq)
            return False
        self.max_queued = max(self.max_queued, self._q.qsize())
        return True

    def put(self, item: LogItem) -> None:
        """Queue a frame for the log, waiting while the queue is full (a replay logs every frame)."""
        self._q.put((time.monotonic(), item, False))
        self.max_queued = max(self.max_queued, self._q.qsize())

    def note_source_error(self, name: str, reason: str) -> None:
        """A frame the source skipped, for the status log (logged before the next frame)."""
        try:
            self._notes.put_nowait((name, reason))
        except queue.Full:
            self.notes_dropped += 1

    def close(self) -> None:
        """Log everything queued, flush, fsync; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._q.put(None)
        self._thread.join()
        self.encoder.shutdown()
        try:
            self._log_notes()
            if self._last is not None:  # drops after the last frame logged
                self._log_drops(self._last)
            flush_durably(self.rec, self.durable)
        finally:
            if self.durable is not None:
                self.durable.close()

    def summary(self) -> str:
        """'; 12 frames not logged (the writer fell behind)' or ''."""
        parts = []
        if self.dropped:
            parts.append(f"{self.dropped} frame{'s' if self.dropped != 1 else ''} not logged (the writer fell behind; "
                         "the viewer's series/quality/log_dropped shows when)")
        if self.failed:
            parts.append(f"{self.failed} frame{'s' if self.failed != 1 else ''} failed to log ({self.failure})")
        return "".join(f"; {p}" for p in parts)

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        try:
            self._loop()
        finally:
            self.cpu_s = time.thread_time()

    def _loop(self) -> None:
        last_sync = time.monotonic()
        while True:
            try:
                got = self._q.get(timeout=0.1)
            except queue.Empty:
                got = False
            if got is None:
                return
            self._log_notes()
            if got is not False:
                queued_at, item, droppable = got
                if droppable and time.monotonic() - queued_at > MAX_LAG_S:
                    self.drops.add(item.seq)
                    self._log_drops(item)
                else:
                    self._log(item)
            if time.monotonic() - last_sync >= self.flush_every_s:
                try:
                    self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
                except RuntimeError as e:  # a sink that cannot take more: the caller's close() reports it
                    self._fail(e)
                last_sync = time.monotonic()

    def _log(self, item: LogItem) -> None:
        t0 = time.perf_counter()
        try:
            self._log_drops(item)
            log_item(self.rec, item, self.cloud, self.encoder)
            self.logged += 1
            self._last = item
            self.log_ms.append((time.perf_counter() - t0) * 1e3)
            if self.on_logged is not None:
                self.on_logged(item)
        except Exception as e:  # noqa: BLE001 - one frame that cannot be logged must not end the session
            self._fail(e)

    def _log_drops(self, item: LogItem) -> None:
        """The drops since the last frame logged, at ``item``'s time, sent on at once (they are
        small and would wait in Rerun's batcher, while the frames after them leave it at once);
        the count's series gets a point where it changes (and at the first frame), not every frame."""
        log.set_time(self.rec, item.seq, item.t_ns)
        ranges, total = self.drops.take()
        if total == self._drops_shown:
            return
        log_drops(self.rec, ranges, total)
        self._drops_shown = total
        if ranges:
            self.rec.flush(timeout_sec=0.0)

    def _fail(self, e: BaseException) -> None:
        self.failed += 1
        if self.failure is None:
            self.failure = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"

    def _log_notes(self) -> None:
        while True:
            try:
                name, reason = self._notes.get_nowait()
            except queue.Empty:
                return
            log.log_source_error(self.rec, name, reason)


def log_drops(rec: Any, ranges: list[list[int]], total: int) -> None:
    """The running count of frames dropped from the log (a series), and which frames (one row
    per gap, read by the replay so that a gap is known to be one); at the current time."""
    import rerun as rr

    from . import paths

    rec.log(paths.LOG_DROPPED, rr.Scalars(float(total)))
    if not ranges:
        return
    seqs = [s for a, b in ranges for s in range(a, b + 1)]
    rec.log(paths.RAW_DROPPED, rr.AnyValues(seqs=seqs))
    text = ", ".join(f"{a}" if a == b else f"{a}–{b}" for a, b in ranges)
    rec.log(paths.STATUS_LOG, rr.TextLog(f"frames {text} not logged: the writer fell behind ({total} in all)",
                                         level=rr.TextLogLevel.WARN))
