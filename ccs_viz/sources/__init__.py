"""Frame sources chosen by a short name: ``open_source("realsense", "walk.db3")``.

| kind        | arg                                   | depth                  | rectangles        |
|-------------|---------------------------------------|------------------------|-------------------|
| ``sim``     | trajectory (default ``approach``)     | simulated, mm          | simulated         |
| ``zed``     | none = camera, or an ``.svo`` file    | SDK depth, mm          | none              |
| ``realsense``| none / serial = camera, or a ``.bag``/``.db3`` | aligned to colour, mm | none   |
| ``folder``  | dataset folder (docs/data-format.md)  | the folder's           | the folder's      |
| ``video``   | video file, or camera index ``0``     | ``depth_mm`` plane or none | none          |

"none" rectangles are what ``ccs_pose.detector.with_detector`` fills in. Every source is
a ``ccs_pose.source_protocol.Source`` (closeable, context manager, iterated once) plus:
``errors`` (``FrameError`` list of skipped frames, also passed to ``on_error`` as they
happen) and ``end_reason`` (why the stream ended). Camera SDKs are imported only when
their source is opened; a missing SDK, camera or file is a one-line ``SourceError``.
"""

from __future__ import annotations

from typing import Any

from ccs_pose.source_protocol import Source, SourceError

from .base import BaseSource, FrameError, OnError

KINDS = ("sim", "zed", "realsense", "folder", "video")

# options each kind accepts besides frames / on_error
_OPTIONS: dict[str, set[str]] = {
    "sim": {"config", "realtime", "fps"},
    "zed": {"resolution", "depth_mode"},
    "realsense": {"width", "height", "fps", "timeout_s"},
    "folder": {"fps"},
    "video": {"calibration"},
}


def open_source(kind: str, arg: str | None = None, *, frames: int | None = None, depth_mm: float | None = None,
                seed: int = 0, on_error: OnError | None = None, inject: str | None = None,
                frame_timeout_s: float | None | str = "default", **opts: Any) -> BaseSource:
    """Open the source ``kind`` (one of ``KINDS``); see the module table for ``arg``.

    frames: stop after this many frames (None = until the source ends). depth_mm: the
    constant depth plane of a ``video`` source. seed: the simulator's random seed.
    on_error: called with each ``FrameError`` (a skipped frame) as it happens.
    inject: faults to inject (``sources.faulty``: ``stall@30,corrupt@10,resize@50``).
    frame_timeout_s: the watchdog's wait for a frame (``BaseSource.frame_timeout_s``), None for none.
    Raises ``SourceError`` (one line) when the source cannot be opened.
    """
    if kind not in KINDS:
        raise SourceError(f"unknown source {kind!r}; choose one of {', '.join(KINDS)}")
    unknown = set(opts) - _OPTIONS[kind]
    if unknown:
        raise SourceError(f"the {kind} source has no option {', '.join(sorted(unknown))}")
    if depth_mm is not None and kind != "video":
        raise SourceError(f"a fixed depth (--depth-mm) is only for the video source; {kind} measures its own")
    if inject is not None:
        from .faulty import FaultySource, parse_faults

        parse_faults(inject)  # a bad spec fails before any device is opened
        inner = open_source(kind, arg, depth_mm=depth_mm, seed=seed, **opts)
        return FaultySource(inner, inject, frames=frames, on_error=on_error, frame_timeout_s=frame_timeout_s)
    common = {"frames": frames, "on_error": on_error}
    src = _open_kind(kind, arg, depth_mm, seed, common, opts)
    if frame_timeout_s != "default":
        src.frame_timeout_s = frame_timeout_s  # type: ignore[assignment]
    return src


def _open_kind(kind: str, arg: str | None, depth_mm: float | None, seed: int, common: dict, opts: dict) -> BaseSource:
    if kind == "sim":
        from .sim_live import SimLiveSource

        return SimLiveSource(arg, seed=seed, **common, **opts)
    if kind == "folder":
        from .folder import FolderSource

        return FolderSource(_required(kind, arg, "a dataset folder"), **common, **opts)
    if kind == "video":
        from .video import VideoSource

        return VideoSource(_required(kind, arg, "a video file or a camera index"), depth_mm=depth_mm, **common, **opts)
    if kind == "realsense":
        from .realsense import RealSenseSource

        return RealSenseSource(arg, **common, **opts)
    from .zed import ZedSource

    return ZedSource(arg, **common, **opts)


def _required(kind: str, arg: str | None, what: str) -> str:
    if arg is None or not str(arg).strip():
        raise SourceError(f"the {kind} source needs {what}")
    return str(arg)


__all__ = ["KINDS", "open_source", "BaseSource", "FrameError", "Source", "SourceError"]
