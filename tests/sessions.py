"""A live session recorded into a file, as the tests that read recordings back all need one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ccs_pose import Params
from ccs_pose.frame import Frame
from ccs_viz.recording.log import log_session
from ccs_viz.recording.recorder import live_items, record
from ccs_viz.recording.sinks import SinkOptions, open_session


def record_to(path: Path, frames: list[Frame], params: Params, app: str = "test", **options: Any):
    """``frames`` through the live loop into ``path`` (properties first, as ``ccs-viz live``
    logs them); ``options`` go to ``record``. The loop's statistics."""
    s = open_session(SinkOptions(save=path), app, None)
    try:
        log_session(s.rec, params, source="test")
        return record(live_items(frames), s.rec, params, **options)
    finally:
        s.close()
