"""The robot beside a live session: ``live --robot sim|xarm:IP [--hand-eye FILE]``.

After the pipeline and the frame's own logging, each frame's robot sample (read when the
frame arrived, ``sources.robot.RobotTap``), the hand-eye transform and the trace's pose give a
``RobotView`` that ``robot_log`` draws under ``robot/``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ccs_pose.trace import Trace

from ..errors import UserError
from . import robot_log

PATH_KEEP = 600
"""TCP positions kept for the drawn path (20 s at 30 frames/s)."""


def hand_eye_for(path: Path | None, robot: Any) -> tuple[np.ndarray, str, float | None]:
    """(camera → TCP, where it came from, its σ in mm): the file's, else the simulated cell's
    truth, else the thesis's nominal mount."""
    from ccs_pose.dataset import DatasetError
    from ccs_pose.robot import files
    from ccs_pose.robot.cell import NOMINAL_MOUNT
    from ccs_pose.robot.transforms import make

    if path is not None:
        try:
            R, t = files.read_hand_eye(path)
        except DatasetError as e:
            raise UserError(str(e)) from None
        sigma = _sigma(path)
        return make(R, t), "calibrated", sigma
    cell = getattr(robot, "cell", None)
    if cell is not None:
        return cell.hand_eye, "simulated truth", None
    return make(NOMINAL_MOUNT, np.zeros(3)), "nominal (thesis mount, uncalibrated)", None


def _sigma(path: Path) -> float | None:
    import json

    try:
        v = json.loads(Path(path).read_text()).get("sigma_mm")
    except (OSError, ValueError, AttributeError):
        return None
    return float(v) if isinstance(v, (int, float)) else None


class RobotLogger:
    """``record``'s ``on_frame``: the robot view of each frame, logged at that frame's time."""

    def __init__(self, rec: Any, tap: Any, hand_eye_path: Path | None) -> None:
        self.rec = rec
        self.tap = tap
        self.hand_eye, self.source, self.sigma_mm = hand_eye_for(hand_eye_path, tap.robot)
        self.path: list[np.ndarray] = []
        self.last_target_q: np.ndarray | None = None
        cell = getattr(tap.robot, "cell", None)
        robot_log.log_robot_session(rec, None if cell is None else cell.socket_in_base)

    def __call__(self, seq: int, trace: Trace) -> None:
        from ccs_pose.robot.plan import robot_view

        item = self.tap.take(seq)
        if item is None or item[0] is None:
            return
        sample, intrinsics, size = item
        pose = trace.pose if trace.ok else None
        view = robot_view(sample.pose.T, sample.pose.joints_deg, self.hand_eye, self.source, pose,
                          self.sigma_mm, self.last_target_q)
        if view.target_joints_deg is not None:
            self.last_target_q = view.target_joints_deg
        self.path = (self.path + [sample.pose.t_mm])[-PATH_KEEP:]
        robot_log.log_robot(self.rec, view, intrinsics, size, np.array(self.path))
