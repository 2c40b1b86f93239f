"""``live --snapshot SECONDS``: keep the last seconds in memory, write a recording around each failure.

Like rosbag2's snapshot mode: the frames of the last ``SECONDS`` (their ``LogItem``: the
frame, its trace, the tracker's state) stay in memory, bounded by time and by bytes
(``MEMORY_MAX``). A frame that fails (status ``no_pose``, which includes ``untrusted``, or
``error``) or a SIGUSR1 opens a snapshot: the frames in memory, the failing frame and
``AFTER_FRAMES`` more go into a self-contained ``.rrd`` (recording properties, blueprint,
every frame logged exactly as a session logs it, so ``ccs-viz replay`` takes it).

So that a run of failures does not write a flood of files:
- failures while a snapshot is open join it (its end moves to ``AFTER_FRAMES`` past the
  latest), up to ``2 × SECONDS`` of frames in one file (then it is closed);
- a snapshot never holds a frame of the one before (the next starts after it);
- at most one snapshot opens per ``SECONDS`` (failures in between are counted, and named
  in the next file's note), and at most ``MAX_FILES`` per session.

A snapshot that starts while a still socket's crops are averaged (``Params.stack_frames``)
also holds the raw inputs of the stack's member frames as lead-in, as a clip does
(``reading.clip``): the ring keeps up to ``stack_frames − 1`` frames beyond its seconds for
them, and the replay rebuilds the stack its first frame ran with.

Files are written by a thread of their own, one at a time, beside the live loop; a failure
while one file waits to be written opens none. Memory: the ring, the open snapshot and the
file being written, each at most ``MEMORY_MAX`` of raw frames (they share most frames).
"""

from __future__ import annotations

import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ccs_pose.params import Params

from .writer import LogItem, log_item

AFTER_FRAMES = 5
"""Frames written after the (last) failing one."""
MEMORY_MAX = 1 << 30
"""Raw bytes the frames in memory may hold at most (~160 frames of 1280×720 with depth)."""
MAX_FILES = 20
DEFAULT_DIR = Path("recordings")


@dataclass
class _Open:
    """A snapshot being collected."""

    items: list[LogItem]
    reasons: list[str]
    end_seq: int
    opened_at: float
    nbytes: int = 0
    limit_frames: int = 0
    lead_in: list[LogItem] = field(default_factory=list)
    """The stack members of the first frame, from before it (written as raw rows only)."""


@dataclass
class Written:
    path: Path
    first: int
    last: int
    frames: int
    reasons: list[str]
    lead_in: int = 0

    def line(self) -> str:
        why = "; ".join(self.reasons[:3]) + (f"; {len(self.reasons) - 3} more" if len(self.reasons) > 3 else "")
        lead = f", and the raw inputs of the {self.lead_in} frames its first one was averaged with" \
            if self.lead_in else ""
        return f"snapshot: {self.path} (frames {self.first}-{self.last}, {self.frames} frames{lead}: {why})"


