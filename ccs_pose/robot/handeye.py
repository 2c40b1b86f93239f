"""Hand-eye calibration: the camera → TCP transform from socket poses and robot poses.

The socket stands still in the base frame while the arm moves, so for every frame i
  socket → base = (TCP → base)_i · X · (socket → camera)_i
with X the camera → TCP transform (OpenCV's AX = XB, ``cv2.calibrateHandEye``). Each of
OpenCV's five methods is run; a sixth, ``REFINED``, starts from the best of them and
minimises the difference between each frame's measured socket pose and the one a fixed socket
predicts, weighted by how well the pipeline measures each component. Every method is scored
by that weighted residual (``fit_error``; no ground truth is used), the best is chosen, and its
uncertainty comes from a bootstrap over the frames. The residuals reported beside it say how
still the socket stands in the base frame under each method's transform.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..optional import OPENCV_SILENT, opencv_log_level
from .transforms import angle_deg, exp_rotation, inv, make, orthonormal

OPENCV_METHODS = {"TSAI": cv2.CALIB_HAND_EYE_TSAI, "PARK": cv2.CALIB_HAND_EYE_PARK,
                  "HORAUD": cv2.CALIB_HAND_EYE_HORAUD, "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
                  "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS}
REFINED = "REFINED"
SIGMA_CAM_MM = (0.2, 0.2, 1.0)
"""The pipeline's typical position error in the camera frame (x, y across, z along the optical
axis), mm: what ``REFINED`` weighs each frame's residual by (simulated approaches: about 0.1,
0.1 and 0.8 mm standard deviation)."""
SIGMA_ROT_DEG = 0.5
"""The pipeline's typical rotation error, degrees (simulated approaches: median 0.26°, p90 0.84°)."""
MIN_FRAMES = 3


class HandEyeError(ValueError):
    """Too few or too similar frames to calibrate; the message is one line."""


@dataclass(frozen=True)
class Sample:
    name: str
    tcp: np.ndarray
    """TCP → base, 4×4 mm (the robot's report)."""
    cam: np.ndarray
    """Socket → camera, 4×4 mm (the pipeline's trusted pose)."""


@dataclass
class MethodResult:
    method: str
    X: np.ndarray
    """Camera → TCP, 4×4 mm."""
    residual_mm: float
    """RMS distance of the per-frame socket positions in the base frame from their mean."""
    residual_deg: float
    """RMS angle of the per-frame socket rotations in the base frame from their mean."""
    socket_in_base: np.ndarray
    fit: float = float("nan")
    """``fit_error``: what the methods are ranked by."""
    error_mm: float | None = None
    error_deg: float | None = None
    """Against a known truth (simulated data), when given."""

    def to_json(self) -> dict:
        d = {"method": self.method, "R": self.X[:3, :3].tolist(), "t_mm": self.X[:3, 3].tolist(),
             "residual_mm": self.residual_mm, "residual_deg": self.residual_deg, "fit": self.fit}
        if self.error_mm is not None:
            d.update(error_mm=self.error_mm, error_deg=self.error_deg)
        return d


@dataclass
class Calibration:
    chosen: MethodResult
    methods: list[MethodResult]
    frames: list[str]
    sigma_mm: float | None = None
    """Bootstrap standard deviation of the translation (the norm of the per-axis σ's)."""
    sigma_deg: float | None = None
    """Bootstrap RMS angle of the rotation from the estimate."""
    per_frame: list[dict] = field(default_factory=list)


def _opencv(samples: list[Sample], flag: int) -> np.ndarray:
    """One OpenCV method; its own complaints (Tsai's "not enough informative motions") stay off
    the terminal: the comparison table shows how far each method is off."""
    with opencv_log_level(OPENCV_SILENT):
        R, t = cv2.calibrateHandEye([s.tcp[:3, :3] for s in samples], [s.tcp[:3, 3] for s in samples],
                                    [s.cam[:3, :3] for s in samples], [s.cam[:3, 3] for s in samples], method=flag)
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise HandEyeError("the hand-eye problem is degenerate (the robot's rotations are too alike)")
    return make(orthonormal(R), t.ravel())


