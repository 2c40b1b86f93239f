"""The robot files of a dataset: what the robot reported beside each frame, and the true
hand-eye transform of a simulated one.

DATASET/
  NAME_robot.json       {"R": 3×3, "t_mm": [3], "joints_deg": [5]}: TCP → base (X_base = R X_tcp + t)
  gt/hand_eye.json      {"R": 3×3, "t_mm": [3]}: camera → TCP (X_tcp = R X_cam + t), simulated data only

Reading is strict (a rotation must be one to 1e-4, every number finite, no missing key) and
every failure is a one-line ``DatasetError``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..dataset import DatasetError
from .transforms import make

ROBOT_SUFFIX = "_robot.json"
HAND_EYE_TRUTH = Path("gt") / "hand_eye.json"
ORTHO_TOL = 1e-4


@dataclass(frozen=True)
class RobotPose:
    """What the robot reports for one frame: TCP → base and its joint angles."""

    R: np.ndarray
    t_mm: np.ndarray
    joints_deg: np.ndarray | None = None

    @property
    def T(self) -> np.ndarray:
        return make(self.R, self.t_mm)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"R": self.R.tolist(), "t_mm": self.t_mm.tolist()}
        if self.joints_deg is not None:
            d["joints_deg"] = self.joints_deg.tolist()
        return d


def parse_transform(d: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(R, t_mm) from ``{"R": 3×3, "t_mm": [3]}``; ValueError with a short reason."""
    if not isinstance(d, dict):
        raise ValueError(f"{what} must be a JSON object with R and t_mm")  # noqa: TRY004 - a parse error, one line
    missing = [k for k in ("R", "t_mm") if k not in d]
    if missing:
        raise ValueError(f"{what} lacks {', '.join(missing)}")
    R = _numbers(d["R"], (3, 3), "R")
    t = _numbers(d["t_mm"], (3,), "t_mm")
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > ORTHO_TOL or np.linalg.det(R) < 0:
        raise ValueError(f"R is not a rotation (RᵀR off the identity by {err:.2g}, det {np.linalg.det(R):.3g})")
    return R, t


def _numbers(v: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        a = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, shape {shape}") from None
    if a.shape != shape or a.dtype == object:
        raise ValueError(f"{name} must have shape {list(shape)}, got {list(a.shape)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds a value that is not finite")
    return a


def _load(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path}: not readable JSON ({str(e).splitlines()[0]})") from None


def robot_path(folder: Path, name: str) -> Path:
    return Path(folder) / f"{name}{ROBOT_SUFFIX}"


def read_robot(folder: Path, name: str) -> RobotPose | None:
    """The frame's robot pose, or None when the dataset has no ``NAME_robot.json`` for it."""
    path = robot_path(folder, name)
    if not path.is_file():
        return None
    d = _load(path)
    try:
        R, t = parse_transform(d, "the robot pose")
        joints = None
        if "joints_deg" in d:
            from .xarm5 import N_JOINTS

            joints = _numbers(d["joints_deg"], (N_JOINTS,), "joints_deg")
    except ValueError as e:
        raise DatasetError(f"{path}: {e}") from None
    return RobotPose(R, t, joints)


def write_robot(folder: Path, name: str, pose: RobotPose) -> None:
    robot_path(folder, name).write_text(json.dumps(pose.to_dict()) + "\n")


def read_hand_eye(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Camera → TCP (R, t_mm) from a hand-eye file (``gt/hand_eye.json`` or ``handeye --json``'s)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: hand-eye file missing")
    try:
        return parse_transform(_load(path), "the hand-eye transform")
    except ValueError as e:
        raise DatasetError(f"{path}: {e}") from None


def write_hand_eye(path: Path, R: np.ndarray, t_mm: np.ndarray, **extra: Any) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"R": np.asarray(R).tolist(), "t_mm": np.asarray(t_mm).tolist(), **extra}) + "\n")


def write_sample(folder: Path, name: str, approach: Any, k: int) -> None:
    """Frame ``name``'s ``NAME_robot.json``: sample ``k`` of a simulated robot approach
    (``ccs_pose.sim.trajectory.RobotApproach``)."""
    T = approach.tcp[k]
    write_robot(folder, name, RobotPose(T[:3, :3], T[:3, 3], approach.joints_deg[k]))


def write_truth(folder: Path, cell: Any) -> None:
    """``gt/hand_eye.json`` of a simulated cell: the camera → TCP transform, and beside it the
    socket → base transform the robot's frames put the socket at."""
    he, sb = cell.hand_eye, cell.socket_in_base
    write_hand_eye(Path(folder) / HAND_EYE_TRUTH, he[:3, :3], he[:3, 3],
                   socket_in_base={"R": sb[:3, :3].tolist(), "t_mm": sb[:3, 3].tolist()})
