"""What every frame source shares: frame limit, error reports, end reason, idempotent close.

A source is iterated once. Iteration ends — and the device or file is released — when the
source runs out (end of file, camera silent, frame limit), so a session always ends
cleanly. A frame that cannot be read does not end the stream: it becomes a ``FrameError``
appended to ``source.errors`` and passed to ``on_error`` (so the live loop can log it the
moment it happens), and the next frame follows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from ccs_pose.frame import Frame, valid_depth
from ccs_pose.source import SourceError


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

    def __init__(self, name: str, *, frames: int | None = None, on_error: OnError | None = None) -> None:
        if frames is not None and frames < 0:
            raise SourceError(f"frame limit must be >= 0, got {frames}")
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
        """Record a skipped frame and tell the caller now."""
        err = FrameError(str(name), int(index), " ".join(str(reason).split()))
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
            count = 0
            for frame in self._frames():
                yield frame
                count += 1
                if self.max_frames is not None and count >= self.max_frames:
                    self.end_reason = "frame limit reached"
                    return
        finally:
            self.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._release()

    def __enter__(self) -> "BaseSource":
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
