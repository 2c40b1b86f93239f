"""What both methods share: timing a stage into the trace, and the crop with its stage images."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from . import trace as T
from .frame import Frame, Rect, Rectangles
from .params import Params
from .preprocess import CropError, StageImages, stages


@contextmanager
def timed(tr: T.Trace, stage: str) -> Iterator[None]:
    """Add the block's wall time to ``tr.timings_ms[stage]`` (a stage timed twice adds up)."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        tr.timings_ms[stage] = tr.timings_ms.get(stage, 0.0) + (time.perf_counter() - t0) * 1e3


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