@dataclass
class Snapshots:
    """The ring of recent frames and the snapshots cut from it. ``see`` every frame, in order."""

    seconds: float
    folder: Path
    params: Params
    source: str
    blueprint: Any = None
    echo: Callable[[str], None] = print
    memory_max: int = MEMORY_MAX
    written: list[Written] = field(default_factory=list)
    skipped: int = 0
    """Failures that opened no snapshot (rate limit, file limit)."""
    errors: list[str] = field(default_factory=list)
    _ring: deque = field(default_factory=deque)
    _ring_bytes: int = 0
    _open: _Open | None = None
    _last_seq: int = -1
    """The last frame a snapshot holds (the next starts after it)."""
    _last_opened: float = -1e18
    _requested: str | None = None
    _files: int = 0
    _queue: deque = field(default_factory=deque)
    _thread: threading.Thread | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        from .sinks import check_writable

        check_writable(self.folder / "snapshot.rrd")  # a one-line error now, not at the first failure
        self._thread = threading.Thread(target=self._write_loop, name="ccs-viz-snapshot", daemon=True)
        self._wake = threading.Event()
        self._closing = False
        self._thread.start()

    # ------------------------------------------------------------------ main thread
    def request(self, reason: str = "SIGUSR1") -> None:
        """Open a snapshot at the next frame (safe from a signal handler: it only sets a field)."""
        self._requested = reason

    def see(self, item: LogItem) -> None:
        now = time.monotonic()
        self._remember(now, item)
        failed = item.trace.status != "ok"
        reason = f"{item.trace.failure or item.trace.status} at frame {item.seq}" if failed else None
        if self._requested is not None:
            reason, self._requested = f"{self._requested} at frame {item.seq}", None
        if self._open is not None:
            self._open.items.append(item)
            self._open.nbytes += item.nbytes
            if reason:
                self._open.reasons.append(reason)
                self._open.end_seq = item.seq + AFTER_FRAMES
            full = len(self._open.items) >= self._open.limit_frames or self._open.nbytes >= self.memory_max
            if item.seq >= self._open.end_seq or full:
                self._close()
            return
        if reason:
            self._start(now, item, reason)

    def close(self) -> None:
        """Write the open snapshot with what came after it, wait for every file; idempotent."""
        if self._open is not None:
            self._close()
        self._closing = True
        self._wake.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def summary(self) -> str:
        n = len(self.written)
        out = f"snapshots: {n} file{'s' if n != 1 else ''} in {self.folder}"
        if self.skipped:
            out += f"; {self.skipped} failures opened none (at most one per {self.seconds:g} s, {MAX_FILES} a session)"
        return out

    def _remember(self, now: float, item: LogItem) -> None:
        """The ring: the last ``seconds`` of frames, and as many before them as a stack may hold
        (a snapshot's lead-in), within ``memory_max``."""
        self._ring.append((now, item))
        self._ring_bytes += item.nbytes
        extra = max(0, self.params.stack_frames - 1)
        while self._ring and (self._ring_bytes > self.memory_max
                              or (len(self._ring) > extra and now - self._ring[extra][0] > self.seconds)):
            self._ring_bytes -= self._ring.popleft()[1].nbytes

    def _start(self, now: float, item: LogItem, reason: str) -> None:
        with self._lock:
            waiting = len(self._queue)
        if now - self._last_opened < self.seconds or self._files >= MAX_FILES or waiting:
            self.skipped += 1  # (waiting: the file before is not even started; memory stays bounded)
            return
        items = [it for t, it in self._ring if it.seq > self._last_seq and now - t <= self.seconds]
        per_s = len(items) / max(self.seconds, 1e-9)
        self._open = _Open(items, [reason], item.seq + AFTER_FRAMES, now, sum(it.nbytes for it in items),
                           limit_frames=max(len(items) + AFTER_FRAMES, int(2 * self.seconds * per_s) + 1),
                           lead_in=self._members(items[0]))
        self._last_opened = now
        self._files += 1
        if item.seq >= self._open.end_seq:
            self._close()

    def _members(self, first: LogItem) -> list[LogItem]:
        """The ring's frames the stack of ``first`` was made of (its recorded ``stack_before``)."""
        state = first.stack_before
        wanted = {first.seq + m[0] for m in state.get("members", ())} if isinstance(state, dict) else set()
        return [it for _, it in self._ring if it.seq in wanted]

    def _close(self) -> None:
        snap, self._open = self._open, None
        assert snap is not None
        if skipped := self.skipped:
            snap.reasons.append(f"{skipped} failures before it opened no snapshot")
        self._last_seq = snap.items[-1].seq
        with self._lock:
            self._queue.append(snap)
        self._wake.set()

    # ------------------------------------------------------------------ the writing thread
    def _write_loop(self) -> None:
        while True:
            self._wake.wait(timeout=0.5)
            self._wake.clear()
            while True:
                with self._lock:
                    snap = self._queue.popleft() if self._queue else None
                if snap is None:
                    break
                try:
                    w = write_snapshot(snap.items, snap.reasons, self.folder, self.params, self.source,
                                       self.blueprint, snap.lead_in)
                except Exception as e:  # noqa: BLE001 - a snapshot that cannot be written is reported; live goes on
                    msg = f"snapshot not written: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                    self.errors.append(msg)
                    self.echo(msg)
                    continue
                self.written.append(w)
                self.echo(w.line())
            if self._closing:
                with self._lock:
                    if not self._queue:
                        return


def write_snapshot(items: list[LogItem], reasons: list[str], folder: Path, params: Params, source: str,
                   blueprint: Any = None, lead_in: list[LogItem] | tuple = ()) -> Written:
    """One self-contained recording of ``items``: properties, blueprint, every frame; before them
    the raw rows of ``lead_in`` (the first frame's stack members), each at its offset from the
    first frame (``reading.rrd.LEAD_IN_MAX``)."""
    from .log import encode_raw, log_session, send_raw
    from .sinks import SinkOptions, open_session

    first, last = items[0].seq, items[-1].seq
    path = folder / time.strftime(f"snapshot-%Y%m%d-%H%M%S-frame{first:06d}.rrd")
    session = open_session(SinkOptions(save=path), f"snapshot {source} frames {first}-{last}", blueprint)
    try:
        log_session(session.rec, params, source=source, note="snapshot: " + "; ".join(reasons))
        session.rec.flush(timeout_sec=30.0)  # the properties first in the file
        for it in lead_in:
            row = encode_raw(it.frame, it.t_ns, it.trace, it.raw, it.tracker_before, it.stack_before)
            send_raw(session.rec, it.seq - first, it.t_ns, row, context=False)
        for it in items:
            log_item(session.rec, it)
    finally:
        session.close()
    return Written(path, first, last, len(items), reasons, len(lead_in))


@contextmanager
def on_sigusr1(snaps: Snapshots | None) -> Iterator[None]:
    """SIGUSR1 asks ``snaps`` for a snapshot at the next frame (``kill -USR1 PID``)."""
    if snaps is None or not hasattr(signal, "SIGUSR1"):
        yield
        return
    try:
        old = signal.signal(signal.SIGUSR1, lambda *_: snaps.request())
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGUSR1, old)
