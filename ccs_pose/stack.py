"""Temporal averaging of the crop while the socket stands still (live).

A dark crop's rims sink into the sensor's noise; N frames of a socket that does not move
average it down by √N, so circles too faint for one frame stand out of the mean of eight.
A robot that holds the camera in front of the socket, or a car parked under a wall box,
gives such frames.

The stack is derived from what the pipeline itself read: after each frame, the ``Stacker``
keeps that frame's gray crop (``Trace.images['gray']``, from pixels a recording holds) while
the circles it found stand where the stack's first frame found them (``still_px``, median
over the circles both found: a slow drift ends the stack too); a frame whose circles moved,
or that found too few, starts it again. Once the socket has stood still over two frames,
the next frame's robust run averages its own crop with the stack (``Scene.gray``), where the
crops overlap (a frame in which the socket starts to move is averaged once: its circles then
end the stack). Only a dim crop (its own contrast under ``darkness.CLEAN_CNR`` noise σ) is
stacked: a clean one gains nothing from it.

A replay runs the same frames through the same loop, so it builds the same stack and gets
the same results. A frame the live log dropped is missing from the replay: live drops the
stack with it, and a replay drops it at the gap, so both run the next frame alone. Only a
clip that starts while a stack was held starts without it (its first frames may differ).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .darkness import CLEAN_CNR, crop_contrast, noise_sigma
from .trace import Trace

MIN_COMMON = 3
"""Circles two frames must both have found to tell whether the socket stood still."""
MIN_STILL = 2
"""Frames the socket must have stood still over before the next is averaged with them: one
frame alone says nothing of whether the socket moves."""


@dataclass(frozen=True)
class Stack:
    """Earlier frames' gray crops of a still socket, each with its crop's top-left corner (full-image px)."""

    crops: tuple[tuple[int, int, np.ndarray], ...]

    def __len__(self) -> int:
        return len(self.crops)

    def average(self, gray: np.ndarray, x0: int, y0: int) -> np.ndarray:
        """The crop ``gray`` (top-left at x0, y0) averaged, pixel by pixel, with every stacked crop
        that covers the pixel (float32; a pixel no earlier crop covers keeps its own value)."""
        total = gray.astype(np.float32)
        count = np.ones(gray.shape[:2], np.float32)
        h, w = gray.shape[:2]
        for cx, cy, g in self.crops:
            # the overlap, in the current crop's coordinates
            u1, v1 = max(0, cx - x0), max(0, cy - y0)
            u2, v2 = min(w, cx - x0 + g.shape[1]), min(h, cy - y0 + g.shape[0])
            if u2 <= u1 or v2 <= v1:
                continue
            total[v1:v2, u1:u2] += g[v1 + y0 - cy:v2 + y0 - cy, u1 + x0 - cx:u2 + x0 - cx]
            count[v1:v2, u1:u2] += 1.0
        return total / count


class Stacker:
    """Keeps the still socket's last crops; ``after`` each frame gives the stack for the next."""

    def __init__(self, frames: int, still_px: float) -> None:
        if frames < 1:
            raise ValueError(f"frames must be >= 1, got {frames}")
        self.still_px = still_px
        self._crops: deque[tuple[int, int, np.ndarray]] = deque(maxlen=max(frames - 1, 0))
        self._centres: dict[int, np.ndarray] = {}
        self._last_seq: int | None = None

    def before(self, seq: int) -> Stack | None:
        """The stack for frame ``seq``: None (and the stack dropped) unless the previous frame
        taken was ``seq - 1``. A replay lacks a frame the live log dropped; live drops the stack
        with it (``dropped``), so both run the next frame alone."""
        if self._last_seq is None or seq != self._last_seq + 1:
            self._reset({})
            return None
        return Stack(tuple(self._crops)) if len(self._crops) >= MIN_STILL else None

    def dropped(self) -> None:
        """The frame just taken did not reach the log: the stack goes with it."""
        self._reset({})
        self._last_seq = None

    def after(self, trace: Trace, seq: int) -> Stack | None:
        """Take frame ``seq`` just run (its crop and the circles it found); the stack for the next
        frame, or None when the socket moved, the frame found too few circles or had no crop."""
        self._last_seq = seq
        centres = {c: np.asarray(trace.fits[i].center, float) for c, i in trace.circles.items()
                   if trace.fits[i].center is not None}
        gray = trace.images.get("gray") if trace.images else None
        if trace.crop is None or gray is None or len(centres) < MIN_COMMON or self._crops.maxlen == 0 \
                or not _dim(gray):
            self._reset(centres)
            return None
        if not self._crops or not self._still(centres):
            self._crops.clear()
            self._centres = centres  # the stack's first frame: where the socket stands
        self._crops.append((int(trace.crop.x1), int(trace.crop.y1), np.array(gray, copy=True)))
        return Stack(tuple(self._crops))

    def _still(self, centres: dict[int, np.ndarray]) -> bool:
        common = [c for c in centres if c in self._centres]
        if len(common) < MIN_COMMON:
            return False
        moved = [float(np.hypot(*(centres[c] - self._centres[c]))) for c in common]
        return float(np.median(moved)) <= self.still_px

    def _reset(self, centres: dict[int, np.ndarray]) -> None:
        self._crops.clear()
        self._centres = centres


def _dim(gray: np.ndarray) -> bool:
    """Whether the frame's own crop is dim enough to gain from averaging (``darkness.CLEAN_CNR``:
    a clean crop is measured alone, at no cost)."""
    cnr = crop_contrast(gray) / max(noise_sigma(gray), 0.05)
    return cnr < CLEAN_CNR


def make_stacker(params) -> Stacker | None:  # noqa: ANN001 - Params, imported lazily by its callers
    """The live stacker when the parameters ask for one (robust method, ``stack_frames`` > 1), else None."""
    if params.method != "robust" or params.stack_frames <= 1:
        return None
    return Stacker(params.stack_frames, params.stack_still_px)
