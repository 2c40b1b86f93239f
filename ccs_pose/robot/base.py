"""The socket in the robot's base frame: what ``run`` and ``live`` add to a result as ``base``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .transforms import make


def socket_to_base(tcp: np.ndarray, hand_eye: np.ndarray, R_cam: np.ndarray, t_cam: np.ndarray) -> np.ndarray:
    """Socket → base (4×4 mm) = (TCP → base) · (camera → TCP) · (socket → camera)."""
    return tcp @ hand_eye @ make(R_cam, t_cam)


def position_sigma_mm(tcp: np.ndarray, hand_eye: np.ndarray, covariance: np.ndarray | None,
                      hand_eye_sigma_mm: float | None) -> np.ndarray | None:
    """Per-axis σ (base frame, mm) of the socket's position: the pose's own translation
    covariance turned into the base frame, plus the calibration's σ on every axis."""
    if covariance is None and hand_eye_sigma_mm is None:
        return None
    cov = np.zeros((3, 3))
    if covariance is not None:
        Rb = tcp[:3, :3] @ hand_eye[:3, :3]
        cov += Rb @ np.asarray(covariance)[3:, 3:] @ Rb.T
    if hand_eye_sigma_mm is not None and np.isfinite(hand_eye_sigma_mm):
        cov += np.eye(3) * (hand_eye_sigma_mm ** 2 / 3.0)  # the norm of three equal σ's
    return np.sqrt(np.clip(np.diag(cov), 0.0, None))


def base_entry(result: Mapping[str, Any], tcp: np.ndarray | None, hand_eye: np.ndarray) -> dict[str, Any] | None:
    """``base`` of a result line: the socket → base transform (``R``, ``t_mm``), or None when
    the frame has no trusted pose or no robot pose."""
    pose = result.get("pose")
    if result.get("status") != "ok" or pose is None or tcp is None:
        return None
    T = socket_to_base(tcp, hand_eye, np.asarray(pose["R"]), np.asarray(pose["t_mm"]))
    return {"R": T[:3, :3].tolist(), "t_mm": T[:3, 3].tolist()}