def sockets_in_base(samples: list[Sample], X: np.ndarray) -> np.ndarray:
    """(n, 4, 4) socket → base of every frame under the hand-eye transform X."""
    return np.array([s.tcp @ X @ s.cam for s in samples])


def mean_transform(Ts: np.ndarray) -> np.ndarray:
    """The chordal mean rotation and the mean translation of (n, 4, 4) transforms."""
    return make(orthonormal(Ts[:, :3, :3].sum(axis=0)), Ts[:, :3, 3].mean(axis=0))


def spread(Ts: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(mean, RMS position deviation mm, RMS rotation deviation deg) of (n, 4, 4) transforms."""
    M = mean_transform(Ts)
    d_mm = np.linalg.norm(Ts[:, :3, 3] - M[:3, 3], axis=1)
    d_deg = np.array([angle_deg(M[:3, :3].T @ T[:3, :3]) for T in Ts])
    return M, float(np.sqrt(np.mean(d_mm ** 2))), float(np.sqrt(np.mean(d_deg ** 2)))


def _evaluate(method: str, samples: list[Sample], X: np.ndarray) -> MethodResult:
    M, r_mm, r_deg = spread(sockets_in_base(samples, X))
    return MethodResult(method, X, r_mm, r_deg, M, fit_error(samples, X))


def _measurement_residual(samples: list[Sample]):
    """``residual(X, Y)``: every frame's measured socket pose in the camera against the one a
    socket fixed at Y predicts through the robot's pose and X, each component in units of the
    pipeline's typical error there (``SIGMA_CAM_MM``, ``SIGMA_ROT_DEG``)."""
    A_inv = np.array([inv(s.tcp) for s in samples])
    R_meas = np.array([s.cam[:3, :3] for s in samples])
    t_meas = np.array([s.cam[:3, 3] for s in samples])
    w_t = 1.0 / np.asarray(SIGMA_CAM_MM)
    w_r = math.degrees(1.0) / SIGMA_ROT_DEG

    def residual(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        P = inv(X) @ A_inv @ Y  # (n, 4, 4): the socket → camera poses the model predicts
        d_t = w_t * (t_meas - P[:, :3, 3])
        d_r = w_r * _log_many(np.transpose(P[:, :3, :3], (0, 2, 1)) @ R_meas)
        return np.concatenate([d_t, d_r], axis=1).ravel()

    return residual


def fit_error(samples: list[Sample], X: np.ndarray) -> float:
    """RMS of the weighted measurement residual under X (the socket at its mean base pose):
    the one score every method is ranked by; 1 means errors the size the pipeline makes."""
    Y = mean_transform(sockets_in_base(samples, X))
    return float(np.sqrt(np.mean(_measurement_residual(samples)(X, Y) ** 2)))


def refine(samples: list[Sample], X0: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Gauss–Newton over X and the socket's base pose Y: each frame's socket pose in the camera
    as measured against the one Y predicts through the robot's pose and X, every component in
    units of the pipeline's typical error there (``SIGMA_CAM_MM``, ``SIGMA_ROT_DEG``): a
    position along the optical axis counts less than one across it, a rotation less than both."""
    Y0 = mean_transform(sockets_in_base(samples, X0))
    x = np.zeros(12)
    measured = _measurement_residual(samples)

    def unpack(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = make(exp_rotation(v[:3]) @ X0[:3, :3], X0[:3, 3] + v[3:6])
        Y = make(exp_rotation(v[6:9]) @ Y0[:3, :3], Y0[:3, 3] + v[9:12])
        return X, Y

    def residual(v: np.ndarray) -> np.ndarray:
        return measured(*unpack(v))

    r = residual(x)
    for _ in range(iterations):
        J = np.empty((r.size, 12))
        for k in range(12):
            h = 1e-7 if k % 6 < 3 else 1e-5
            dx = np.zeros(12)
            dx[k] = h
            J[:, k] = (residual(x + dx) - r) / h
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        x_new = x + step
        r_new = residual(x_new)
        if r_new @ r_new > r @ r:
            break
        x, r = x_new, r_new
        if np.max(np.abs(step)) < 1e-9:
            break
    return unpack(x)[0]


def _log_many(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of (n, 3, 3) rotations that are far from π (residuals)."""
    c = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    a = np.arccos(c)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    k = np.where(a < 1e-7, 0.5, a / (2.0 * np.sin(np.maximum(a, 1e-12))))
    return w * k[:, None]


def calibrate(samples: list[Sample], truth: np.ndarray | None = None, bootstrap: int = 50,
              seed: int = 0) -> Calibration:
    """Every method, the chosen one (the smallest ``fit_error``: no truth is used), its
    bootstrap uncertainty."""
    if len(samples) < MIN_FRAMES:
        raise HandEyeError(f"hand-eye calibration needs at least {MIN_FRAMES} frames with a trusted socket pose "
                           f"and a robot pose, got {len(samples)}")
    rotations = [angle_deg(samples[0].tcp[:3, :3].T @ s.tcp[:3, :3]) for s in samples]
    if max(rotations) < 1.0:
        raise HandEyeError("the robot turned by less than 1° over the frames: hand-eye calibration needs "
                           "rotations about at least two axes")
    results = [_evaluate(name, samples, _opencv(samples, flag)) for name, flag in OPENCV_METHODS.items()]
    best = min(results, key=lambda m: m.fit)
    results.append(_evaluate(REFINED, samples, refine(samples, best.X)))
    if truth is not None:
        for m in results:
            m.error_mm = float(np.linalg.norm(m.X[:3, 3] - truth[:3, 3]))
            m.error_deg = angle_deg(truth[:3, :3].T @ m.X[:3, :3])
    chosen = min(results, key=lambda m: m.fit)
    cal = Calibration(chosen, results, [s.name for s in samples])
    if bootstrap > 0:
        cal.sigma_mm, cal.sigma_deg = _bootstrap(samples, chosen, bootstrap, seed)
    Ts = sockets_in_base(samples, chosen.X)
    for s, T in zip(samples, Ts):
        cal.per_frame.append({"frame": s.name,
                              "position_mm": float(np.linalg.norm(T[:3, 3] - chosen.socket_in_base[:3, 3])),
                              "rotation_deg": angle_deg(chosen.socket_in_base[:3, :3].T @ T[:3, :3])})
    return cal


def _bootstrap(samples: list[Sample], chosen: MethodResult, n: int, seed: int) -> tuple[float, float]:
    """Resample the frames with replacement, recalibrate with the chosen method, and measure the spread."""
    rng = np.random.default_rng(seed)
    ts, angles = [], []
    for _ in range(n):
        pick = [samples[i] for i in rng.integers(0, len(samples), len(samples))]
        try:
            if chosen.method == REFINED:
                X = refine(pick, chosen.X, iterations=5)
            else:
                X = _opencv(pick, OPENCV_METHODS[chosen.method])
        except HandEyeError:
            continue
        ts.append(X[:3, 3])
        angles.append(angle_deg(chosen.X[:3, :3].T @ X[:3, :3]))
    if len(ts) < 2:
        return float("nan"), float("nan")
    return float(np.linalg.norm(np.std(ts, axis=0))), float(np.sqrt(np.mean(np.square(angles))))


def socket_in_base(tcp: np.ndarray, X: np.ndarray, R_cam: np.ndarray, t_cam: np.ndarray) -> np.ndarray:
    """Socket → base of one frame: the robot's TCP pose, the hand-eye transform, the socket's pose."""
    return tcp @ X @ make(R_cam, t_cam)


__all__ = ["Calibration", "HandEyeError", "MethodResult", "Sample", "calibrate", "inv", "refine",
           "socket_in_base", "sockets_in_base", "spread"]
