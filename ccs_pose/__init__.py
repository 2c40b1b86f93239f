"""CCS Type 1 socket pose from one stereo-camera frame (the thesis pipeline and better).

The library never logs or draws: ``run(frame, params)`` returns a ``Trace`` holding every
intermediate result, and the viewer (``ccs_viz``) turns traces into Rerun views.
Importing the package loads only the data types; ``run`` loads the pipeline (OpenCV) on its
first call.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .frame import Frame, Intrinsics, Rect, Rectangles, Truth
from .params import Params
from .trace import EllipseFit, Pose, Trace

if TYPE_CHECKING:
    from .track import Prior

__version__ = "0.1.0"

__all__ = ["Frame", "Intrinsics", "Rect", "Rectangles", "Truth", "Params", "Trace", "EllipseFit", "Pose",
           "run", "__version__"]


def run(frame: Frame, params: Params | None = None, prior: Prior | tuple | None = None) -> Trace:
    """Run the pipeline selected by ``params.method`` on one frame (see ``pipeline.run``)."""
    from .pipeline import run as _run

    return _run(frame, params or Params(), prior)
