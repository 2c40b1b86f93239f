"""Writing simulated datasets in the thesis's folder format, ground truth included."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..dataset import write_calibration, write_frame
from ..robot import files as robot_files
from ..robot.cell import Cell
from .config import SceneConfig
from .lens import require_av
from .render import render
from .trajectory import random_poses, robot_approach, still_holds, thesis_protocol
from .variants import draw_variant

DATASET_TRAJECTORIES = ("random", "protocol", "approach", "still")
STILL_HOLD = 30
"""Frames a ``still`` trajectory holds each pose for."""


def scene_index(i: int, trajectory: str) -> int:
    """The index that picks frame i's lighting and family (``_frame``): i itself, or for a
    ``still`` trajectory its hold's, so a hold is one scene."""
    return i // STILL_HOLD if trajectory == "still" else i


def simulate_dataset(out_dir: Path | str, frames: int = 240, seed: int = 0, conditions: Sequence[str] | None = None,
                     distance_mm: Sequence[float] | None = None, max_angle_deg: float | None = None,
                     config: SceneConfig | None = None, trajectory: str = "random", depth_format: str = "npy",
                     progress: Callable[[int, int], None] | None = None, families: Sequence[str] | None = None,
                     boxes_always: bool = False) -> list[str]:
    """Render ``frames`` frames into ``out_dir`` (the layout of docs/data-format.md, ``gt/NAME.json`` included).

    Frame i uses the condition ``conditions[i % len(conditions)]`` and the seed
    ``[seed, i]``, so any frame can be re-rendered alone (a ``still`` trajectory: see below). Poses: ``random`` within
    the distance and angle ranges, ``protocol`` the thesis's 36 poses (cycled), or
    ``approach`` robot approaches of 60 frames, ``still`` holds of ``STILL_HOLD`` frames at one
    pose. ``families``: variation families (``variants.FAMILIES``), frame i of the
    ``(i // len(conditions)) mod len(families)``-th, so every family sees every condition; each
    frame's draw is seeded by ``[seed, i, 0xFA]``. A ``still`` hold is one scene: its lighting,
    family and draw are those of its hold's index in place of i (each frame keeps its own noise).
    ``boxes_always``: detector boxes on every frame. Returns the frame names.
    """
    if frames < 0:
        raise ValueError(f"frames must be >= 0, got {frames}")
    if depth_format not in ("npy", "txt", "png"):
        raise ValueError(f"depth format must be npy, txt or png, got {depth_format!r}")
    if trajectory not in DATASET_TRAJECTORIES:
        raise ValueError(f"unknown trajectory {trajectory!r}; known: {', '.join(DATASET_TRAJECTORIES)}")
    cfg = config or SceneConfig()
    changes: dict = {}
    if conditions is not None:
        changes["conditions"] = tuple(conditions)
    if distance_mm is not None:
        changes["distance_mm"] = tuple(float(v) for v in distance_mm)
    if max_angle_deg is not None:
        changes["max_angle_deg"] = float(max_angle_deg)
    cfg = dataclasses.replace(cfg, **changes) if changes else cfg
    fams = tuple(families) if families else None
    if fams or boxes_always:
        for f in fams or ("default",):
            draw_variant(f, np.random.default_rng(0))  # an unknown name fails before any frame is written
        if any("video" in f.split("+") for f in fams or ()):
            require_av()
    poses, robot = _poses(trajectory, frames, seed, cfg)
    out = Path(out_dir)
    write_calibration(out, cfg.intrinsics)
    if robot is not None:  # the robot's files (ccs_pose.robot.files): the true hand-eye first
        robot_files.write_truth(out, robot[0][0].cell)
    width = max(4, len(str(max(frames - 1, 0))))
    names = []
    for i, pose in enumerate(poses):
        name = f"{i:0{width}d}"
        write_frame(out, _frame(i, pose, seed, cfg, fams, boxes_always, name, scene_index(i, trajectory)),
                    depth_format, cfg.intrinsics)
        if robot is not None:
            robot_files.write_sample(out, name, *robot[i])
        names.append(name)
        if progress is not None:
            progress(i + 1, frames)
    return names


def frames_alone(frames: int, seed: int, picks: Sequence[int], families: Sequence[str] | None = None,
                 config: SceneConfig | None = None, boxes_always: bool = True):
    """Frames ``picks`` of ``simulate_dataset(..., frames, seed, config=config, families=families,
    boxes_always=boxes_always)`` (random poses), each rendered alone: the same frames, truths and
    bytes, without writing or rendering the others (a test's picked frames of a set)."""
    cfg = config or SceneConfig()
    fams = tuple(families) if families else None
    poses, _ = _poses("random", frames, seed, cfg)
    width = max(4, len(str(max(frames - 1, 0))))
    for i in picks:
        yield _frame(i, poses[i], seed, cfg, fams, boxes_always, f"{i:0{width}d}")


def _frame(i: int, pose: tuple, seed: int, cfg: SceneConfig, fams: tuple[str, ...] | None, boxes_always: bool,
           name: str, scene: int | None = None):
    """Frame ``i`` of a dataset at ``pose``: its condition, its family's variant, its seeds.

    scene: the index that picks the lighting, the family and the variant's draw (default ``i``; a
    still hold's index, so the inlet, its make and its light stay while the socket stands still: a
    hold whose chamfer or lamp changed every frame would be no still scene to average)."""
    R, t = pose
    k = i if scene is None else scene
    variant = None
    if fams or boxes_always:
        fam = fams[(k // len(cfg.conditions)) % len(fams)] if fams else "default"
        variant = draw_variant(fam, np.random.default_rng([seed, k, 0xFA]), boxes_always)
    return render(R, t, cfg.conditions[k % len(cfg.conditions)], [seed, i], cfg, name=name, index=i, variant=variant)


def _poses(trajectory: str, n: int, seed: int, cfg: SceneConfig) -> tuple[list, list | None]:
    """The camera poses and, for ``approach`` (flown by the xArm 5 of the seed's cell), each
    frame's (approach, index in it)."""
    rng = np.random.default_rng([seed, 0x7A1])
    kw = dict(intrinsics=cfg.intrinsics, width=cfg.width, height=cfg.height)
    if trajectory == "random":
        return random_poses(n, rng, cfg.distance_mm, cfg.max_angle_deg, **kw), None
    if trajectory == "still":
        return still_holds(n, rng, STILL_HOLD, distance_mm=cfg.distance_mm, max_angle_deg=cfg.max_angle_deg, **kw), None
    if trajectory == "protocol":
        base = thesis_protocol()
        return [base[i % len(base)] for i in range(n)], None
    poses: list = []
    robot: list = []
    cell = Cell.for_seed(seed)
    while len(poses) < n:
        flown = robot_approach(60, rng, cell=cell, max_angle_deg=min(12.0, cfg.max_angle_deg), **kw)
        poses += flown.poses
        robot += [(flown, k) for k in range(len(flown.poses))]
    return poses[:n], robot[:n]
