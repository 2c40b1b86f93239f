"""What every frame source shares: frame limit, error reports, end reason, idempotent close.

A source is iterated once. Iteration ends — and the device or file is released — when the
source runs out (end of file, camera silent, frame limit), so a session always ends
cleanly. A frame that cannot be read does not end the stream: it becomes a ``FrameError``
appended to ``source.errors`` and passed to ``on_error`` (so the live loop can log it the
moment it happens), and the next frame follows.

Every source gets a watchdog: its frames are produced on a thread of their own and the
consumer waits at most ``frame_timeout_s`` for each (``first_frame_timeout_s`` for the
first, which includes opening the device). A source that stops delivering — a cable pulled,
a driver hung, a stalled file system — ends the stream within that time with the reason
in ``end_reason``, and everything logged before stays (the recording is closed as usual).
A frame whose resolution differs from the stream's first ends the stream too (a camera that
switched mode is reporting wrong intrinsics); a frame a source cannot decode is skipped with
its reason (``report``).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ccs_pose.frame import Frame, valid_depth
from ccs_pose.source_protocol import SourceError


@dataclass(frozen=True)
class FrameError:
    """A frame the source skipped: its name (or number), its index in the stream, a one-line reason."""

    name: str
    index: int
    reason: str


OnError = Callable[[FrameError], None]


class BaseSource:
    """Common behaviour; subclasses implement ``_frames()`` and ``_release()``.

    ``end_reason`` says, after iteration, why the stream ended ("end of file",
    "camera stopped delivering frames", "frame limit reached", ...).
    """

    name: str = "source"
    frame_timeout_s: float | None = 1.25
    """Longest wait for a frame after the first; None: no watchdog. A camera delivers every
    33-100 ms; 1.25 s (plus stopping the producer) keeps the end of a dead stream under 2 s."""
    first_frame_timeout_s: float = 20.0
    """Longest wait for the first frame: opening a device or starting a render process."""
    fixed_resolution: bool = True
    """A camera's resolution is fixed for a session: a frame of another size ends the stream."""

    def __init__(self, name: str, *, frames: int | None = None, on_error: OnError | None = None,
                 frame_timeout_s: float | None | str = "default") -> None:
        if frames is not None and frames < 0:
            raise SourceError(f"frame limit must be >= 0, got {frames}")
        if frame_timeout_s != "default":
            if frame_timeout_s is not None and not (isinstance(frame_timeout_s, (int, float)) and frame_timeout_s > 0):
                raise SourceError(f"frame timeout must be > 0 s, got {frame_timeout_s}")
            self.frame_timeout_s = frame_timeout_s  # type: ignore[assignment]
        self._stop = threading.Event()
        self._producer: threading.Thread | None = None
        self._queue: queue.Queue | None = None
        self._consumer_reason: str | None = None
        self.name = name
        self.max_frames = frames
        self.errors: list[FrameError] = []
        self.end_reason: str | None = None
        self._on_error = on_error
        self._closed = False
        self._started = False

    # -- subclass hooks
    def _frames(self) -> Iterator[Frame]:
        raise NotImplementedError

    def _release(self) -> None:
        """Free the device / file; called once."""

    # -- shared behaviour
    def report(self, name: str, index: int, reason: str) -> None:
        """Record a skipped frame and tell the caller now (in stream order, on the consumer's thread)."""
        err = FrameError(str(name), int(index), " ".join(str(reason).split()))
        if self._queue is not None and threading.current_thread() is self._producer:
            self._put(self._queue, ("report", err))  # delivered between the frames it came between
            return
        self._deliver(err)

    def _deliver(self, err: FrameError) -> None:
        self.errors.append(err)
        if self._on_error is not None:
            self._on_error(err)

    def __iter__(self) -> Iterator[Frame]:
        if self._closed or self._started:
            raise SourceError(f"{self.name}: a source can be iterated only once; open it again")
        self._started = True
        try:
            if self.max_frames == 0:
                self.end_reason = "frame limit reached"
                return
            size: tuple[int, int] | None = None
            for count, frame in enumerate(self._watched(self._frames()), 1):
                if self.fixed_resolution and size is not None and frame.size != size:
                    self._end(f"the resolution changed from {size[0]}×{size[1]} to "
                              f"{frame.size[0]}×{frame.size[1]} at frame {frame.name}")
                    return
                size = frame.size
                yield frame
                if self.max_frames is not None and count >= self.max_frames:
                    self._end("frame limit reached")
                    return
        finally:
            self.close()
            if self._consumer_reason is not None:  # the consumer's reason, not what the producer ran on to
                self.end_reason = self._consumer_reason

    def _end(self, reason: str) -> None:
        self.end_reason = self._consumer_reason = reason

    def _watched(self, frames: Iterator[Frame]) -> Iterator[Frame]:
        """``frames``, produced on a thread of their own, each waited for at most the timeout."""
        if self.frame_timeout_s is None:
            yield from frames
            return
        q: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=1)
        self._queue = q
        self._producer = threading.Thread(target=self._produce, args=(frames, q), name=f"source {self.name}",
                                          daemon=True)
        self._producer.start()
        wait = self.first_frame_timeout_s
        while True:
            try:
                kind, item = q.get(timeout=wait)
            except queue.Empty:
                self._end(f"no frame within {wait:g} s: the source stopped delivering "
                          f"(watchdog; {len(self.errors)} frames skipped before)")
                return
            if kind == "end":
                return
            if kind == "error":
                raise item
            if kind == "report":
                self._deliver(item)
                continue
            yield item
            wait = self.frame_timeout_s

    def _produce(self, frames: Iterator[Frame], q: queue.Queue) -> None:
        """Producer thread: hand frames over one at a time until the source ends or is stopped."""
        try:
            for frame in frames:
                if not self._put(q, ("frame", frame)):
                    return
            self._put(q, ("end", None))
        except BaseException as e:  # noqa: BLE001 - re-raised in the consumer's thread
            self._put(q, ("error", e))
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()  # in this thread, which owns the generator

    def _put(self, q: queue.Queue, item: tuple[str, Any]) -> bool:
        while not self._stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def stopping(self) -> bool:
        """True once the source is closed: a source's own waits (a stall, a retry) end early on it."""
        return self._stop.is_set()

    def wait_or_stop(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True when the source was closed meanwhile."""
        return self._stop.wait(seconds)

    def close(self) -> None:
        """Stop the producer (given a moment to leave the device), then release the device; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        producer = self._producer
        if producer is not None and producer is not threading.current_thread():
            producer.join(timeout=1.0)  # a producer stuck in a device call is unblocked by _release
        self._release()

    def __enter__(self) -> BaseSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Clock:
    """Capture times in seconds since the source's first frame, from the device's own clock."""

    def __init__(self) -> None:
        self._t0: float | None = None

    def seconds(self, device_s: float) -> float:
        if self._t0 is None:
            self._t0 = device_s
        return float(device_s - self._t0)


def depth_to_mm(raw: np.ndarray, mm_per_unit: float = 1.0) -> np.ndarray:
    """A depth map in device units -> float32 millimetres, NaN where invalid (0, negative, inf, NaN)."""
    d = np.asarray(raw).astype(np.float32) * np.float32(mm_per_unit)
    d[~valid_depth(d)] = np.nan
    return d
