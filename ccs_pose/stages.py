"""What both methods share: timing a stage into the trace, and the crop with its stage images."""

from __future__ import annotations

import time
from collections.abc import Callable

from . import trace as T
from .frame import Frame, Rect, Rectangles
from .params import Params
from .preprocess import CropError, StageImages, stages


class timed:
    """Add the block's wall time to ``tr.timings_ms[stage]`` (a stage timed twice adds up).

    A class rather than a ``contextmanager`` generator: a frame enters a few dozen of these, and
    the generator's machinery cost more than the clock."""

    __slots__ = ("tr", "stage", "t0")

    def __init__(self, tr: T.Trace, stage: str) -> None:
        self.tr, self.stage = tr, stage

    def __enter__(self) -> None:
        self.t0 = time.perf_counter()

    def __exit__(self, *exc: object) -> None:
        t = self.tr.timings_ms
        t[self.stage] = t.get(self.stage, 0.0) + (time.perf_counter() - self.t0) * 1e3


def crop_and_stages(tr: T.Trace, frame: Frame, p: Params, crop: Callable[[Rectangles, int, int], Rect],
                    lazy: bool = False) -> bool:
    """The crop (each method has its own rule) and the six stage images, timed as 'preprocess'.

    lazy: only the gray crop now, the other stages when first read (``StageImages``).
    False, with the trace failed, when the rectangles give no crop.
    """
    w, h = frame.size
    with timed(tr, "preprocess"):
        try:
            tr.crop = crop(frame.rects, w, h)
        except CropError as e:
            tr.fail(T.BAD_RECTANGLES, str(e))
            return False
        tr.images = StageImages(frame.image, tr.crop, p) if lazy else stages(frame.image, tr.crop, p)
    return True
