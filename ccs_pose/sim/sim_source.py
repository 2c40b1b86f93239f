"""The simulator as a frame source (``ccs_pose.source_protocol.Source``): the camera every user has."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import closing
from itertools import count

import numpy as np

from ..frame import Frame
from .car import N_CARS
from .config import SceneConfig
from .process import frames_in_process
from .render import Buffers, render
from .trajectory import SocketToCamera, approach, random_poses, thesis_protocol

TRAJECTORIES = ("approach", "random", "protocol")


class SimSource:
    """Rendered frames along a trajectory; deterministic by ``seed``.

    trajectory: "approach" (a robot closing in, again and again from new starts, one
    lighting condition and one car per approach), "random" (independent poses within the config's
    ranges) or "protocol" (the thesis's 36 evaluation poses).
    frames: how many frames; None means endless for "approach" and "random", and once
    through for "protocol".
    Frame i is named ``{i:06d}``, has ``index`` i and ``timestamp_s`` = i / fps; with
    ``realtime`` the iterator also waits so that frames come at ``fps``.
    render_process: render in a child process, a few frames ahead (``sim.process``); the
    same bytes, and the calling thread is free for the pipeline and the logging.
    """

    def __init__(self, trajectory: str = "approach", frames: int | None = None, seed: int = 0,
                 config: SceneConfig | None = None, realtime: bool = False, fps: float = 30.0,
                 approach_frames: int = 150, render_process: bool = False) -> None:
        if trajectory not in TRAJECTORIES:
            raise ValueError(f"unknown trajectory {trajectory!r}; known: {', '.join(TRAJECTORIES)}")
        if frames is not None and (not isinstance(frames, (int, np.integer)) or frames < 0):
            raise ValueError(f"frames must be None or a non-negative integer, got {frames!r}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        if approach_frames < 2:
            raise ValueError(f"approach_frames must be >= 2, got {approach_frames}")
        self.name = f"sim:{trajectory}"
        self.trajectory = trajectory
        self.frames = None if frames is None else int(frames)
        self.seed = int(seed)
        self.config = config or SceneConfig()
        self.realtime = realtime
        self.fps = float(fps)
        self.approach_frames = int(approach_frames)
        self.render_process = bool(render_process)
        self._closed = False

    def __iter__(self) -> Iterator[Frame]:
        t0 = time.monotonic()
        with closing(self._rendered()) as frames:  # closing stops a render process at once
            for i, frame in enumerate(frames):
                if self._closed:
                    return
                if self.realtime:
                    wait = t0 + i / self.fps - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                yield frame

    def _limit(self) -> int | None:
        """How many frames the sequence has (None: endless)."""
        if self.frames is None and self.trajectory == "protocol":
            return len(thesis_protocol())
        return self.frames

    def _rendered(self) -> Iterator[Frame]:
        """Frames as fast as they render, here or in the render process."""
        if self.render_process:
            spec = {"trajectory": self.trajectory, "frames": self._limit(), "seed": self.seed, "config": self.config,
                    "fps": self.fps, "approach_frames": self.approach_frames}
            yield from frames_in_process(spec, self.config.width, self.config.height)
            return
        yield from self.frames_into(None)

    def frames_into(self, buffers: Callable[[], Buffers] | None) -> Iterator[Frame]:
        """The frames, rendered here; each into the arrays ``buffers()`` returns just before it
        is rendered (``render``'s ``out``: the render process's shared memory), if given.

        No pacing (``realtime``) and no ``close``: this is the bare sequence ``iter`` paces.
        """
        limit = self._limit()
        for i, (pose, condition, car) in enumerate(self._poses()):
            if limit is not None and i >= limit:
                return
            R, t = pose
            yield render(R, t, condition, [self.seed, i], self.config, name=f"{i:06d}", index=i,
                         timestamp_s=i / self.fps, car=car, out=None if buffers is None else buffers())

    def _poses(self) -> Iterator[tuple[SocketToCamera, str, int | None]]:
        """Endless (pose, condition, car) for the trajectory; car None: the frame's seed picks it.

        An approach keeps one car, as a robot closing in on one car does (and a new car body
        costs the renderer its reflection texture once).
        """
        cfg = self.config
        conds = cfg.conditions
        rng = np.random.default_rng([self.seed, 0x7A1])
        kw = {"intrinsics": cfg.intrinsics, "width": cfg.width, "height": cfg.height}
        if self.trajectory == "random":
            for i in count():
                yield random_poses(1, rng, cfg.distance_mm, cfg.max_angle_deg, **kw)[0], conds[i % len(conds)], None
        elif self.trajectory == "protocol":
            poses = thesis_protocol()
            for i in count():
                yield poses[i % len(poses)], conds[(i // len(poses)) % len(conds)], None
        else:
            from ..robot.cell import Cell

            cell = Cell.for_seed(self.seed)  # flown by the xArm 5 (ccs_viz.sources.robot replays its joints)
            for cycle in count():
                cond = conds[cycle % len(conds)]
                car = cfg.car
                if car is None:
                    car = int(np.random.default_rng([self.seed, cycle, 0xCA7]).integers(N_CARS))
                for pose in approach(self.approach_frames, rng, max_angle_deg=min(12.0, cfg.max_angle_deg), cell=cell,
                                     **kw):
                    yield pose, cond, car

    def close(self) -> None:
        """Stop iteration after the current frame (idempotent)."""
        self._closed = True

    def __enter__(self) -> SimSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
