"""Frame-to-frame tracking of the socket pose for live use.

A robot approaching the socket sees it move smoothly; single-frame poses jitter by
their noise and, rarely, jump when a frame is misread. The tracker keeps a smoothed
pose with its uncertainty:

* each new pose comes with its covariance from the PnP Jacobian (``Pose.covariance``);
* it is compared with the track's prediction by a Mahalanobis gate (χ² with 6 degrees
  of freedom); a pose outside the gate is an outlier: reported, not fused;
* inside the gate it is fused by inverse-covariance weighting (an information-form
  update of a random-walk model whose process noise allows for the robot's motion);
* after ``max_misses`` frames without an accepted pose the track is dropped and the
  next pose starts a new one, so a socket that really moved is followed again;
* sooner where the outliers agree (``restart_after``): that many outliers in a row, each
  within the gate of the one before, are a socket that moved (the camera turned, frames were
  lost), not misreads, and the track restarts from the latest. A misread frame is one frame;
  until the restart the old track is what the next frames are given to predict from;
* while the socket stands still (``update(still=True)``: live's stacker saw this frame's circles
  where the frames before had them), the random walk is the still one (``still_process``): the
  robot's motion the general one allows is not there, and the track averages the frames' noise
  down as a stack does.

The tracker is pure state over traces: it never changes a frame's own result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .geometry import R_from_rvec, robot_from_pose, rvec_from_R
from .trace import Trace

CHI2_6_999 = 22.46
"""χ²(6) quantile 0.999: the outlier gate."""


@dataclass(frozen=True)
class Prior:
    """The socket's pose from the previous frames, for the robust method to predict from.

    Socket → camera, X_cam = R @ X_socket + t_mm, as ``Pose``.
    """

    R: np.ndarray
    t_mm: np.ndarray

    @classmethod
    def of(cls, prior: Prior | tuple | None) -> Prior | None:
        """A ``Prior`` from itself, a bare ``(R, t_mm)`` pair, or None."""
        if prior is None or isinstance(prior, Prior):
            return prior
        R, t_mm = prior
        return cls(np.asarray(R), np.asarray(t_mm))


@dataclass
class TrackState:
    """The track after one frame."""

    frame: str
    status: str
    """'tracking' | 'outlier' | 'coasting' | 'lost' | 'started' | 'restarted' (``restart_after``)."""
    R: np.ndarray | None = None
    t_mm: np.ndarray | None = None
    sigma_t_mm: np.ndarray | None = None
    sigma_rot_deg: np.ndarray | None = None
    mahalanobis2: float | None = None
    robot: dict[str, float] = field(default_factory=dict)

    @property
    def prior(self) -> Prior | None:
        """The track's pose for the next frame to predict from; None while lost."""
        return None if self.R is None or self.t_mm is None else Prior(self.R, self.t_mm)

    def to_json(self) -> dict:
        out: dict = {"frame": self.frame, "status": self.status, "mahalanobis2": self.mahalanobis2}
        if self.R is not None and self.t_mm is not None:
            out.update(R=self.R.tolist(), t_mm=self.t_mm.tolist(), robot=self.robot,
                       sigma_t_mm=self.sigma_t_mm.tolist(), sigma_rot_deg=self.sigma_rot_deg.tolist())
        return out


