"""Simulated frames rendered before a benchmark starts, played as a live source.

``--preloaded`` benchmarks time the live loop (pipeline, logging, writing) without the
simulator's own cost: a few distinct frames are rendered first and then played again and
again, renumbered, optionally paced like a camera.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator

from ccs_pose.frame import Frame


def render(distinct: int, seed: int) -> list[Frame]:
    """``distinct`` frames of the simulator's default approach at its default 1280×720."""
    from ccs_pose.sim import SimSource

    return list(SimSource("approach", frames=distinct, seed=seed))


class PreloadedSource:
    """``frames`` frames cycling through ``pool``, each named and numbered as a new frame.

    rate: frames per second to deliver at (a camera's pace; the source waits), or 0 for as
    fast as the loop takes them. Timestamps are left to the session's clock.
    """

    def __init__(self, pool: list[Frame], frames: int, rate: float = 0.0) -> None:
        if not pool:
            raise ValueError("no frames to play")
        self.pool, self.frames, self.rate = pool, frames, rate
        self.name = f"preloaded:{len(pool)}"
        self.realtime = rate > 0
        """Paced like a camera: the live loop drops frames from the log rather than wait."""
        self.errors: list = []

    def __iter__(self) -> Iterator[Frame]:
        t0 = time.monotonic()
        for i in range(self.frames):
            if self.rate > 0:
                wait = t0 + i / self.rate - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            yield renamed(self.pool[i % len(self.pool)], i)

    def close(self) -> None:
        pass


def renamed(frame: Frame, i: int) -> Frame:
    """``frame`` as the ``i``-th new frame: a copy with its name, index and no timestamp, not
    ``dataclasses.replace``, whose validation would quantise the whole depth map again (it is in
    its steps already: the source did that once, when the frame was rendered, before timing)."""
    out = copy.copy(frame)
    for k, v in (("name", f"{i:06d}"), ("index", i), ("timestamp_s", None)):
        object.__setattr__(out, k, v)
    return out
