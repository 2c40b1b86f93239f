"""Crop and image preprocessing (thesis §4.4, Listing A.2), one function per stage.

Each stage is a plain OpenCV call so the viewer can show exactly what the next stage
saw; the crop-sized uint8 images go into the trace under the names of
``trace.STAGE_IMAGES``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import cv2
import numpy as np

from .frame import Rect, Rectangles
from .params import Params


class CropError(ValueError):
    """The detector's rectangles cannot give a crop; the message is the frame's reason."""


def check_rectangles(rects: Rectangles, width: int, height: int) -> None:
    """Reject rectangles the pipeline cannot use, with a one-line reason."""
    if rects.upper is None:
        raise CropError("detector gave no rectangles" if rects.lower is None else "no upper (J1772) rectangle")
    for label, r in (("upper", rects.upper), ("lower", rects.lower)):
        if r is None:
            continue
        corners = f"({r.x1},{r.y1})-({r.x2},{r.y2})"
        if not all(np.isfinite((r.x1, r.y1, r.x2, r.y2))):  # a detector's NaN must not reach int()
            raise CropError(f"{label} rectangle has a corner that is not a number {corners}")
        if r.x2 == r.x1 or r.y2 == r.y1:
            raise CropError(f"{label} rectangle is empty {corners}")
        if r.is_inverted:
            raise CropError(f"{label} rectangle is inverted {corners}")
        if r.x2 <= 0 or r.y2 <= 0 or r.x1 >= width or r.y1 >= height:
            raise CropError(f"{label} rectangle {corners} is outside the {width}×{height} image")


def thesis_crop(rects: Rectangles, width: int, height: int) -> Rect:
    """The thesis's crop: with both boxes, the lower box's columns from the top of the upper
    box to the bottom of the lower one; with only the upper box, that box. Clipped to the image."""
    check_rectangles(rects, width, height)
    up, lo = rects.upper, rects.lower
    assert up is not None
    r = up if lo is None else Rect(lo.x1, up.y1, lo.x2, lo.y2)
    crop = Rect(max(0, int(r.x1)), max(0, int(r.y1)), min(width, int(r.x2)), min(height, int(r.y2)))
    if crop.is_inverted or crop.width < 8 or crop.height < 8:
        raise CropError(f"crop ({r.x1},{r.y1})-({r.x2},{r.y2}) is empty or smaller than 8×8 px")
    return crop


def gamma_lut(gamma: float) -> np.ndarray:
    """uint8 lookup table of floor(255 · (v / 255) ** gamma): the thesis's power law, exactly."""
    v = np.arange(256, dtype=np.float64)
    return (((v / 255.0) ** gamma) * 255.0).astype(np.uint8)


def stages(image_bgr: np.ndarray, crop: Rect, p: Params, gray: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """gray → median → equalized → gamma → threshold → canny, on the crop (``gray``: already converted)."""
    out: dict[str, np.ndarray] = {}
    out["gray"] = gray if gray is not None else cv2.cvtColor(image_bgr[crop.y1:crop.y2, crop.x1:crop.x2],
                                                             cv2.COLOR_BGR2GRAY)
    out["median"] = cv2.medianBlur(out["gray"], p.median_ksize)
    out["equalized"] = cv2.equalizeHist(out["median"])
    out["gamma"] = cv2.LUT(out["equalized"], gamma_lut(p.gamma))
    out["threshold"] = cv2.adaptiveThreshold(out["gamma"], 255, cv2.ADAPTIVE_THRESH_MEAN_C,
                                             cv2.THRESH_BINARY_INV, p.block_size, p.thresh_c)
    out["canny"] = cv2.Canny(out["threshold"], p.canny_low, p.canny_high, apertureSize=p.canny_aperture)
    return out


class StageImages(Mapping[str, np.ndarray]):
    """The six stage images of a crop, gray at once, the rest the first time one is read.

    The robust method measures on the gray crop and reaches for the thesis's threshold and
    edges only when its shortcuts fail; a robot that only wants the pose should not pay for
    them (most of it the 7×7 Canny), while the viewer and the tests still
    find every stage, computed by ``stages`` from the same crop, bit for bit the same.
    """

    def __init__(self, image_bgr: np.ndarray, crop: Rect, p: Params) -> None:
        self._source = (image_bgr, crop, p)
        self._images: dict[str, np.ndarray] = {
            "gray": cv2.cvtColor(image_bgr[crop.y1:crop.y2, crop.x1:crop.x2], cv2.COLOR_BGR2GRAY)}

    def _all(self) -> dict[str, np.ndarray]:
        if len(self._images) == 1:
            self._images = stages(*self._source, gray=self._images["gray"])
        return self._images

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "gray":
            return self._images["gray"]
        return self._all()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())


def contours(edges: np.ndarray, crop: Rect) -> list[np.ndarray]:
    """All contours of the edge image, every point kept, in full-image pixels.

    The thesis pastes the edges into a black full-size image first; a one-pixel black
    border around the crop gives the same contours without the full-size copy.
    """
    padded = cv2.copyMakeBorder(edges, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    found, _ = cv2.findContours(padded, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE,
                                offset=(crop.x1 - 1, crop.y1 - 1))
    return [c.reshape(-1, 2) for c in found]
