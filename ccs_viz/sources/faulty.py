"""A source with injected faults, to prove a session survives a camera that fails.

``ccs-viz live sim --inject stall@30,corrupt@10,resize@50`` wraps any source; each fault is
``KIND@N[:SECONDS]``, N the stream's frame position (0-based):

| fault          | what the camera does                                   | what the session does                      |
|----------------|--------------------------------------------------------|--------------------------------------------|
| ``stall@N[:S]``| stops delivering before frame N (for S s, default 60)  | the watchdog ends it within 1.25 s         |
| ``delay@N[:S]``| delivers frame N S s late (default 0.5)                | goes on                                    |
| ``corrupt@N``  | delivers frame N with half its pixel buffer            | skips the frame, its reason logged         |
| ``timeout@N``  | its driver reports a timeout at frame N                | ends with the driver's message, exit 2     |
| ``resize@N``   | switches to half the resolution from frame N on        | ends: the intrinsics no longer hold        |

In every case the frames before the fault are recorded and the file is complete.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ccs_pose.frame import Frame, Intrinsics, Rect, Rectangles
from ccs_pose.source_protocol import SourceError

from .base import BaseSource, OnError

FAULTS = {"stall": 60.0, "delay": 0.5, "corrupt": None, "timeout": None, "resize": None}
"""Fault kinds and their default duration in seconds (None: takes none)."""

_SPEC = re.compile(r"^(?P<kind>[a-z]+)@(?P<at>\d{1,9})(?::(?P<s>\d+(?:\.\d+)?))?$")


@dataclass(frozen=True)
class Fault:
    kind: str
    at: int
    seconds: float | None = None


def parse_faults(spec: str) -> list[Fault]:
    """``stall@30,corrupt@10:``... → Faults; a one-line SourceError for anything else."""
    out = []
    for part in (p.strip() for p in spec.split(",")):
        m = _SPEC.match(part)
        if m is None or m["kind"] not in FAULTS:
            raise SourceError(f"--inject expects KIND@FRAME[:SECONDS] with KIND one of {', '.join(FAULTS)}, "
                              f"got {part!r}")
        default = FAULTS[m["kind"]]
        if m["s"] is not None and default is None:
            raise SourceError(f"--inject: {m['kind']} takes no duration, got {part!r}")
        seconds = float(m["s"]) if m["s"] is not None else default
        if seconds is not None and seconds > 3600:
            raise SourceError(f"--inject: at most 3600 s, got {part!r}")
        out.append(Fault(m["kind"], int(m["at"]), seconds))
    return out


class FaultySource(BaseSource):
    """Another source's frames with the faults of ``spec`` injected (see the module table)."""

    def __init__(self, inner: BaseSource, spec: str, *, frames: int | None = None, on_error: OnError | None = None,
                 frame_timeout_s: float | None | str = "default") -> None:
        self.faults = parse_faults(spec)
        super().__init__(f"{inner.name} (faults: {spec})", frames=frames, on_error=on_error,
                         frame_timeout_s=frame_timeout_s)
        self.inner = inner
        inner.frame_timeout_s = None  # iterated on this source's producer thread, under its watchdog
        inner._on_error = lambda e: self.report(e.name, e.index, e.reason)

    def _frames(self) -> Iterator[Frame]:
        resized = False
        for i, frame in enumerate(self.inner):
            skip = False
            for fault in (f for f in self.faults if f.at == i):
                if fault.kind in ("stall", "delay"):
                    if self.wait_or_stop(fault.seconds or 0.0):
                        return
                elif fault.kind == "timeout":
                    raise SourceError(f"frame {i}: the device reported a timeout (injected fault)")
                elif fault.kind == "resize":
                    resized = True
                elif fault.kind == "corrupt":
                    skip = True
                    self.report(frame.name, frame.index, _corrupt_reason(frame))
            if skip:
                continue
            if self.inner.end_reason:
                self.end_reason = self.inner.end_reason
            yield half_size(frame) if resized else frame
        self.end_reason = self.end_reason or self.inner.end_reason

    def _release(self) -> None:
        self.inner.close()


def _corrupt_reason(frame: Frame) -> str:
    """What a source says of a frame whose pixel buffer came half full: the Frame check's message."""
    short = frame.image.reshape(-1)[: frame.image.size // 2]
    try:
        Frame(name=frame.name, image=short, depth_mm=None, intrinsics=frame.intrinsics, rects=frame.rects)
    except ValueError as e:
        return f"corrupt frame ({e})"
    return "corrupt frame"


def half_size(frame: Frame) -> Frame:
    """The frame as a camera switched to half the resolution would deliver it (intrinsics scaled)."""
    h, w = frame.image.shape[:2]
    image = cv2.resize(frame.image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    depth = None if frame.depth_mm is None else np.ascontiguousarray(frame.depth_mm[: h // 2 * 2:2, : w // 2 * 2:2])
    k = frame.intrinsics
    intr = Intrinsics(k.fx / 2, k.fy / 2, k.cx / 2, k.cy / 2, k.dist)

    def half(r: Rect | None) -> Rect | None:
        return None if r is None else Rect(r.x1 / 2, r.y1 / 2, r.x2 / 2, r.y2 / 2)

    return replace(frame, image=image, depth_mm=depth, intrinsics=intr,
                   rects=Rectangles(half(frame.rects.upper), half(frame.rects.lower)), truth=None)
