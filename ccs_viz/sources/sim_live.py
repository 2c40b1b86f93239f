"""The simulator's scenes (``ccs_pose.sim``) as a live source — the default of ``ccs-viz live``.

Frames carry the simulator's own rectangles (what a perfect detector would return, or
the failure the scene simulates) and ground truth; the viewer can show both.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from ccs_pose.frame import Frame
from ccs_pose.source_protocol import SourceError

from .base import BaseSource, OnError


class SimLiveSource(BaseSource):
    """``ccs_pose.sim.SimSource`` with the shared source surface (frame limit, errors, end reason).

    It renders in a child process by default (``render_process``): on two cores that took
    the live loop from about 21 to 27–31 frames/s on a quiet machine (``ccs-viz bench live``).
    """

    def __init__(self, trajectory: str | None = None, *, frames: int | None = None, seed: int = 0,
                 config: Any = None, realtime: bool = False, fps: float = 30.0,
                 on_error: OnError | None = None, render_process: bool = True) -> None:
        try:
            from ccs_pose.sim import SceneConfig, SimSource
        except ImportError as e:
            raise SourceError(f"the simulator is not available ({e})") from None
        trajectory = trajectory or "approach"
        super().__init__(f"sim:{trajectory}", frames=frames, on_error=on_error)
        try:
            self._sim = SimSource(trajectory=trajectory, frames=frames, seed=seed,
                                  config=config if config is not None else SceneConfig(), realtime=realtime, fps=fps,
                                  render_process=render_process)
        except ValueError as e:
            raise SourceError(f"sim: {str(e).splitlines()[0]}") from None
        self.name = getattr(self._sim, "name", self.name)

    def _frames(self) -> Iterator[Frame]:
        from ccs_pose.sim.process import RenderProcessError

        try:
            yield from self._sim
        except RenderProcessError as e:  # like a camera that stops: the session ends, file complete
            self.end_reason = str(e)
            return
        self.end_reason = "end of trajectory"  # only "protocol" ends by itself

    def _release(self) -> None:
        self._sim.close()
