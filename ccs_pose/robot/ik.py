"""Inverse kinematics of the xArm 5, and the rotation a 5-DoF arm cannot take.

The xArm 5 is planar: joints 2–4 turn about parallel axes normal to the vertical plane that
joint 1 turns, and the TCP lies in that plane. So the flange axis (TCP z, which joint 5 turns
about) must lie in the plane through the base's z axis and the TCP: a tool pose whose flange
axis leaks out of that plane by an angle β cannot be reached, whatever the joints. With the
tool looking along TCP x and the flange pointing down (the thesis's mounting, Listing A.5:
x_rob = t_z), β is the tool's roll about its own axis: the degree of freedom the thesis's
Hypothesis 2 aligns away.

The solver puts the TCP exactly where asked (task priority: position first) and turns the
tool as close to the asked rotation as the remaining two degrees of freedom allow; it reports
what is left over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import xarm5
from .transforms import angle_deg, log_rotation

READY_DEG = (0.0, -45.0, -45.0, 0.0, 0.0)
"""A posture well inside the limits, the tool level in front of the robot: the first guess."""


@dataclass(frozen=True)
class IKResult:
    joints_deg: np.ndarray
    tcp: np.ndarray
    """TCP → base that the joints give (forward kinematics), 4×4 mm."""
    position_error_mm: float
    rotation_residual_deg: float
    """The angle between the asked rotation and the reached one."""
    within_limits: bool

    @property
    def reached(self) -> bool:
        return self.within_limits and self.position_error_mm < 0.01


def unreachable_deg(tcp: np.ndarray) -> float:
    """How far the flange axis of the TCP pose ``tcp`` (4×4, TCP → base) leaks out of the arm's
    plane, degrees: the smallest rotation no joint angles can take (0 for a reachable pose)."""
    p, z = tcp[:3, 3], tcp[:3, 2]
    r = math.hypot(p[0], p[1])
    if r < 1e-6:  # the TCP on the base axis: every vertical plane is the arm's
        return 0.0
    n = np.array([-p[1] / r, p[0] / r, 0.0])
    return math.degrees(math.asin(min(1.0, abs(float(z @ n)))))


def jacobian(joints_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position rows (3, 5) in mm/rad, rotation rows (3, 5)) of the TCP, in the base frame."""
    f = xarm5.frames(joints_deg)
    p = f[-1][:3, 3]
    Jp = np.zeros((3, xarm5.N_JOINTS))
    Jr = np.zeros((3, xarm5.N_JOINTS))
    for i, T in enumerate(f):  # modified DH: frame i's z is joint i's axis
        z, o = T[:3, 2], T[:3, 3]
        Jp[:, i] = np.cross(z, p - o)
        Jr[:, i] = z
    return Jp, Jr


def solve(target: np.ndarray, seed_deg: np.ndarray | None = None, iterations: int = 100) -> IKResult:
    """Joints that put the TCP at ``target`` (4×4, TCP → base), the rotation as near as it goes.

    Damped task-priority Newton steps: the position error is removed in the full joint space,
    the rotation error only in the null space of the position task. Joints are clamped to
    the limits after every step.
    """
    q = np.array(READY_DEG if seed_deg is None else seed_deg, dtype=np.float64)
    R_t, p_t = target[:3, :3], target[:3, 3]
    lam = 1e-3
    for _ in range(iterations):
        T = xarm5.fk(q)
        e_p = p_t - T[:3, 3]
        e_r = log_rotation(R_t @ T[:3, :3].T)
        Jp, Jr = jacobian(q)
        Jp_pinv = Jp.T @ np.linalg.inv(Jp @ Jp.T + lam * np.eye(3))
        N = np.eye(xarm5.N_JOINTS) - Jp_pinv @ Jp
        dq1 = Jp_pinv @ e_p
        JrN = Jr @ N
        dq2 = N @ np.linalg.lstsq(JrN, e_r - Jr @ dq1, rcond=1e-6)[0]
        dq = dq1 + dq2
        step = float(np.max(np.abs(dq)))
        if step > 0.2:  # radians: keep the linearisation honest far from the solution
            dq *= 0.2 / step
        q = np.clip(q + np.degrees(dq), xarm5.LOWER_DEG, xarm5.UPPER_DEG)
        if step < 1e-10:
            break
    T = xarm5.fk(q)
    return IKResult(joints_deg=q, tcp=T, position_error_mm=float(np.linalg.norm(p_t - T[:3, 3])),
                    rotation_residual_deg=angle_deg(R_t @ T[:3, :3].T), within_limits=xarm5.within_limits(q))


def solve_best(target: np.ndarray, seed_deg: np.ndarray | None = None) -> IKResult:
    """``solve`` from the given seed (kept when it reaches the position: the answer stays on the
    same branch from frame to frame) or else from a few standard postures, the best of them
    (reached first, then the smallest position error and residual)."""
    if seed_deg is not None:  # a warm start (the previous frame's answer) that reaches is kept
        r = solve(target, np.asarray(seed_deg, dtype=np.float64))
        if r.reached:
            return r
    seeds = [] if seed_deg is None else [np.asarray(seed_deg, dtype=np.float64)]
    az = math.degrees(math.atan2(target[1, 3], target[0, 3]))
    seeds += [np.array([az, s2, s3, s4, 0.0]) for s2, s3, s4 in ((-45, -45, 0), (0, -90, 0), (-30, -120, 60))]
    best = None
    for s in seeds:
        r = solve(target, s)
        key = (not r.reached, round(r.position_error_mm, 3), r.rotation_residual_deg)
        if best is None or key < best[0]:
            best = (key, r)
    return best[1]
