"""A dataset folder (docs/data-format.md) played as a stream, in name order.

Frames keep the folder's rectangles, depth and ground truth. A dataset has no capture
times, so frame i is stamped ``i / fps`` seconds (fps 30 unless given). A frame whose
files are missing or corrupt is reported as a ``FrameError`` and skipped; its index is
kept free, so indices stay the frames' positions in the folder.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from ccs_pose.dataset import DatasetError, iter_frames, list_names, read_calibration
from ccs_pose.frame import Frame, with_fields
from ccs_pose.source_protocol import SourceError

from .base import BaseSource, OnError


class FolderSource(BaseSource):
    frame_timeout_s = 30.0  # a file, not a camera: a 4K depth map as text takes seconds to parse
    fixed_resolution = False  # a dataset may mix image sizes; each frame carries its own calibration
    def __init__(self, folder: str | Path, *, fps: float = 30.0, frames: int | None = None,
                 on_error: OnError | None = None) -> None:
        path = Path(folder)
        super().__init__(f"folder:{path.name or path}", frames=frames, on_error=on_error)
        if not fps > 0:
            raise SourceError(f"fps must be positive, got {fps}")
        try:
            names = list_names(path)  # checks the folder first ...
            read_calibration(path)  # ... then fails at open, not at the first frame
        except DatasetError as e:
            raise SourceError(str(e)) from None
        if not names:
            raise SourceError(f"{path}: no images in this dataset folder")
        self.folder, self.fps, self.names = path, float(fps), names

    def _frames(self) -> Iterator[Frame]:
        try:
            items = iter_frames(self.folder)
            for index, (name, item) in enumerate(items):
                if isinstance(item, DatasetError):
                    self.report(name, index, str(item))
                    continue
                yield _stamped(item, item.index / self.fps)
        except DatasetError as e:  # calibration deleted while playing: nothing more can be read
            self.report("calibration", -1, str(e))
        self.end_reason = "end of dataset"


def _stamped(frame: Frame, timestamp_s: float) -> Frame:
    """``frame`` with its timestamp: a copy, not ``dataclasses.replace``, whose validation would
    quantise the whole depth map again (it is in its steps already, from ``read_frame``)."""
    return with_fields(frame, timestamp_s=timestamp_s)