class Tracker:
    """Smoothed socket pose over a stream of traces."""

    def __init__(self, process_t_mm: float = 2.0, process_rot_deg: float = 0.5, max_misses: int = 5,
                 gate: float = CHI2_6_999, restart_after: int = 0,
                 still_process: tuple[float, float] | None = None) -> None:
        self.q = _process(process_t_mm, process_rot_deg)
        self.q_still = None if still_process is None else _process(*still_process)
        self.max_misses, self.gate, self.restart_after = max_misses, gate, restart_after
        self.x: np.ndarray | None = None  # (rvec, t_mm)
        self.P: np.ndarray | None = None
        self.misses = 0
        self.pending: tuple[np.ndarray, np.ndarray, int] | None = None
        """The latest outlier (measurement, its covariance grown by the process noise since, how many
        agreeing outliers in a row it ends), while ``restart_after`` is set."""

    def reset(self) -> None:
        self.x = self.P = None
        self.misses = 0
        self.pending = None

    def snapshot(self) -> dict:
        """Everything the next update depends on, as JSON numbers (floats round-trip exactly):
        a recording keeps it per frame, so a clip that starts mid-session replays with the
        tracker the live run had there."""
        out = {"x": None if self.x is None else self.x.tolist(), "P": None if self.P is None else self.P.tolist(),
               "misses": self.misses}
        if self.pending is not None:
            out["pending"] = [self.pending[0].tolist(), self.pending[1].tolist(), self.pending[2]]
        return out

    def restore(self, snap: dict) -> None:
        """Back to a ``snapshot``."""
        self.x = None if snap.get("x") is None else np.asarray(snap["x"], np.float64)
        self.P = None if snap.get("P") is None else np.asarray(snap["P"], np.float64)
        self.misses = int(snap.get("misses", 0))
        pending = snap.get("pending")
        self.pending = None if pending is None else (np.asarray(pending[0], np.float64),
                                                     np.asarray(pending[1], np.float64), int(pending[2]))

    def prior(self) -> Prior | None:
        """The pose the next frame gets from the track, as ``update``'s state gives it; None when lost."""
        if self.x is None:
            return None
        return Prior(R_from_rvec(self.x[:3]), self.x[3:].copy())

    def update(self, tr: Trace, still: bool = False) -> TrackState:
        """The track after the frame ``tr``; ``still``: the frame's circles stood where the frames
        before had them (the still random walk, ``still_process``, when one is given)."""
        z, Rz = self._measurement(tr)
        q = self.q_still if still and self.q_still is not None else self.q
        if self.x is not None:
            self.P = self.P + q  # random walk: the socket may have moved relative to the camera
        if self.pending is not None:
            self.pending = (self.pending[0], self.pending[1] + q, self.pending[2])
        if z is None:
            return self._miss(tr.frame)
        if self.x is None:
            self.x, self.P, self.misses = z, Rz, 0
            return self._state(tr.frame, "started", None)
        d = _innovation(z, self.x)
        S = self.P + Rz
        m2 = float(d @ np.linalg.solve(S, d))
        if m2 > self.gate:
            if self._confirmed(z, Rz):
                self.x, self.P, self.misses, self.pending = z, Rz, 0, None
                return self._state(tr.frame, "restarted", m2)
            st = self._miss(tr.frame, "outlier")
            st.mahalanobis2 = m2
            return st
        self.pending = None
        K = self.P @ np.linalg.inv(S)
        upd = K @ d
        self.x = np.concatenate([rvec_from_R(R_from_rvec(upd[:3]) @ R_from_rvec(self.x[:3])), self.x[3:] + upd[3:]])
        self.P = (np.eye(6) - K) @ self.P
        self.misses = 0
        return self._state(tr.frame, "tracking", m2)

    # ------------------------------------------------------------------ internals
    def _confirmed(self, z: np.ndarray, Rz: np.ndarray) -> bool:
        """Whether the outlier z is the ``restart_after``-th in a row that agrees with the one
        before it (within the gate); else it becomes the one the next is held to."""
        if self.restart_after <= 0:
            return False
        run = 1
        if self.pending is not None:
            d = _innovation(z, self.pending[0])
            if float(d @ np.linalg.solve(self.pending[1] + Rz, d)) <= self.gate:
                run = self.pending[2] + 1
        self.pending = (z, Rz, run)
        return run >= self.restart_after

    @staticmethod
    def _measurement(tr: Trace) -> tuple[np.ndarray | None, np.ndarray | None]:
        if not tr.ok or tr.pose is None or tr.pose.covariance is None:
            return None, None
        cov = np.asarray(tr.pose.covariance)
        if not np.all(np.isfinite(cov)):
            return None, None
        return np.concatenate([rvec_from_R(tr.pose.R), tr.pose.t_mm]), cov + np.eye(6) * 1e-9

    def _miss(self, frame: str, status: str = "coasting") -> TrackState:
        if self.x is None:
            return TrackState(frame, "lost")
        self.misses += 1
        if self.misses > self.max_misses:
            self.reset()
            return TrackState(frame, "lost")
        return self._state(frame, status, None)

    def _state(self, frame: str, status: str, m2: float | None) -> TrackState:
        assert self.x is not None and self.P is not None
        R, t = R_from_rvec(self.x[:3]), self.x[3:].copy()
        sd = np.sqrt(np.maximum(np.diag(self.P), 0.0))
        return TrackState(frame, status, R, t, sd[3:], np.degrees(sd[:3]), m2, robot_from_pose(R, t))


def _innovation(z: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The measurement z less the state x (rvec, t_mm), the rotation as the turn from x's to z's."""
    d = z - x
    d[:3] = _rot_diff(z[:3], x[:3])
    return d


def _process(t_mm: float, rot_deg: float) -> np.ndarray:
    """The random walk's covariance a frame: rotation (rad²) then translation (mm²)."""
    return np.diag([math.radians(rot_deg) ** 2] * 3 + [t_mm**2] * 3)


def _rot_diff(r_new: np.ndarray, r_old: np.ndarray) -> np.ndarray:
    """Rotation vector taking the old rotation to the new one (left-multiplied, camera frame)."""
    return rvec_from_R(R_from_rvec(r_new) @ R_from_rvec(r_old).T)
