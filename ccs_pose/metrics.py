"""Scoring per-frame results against ground truth, as the thesis's chapter 5.

Inputs are plain dicts, so a result file written months ago scores the same as a fresh run:

- a *result* is one line of the result contract (docs/data-format.md): ``status``, ``circles``
  ``{id: {center, axes, ...}}``, ``n_points``, ``centres``, ``robot``, ``pose``, ``failure``;
- a *truth* is ``gt/NAME.json``: ``R``, ``t_mm`` (socket → camera), ``condition`` and, from
  the simulator, ``circles_px`` (the true projection of each circle id's 3-D centre).

Definitions (the thesis's where it has one):

- *detected centres* of a frame: the distinct PnP centres (0..7) its classified circles give
  (circle 1 or 3 → centre 0, 2 or 4 → centre 1, ...); Figure 5.1 counts these, max 8.
- a circle is *detected* when the result classifies it (Figure 5.3); it is *correct* when, in
  addition, its centre lies within ``CorrespondenceTolerance`` of the true projection of that id (or of
  the true image-ellipse centre, when the truth has it), and a *wrong correspondence*
  otherwise.
- *pose error* per robot axis: predicted robot pose minus ``robot_from_pose(gt R, gt t_mm)``,
  millimetres and degrees, angles wrapped into (-180, 180]. Tables 5.1 / 5.2 are standard
  deviations; we give mean, std and RMS, all population statistics (ddof = 0), so
  ``rms² = mean² + std²``.
- a *gross failure* is a returned pose more than ``GROSS_MM`` (Euclidean) or ``GROSS_DEG``
  (geodesic rotation angle) from the truth.

Everything is split by lighting condition and by named subsets of conditions (the
thesis's "adequate LED light" set). Pure numpy: no plotting, no logging.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import R_from_rvec, pose_from_robot, robot_from_pose, rotation_angle_deg
from .model import CIRCLE_IDS, centre_index_of

POSITION_AXES = ("x", "y", "z")
ROTATION_AXES = ("roll", "pitch", "yaw")
AXES = POSITION_AXES + ROTATION_AXES
GROSS_MM = 10.0
GROSS_DEG = 5.0
N_CENTRES = 8
MISSING = "missing"
"""Status of a frame that has ground truth but no result line."""


@dataclass(frozen=True)
class CorrespondenceTolerance:
    """How far (pixels) a classified circle's centre may be from its id's true projection.

    The larger of ``px`` and ``radius_fraction`` × the fitted ellipse's mean semi-axis; the
    closest two distinct centres of the socket are ~10 mm apart (≳ 20 px at 0.35 m), so
    both defaults sit well inside the gap between neighbours.
    """

    px: float = 3.0
    radius_fraction: float = 0.25

    def limit_px(self, axes: Sequence[float] | None) -> float:
        if not axes:
            return self.px
        return max(self.px, self.radius_fraction * 0.5 * (float(axes[0]) + float(axes[1])))


# --------------------------------------------------------------------------- per frame
@dataclass(frozen=True)
class FrameScore:
    """One frame scored against its truth."""

    frame: str
    condition: str
    status: str
    failure: str | None
    centres: tuple[int, ...]
    """Distinct PnP centre indices (0..7) the classified circles give."""
    n_points: int
    """Centres the pose was computed from (the result's ``n_points``)."""
    detected: tuple[int, ...]
    """Circle ids (1..10) the result classified."""
    wrong: tuple[int, ...] | None
    """Classified ids off their true projection; None when the truth has no ``circles_px``."""
    error: dict[str, float] | None
    """Predicted − true robot pose per axis (mm, degrees); None without a pose."""
    position_error_mm: float | None
    rotation_error_deg: float | None

    @property
    def n_centres(self) -> int:
        return len(self.centres)

    @property
    def has_pose(self) -> bool:
        return self.error is not None

    @property
    def gross(self) -> bool:
        """A confident wrong answer: a pose more than 10 mm or 5° off."""
        return self.has_pose and (self.position_error_mm > GROSS_MM or self.rotation_error_deg > GROSS_DEG)

    def to_json(self) -> dict[str, Any]:
        return {"frame": self.frame, "condition": self.condition, "status": self.status, "failure": self.failure,
                "n_centres": self.n_centres, "centres": list(self.centres), "n_points": self.n_points,
                "detected": list(self.detected), "wrong": None if self.wrong is None else list(self.wrong),
                "error": self.error, "position_error_mm": self.position_error_mm,
                "rotation_error_deg": self.rotation_error_deg, "gross": self.gross}


def wrap_deg(d: float) -> float:
    """An angle difference wrapped into (-180, 180]."""
    return float(d - 360.0 * math.ceil((d - 180.0) / 360.0))


def _per_id_points(raw: Any, key: str) -> dict[int, np.ndarray | None]:
    if isinstance(raw, Mapping):
        items = {int(k): v for k, v in raw.items()}
    elif isinstance(raw, Sequence) and len(raw) == len(CIRCLE_IDS):
        items = dict(zip(CIRCLE_IDS, raw))
    else:
        raise ValueError(f"{key} must map circle ids to [u, v] or list {len(CIRCLE_IDS)} points")
    return {cid: (None if items.get(cid) is None else np.asarray(items[cid], dtype=np.float64)[:2])
            for cid in CIRCLE_IDS}


def circles_px_of(truth: Mapping[str, Any]) -> dict[int, list[np.ndarray]] | None:
    """Per circle id, where a correct detection's centre may lie (pixels), or None without truth.

    ``circles_px`` (``{"1": [u, v] | null}`` or a list of 10 in id order) is the projection of
    the circle's 3-D centre; ``ellipse_centres_px``, when the truth has it, is the centre of
    the circle's image ellipse — where a perfect fit lands; the two differ under
    perspective. A null entry means the circle has no true image position.
    """
    raw = truth.get("circles_px")
    if raw is None:
        return None
    refs = {cid: [] for cid in CIRCLE_IDS}
    for key in ("circles_px", "ellipse_centres_px"):
        if truth.get(key) is None:
            continue
        for cid, uv in _per_id_points(truth[key], key).items():
            if uv is not None and (key == "circles_px" or refs[cid]):
                refs[cid].append(uv)
    return refs


def _detected_ids(result: Mapping[str, Any]) -> tuple[int, ...]:
    return tuple(sorted(int(k) for k in (result.get("circles") or {})))


def _wrong_ids(result: Mapping[str, Any], truth_px: dict[int, list[np.ndarray]],
               tol: CorrespondenceTolerance) -> tuple[int, ...]:
    wrong = []
    for key, c in (result.get("circles") or {}).items():
        cid = int(key)
        refs = truth_px.get(cid) or []
        center = c.get("center") if isinstance(c, Mapping) else None
        if not refs or center is None:
            wrong.append(cid)
            continue
        uv = np.asarray(center, dtype=np.float64)[:2]
        dist = min(float(np.hypot(*(uv - ref))) for ref in refs)
        if not dist <= tol.limit_px(c.get("axes")):
            wrong.append(cid)
    return tuple(sorted(wrong))


def _predicted_pose(result: Mapping[str, Any]) -> tuple[dict[str, float], np.ndarray, np.ndarray] | None:
    """(robot dict, R, t_mm) of an ``ok`` result, filling whichever of robot / pose is absent."""
    if result.get("status") != "ok":
        return None
    pose, robot = result.get("pose"), result.get("robot")
    if pose is None and robot is None:
        return None
    if pose is not None:
        R = np.asarray(pose["R"], dtype=np.float64)
        if R.shape == (3,):  # a Rodrigues vector
            R = R_from_rvec(R)
        t = np.asarray(pose["t_mm"], dtype=np.float64).ravel()
    else:
        R, t = pose_from_robot(robot)
    return (dict(robot) if robot is not None else robot_from_pose(R, t)), R, t


def score_frame(result: Mapping[str, Any] | None, truth: Mapping[str, Any], name: str = "",
                tolerance: CorrespondenceTolerance = CorrespondenceTolerance()) -> FrameScore:
    """Score one frame; ``result=None`` is a frame with truth but no result line (a failure)."""
    condition = str(truth.get("condition", "unknown"))
    truth_px = circles_px_of(truth)
    if result is None:
        return FrameScore(name, condition, MISSING, MISSING, (), 0, (), () if truth_px is not None else None,
                          None, None, None)
    detected = _detected_ids(result)
    centres = tuple(sorted({centre_index_of(cid) for cid in detected}))
    n_points = int(result.get("n_points", len(result.get("centres") or centres)) or 0)
    wrong = None if truth_px is None else _wrong_ids(result, truth_px, tolerance)
    error = pos_err = rot_err = None
    predicted = _predicted_pose(result)
    if predicted is not None:
        robot, R, t = predicted
        R_gt = np.asarray(truth["R"], dtype=np.float64)
        t_gt = np.asarray(truth["t_mm"], dtype=np.float64).ravel()
        robot_gt = robot_from_pose(R_gt, t_gt)
        error = {a: float(robot[a]) - robot_gt[a] for a in POSITION_AXES}
        error.update({a: wrap_deg(float(robot[a]) - robot_gt[a]) for a in ROTATION_AXES})
        pos_err = float(np.linalg.norm(t - t_gt))
        rot_err = rotation_angle_deg(R, R_gt)
    return FrameScore(str(result.get("frame", name)), condition, str(result.get("status")), result.get("failure"),
                      centres, n_points, detected, wrong, error, pos_err, rot_err)


# --------------------------------------------------------------------------- groups
@dataclass(frozen=True)
class AxisStats:
    """Population statistics of one axis's errors (mm or degrees)."""

    n: int
    mean: float
    std: float
    rms: float

    @classmethod
    def of(cls, values: Iterable[float]) -> AxisStats:
        v = np.asarray(list(values), dtype=np.float64)
        if v.size == 0:
            return cls(0, math.nan, math.nan, math.nan)
        return cls(int(v.size), float(v.mean()), float(v.std()), float(np.sqrt(np.mean(v * v))))

    def to_json(self) -> dict[str, Any]:
        return {"n": self.n, "mean": _num(self.mean), "std": _num(self.std), "rms": _num(self.rms)}


@dataclass(frozen=True)
class PoseErrors:
    """Per-axis error statistics over a set of frames with a pose (Tables 5.1 / 5.2)."""

    n: int
    axes: dict[str, AxisStats]

    @classmethod
    def of(cls, scores: Sequence[FrameScore]) -> PoseErrors:
        errs = [s.error for s in scores if s.error is not None]
        return cls(len(errs), {a: AxisStats.of(e[a] for e in errs) for a in AXES})

    def to_json(self) -> dict[str, Any]:
        return {"n": self.n, **{a: st.to_json() for a, st in self.axes.items()}}


@dataclass(frozen=True)
class GroupSummary:
    """The chapter-5 figures for one set of frames (all, one condition, or a subset)."""

    name: str
    kind: str
    """'all' | 'condition' | 'subset'."""
    n_frames: int
    centres_hist: tuple[int, ...]
    """Frames with exactly k = 0..8 detected centres (Figure 5.1, counts)."""
    circle_detected: dict[int, int]
    """Frames in which circle id was classified (Figure 5.3, counts)."""
    n_with_circle_truth: int
    """Frames whose truth has ``circles_px`` (the base of the correctness figures)."""
    circle_correct: dict[int, int] | None
    frames_wrong: int | None
    """Frames with at least one wrong correspondence."""
    n_pose: int
    pose_min: PoseErrors
    """Errors over frames with a pose from at least ``min_centres`` centres."""
    pose_all: PoseErrors
    """Errors over every frame with a pose."""
    n_gross: int
    failures: dict[str, int]
    """Failure code → frames (frames without a pose)."""
    min_centres: int

    # ---- shares (fractions of the group's frames) ----
    def share(self, count: int | None, base: int | None = None) -> float:
        base = self.n_frames if base is None else base
        return math.nan if count is None or base == 0 else count / base

    def n_at_least(self, k: int) -> int:
        return int(sum(self.centres_hist[k:]))

    def share_at_least(self, k: int) -> float:
        return self.share(self.n_at_least(k))

    @property
    def centres_share(self) -> tuple[float, ...]:
        return tuple(self.share(c) for c in self.centres_hist)

    @property
    def circle_rate(self) -> dict[int, float]:
        return {cid: self.share(n) for cid, n in self.circle_detected.items()}

    @property
    def circle_rate_mean(self) -> float:
        return float(np.mean(list(self.circle_rate.values()))) if self.n_frames else math.nan

    @property
    def circle_rate_std(self) -> float:
        """Spread of the ten per-circle rates (population std), as the thesis's "11 %"."""
        return float(np.std(list(self.circle_rate.values()))) if self.n_frames else math.nan

    @property
    def circle_correct_rate(self) -> dict[int, float] | None:
        if self.circle_correct is None:
            return None
        return {cid: self.share(n, self.n_with_circle_truth) for cid, n in self.circle_correct.items()}

    @property
    def share_wrong(self) -> float:
        return self.share(self.frames_wrong, self.n_with_circle_truth)

    @property
    def share_pose(self) -> float:
        return self.share(self.n_pose)

    @property
    def share_gross_of_frames(self) -> float:
        return self.share(self.n_gross)

    @property
    def share_gross_of_poses(self) -> float:
        return self.share(self.n_gross, self.n_pose)

    @property
    def n_untrusted(self) -> int:
        """Frames the method declined honestly (no pose, failure code 'untrusted')."""
        return self.failures.get("untrusted", 0)

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name, "kind": self.kind, "n_frames": self.n_frames,
            "centres_hist": list(self.centres_hist), "centres_share": [_num(s) for s in self.centres_share],
            "share_ge4": _num(self.share_at_least(4)), "share_ge6": _num(self.share_at_least(6)),
            "share_all8": _num(self.share_at_least(8)),
            "circle_detected": {str(k): v for k, v in self.circle_detected.items()},
            "circle_rate": {str(k): _num(v) for k, v in self.circle_rate.items()},
            "circle_rate_mean": _num(self.circle_rate_mean), "circle_rate_std": _num(self.circle_rate_std),
            "n_with_circle_truth": self.n_with_circle_truth,
            "circle_correct": (None if self.circle_correct is None
                               else {str(k): v for k, v in self.circle_correct.items()}),
            "frames_wrong": self.frames_wrong, "share_wrong": _num(self.share_wrong),
            "n_pose": self.n_pose, "share_pose": _num(self.share_pose), "min_centres": self.min_centres,
            "pose_min_centres": self.pose_min.to_json(), "pose_all": self.pose_all.to_json(),
            "n_gross": self.n_gross, "share_gross_of_frames": _num(self.share_gross_of_frames),
            "share_gross_of_poses": _num(self.share_gross_of_poses),
            "failures": dict(self.failures), "n_untrusted": self.n_untrusted,
        }


def summarise(scores: Sequence[FrameScore], name: str = "all", kind: str = "all",
              min_centres: int = 6) -> GroupSummary:
    """The figures of one group of scored frames."""
    hist = np.bincount([s.n_centres for s in scores], minlength=N_CENTRES + 1)[: N_CENTRES + 1]
    detected = {cid: sum(cid in s.detected for s in scores) for cid in CIRCLE_IDS}
    with_truth = [s for s in scores if s.wrong is not None]
    correct = frames_wrong = None
    if with_truth:
        correct = {cid: sum(cid in s.detected and cid not in s.wrong for s in with_truth) for cid in CIRCLE_IDS}
        frames_wrong = sum(bool(s.wrong) for s in with_truth)
    posed = [s for s in scores if s.has_pose]
    failures: dict[str, int] = {}
    for s in scores:
        if not s.has_pose:
            code = s.failure or s.status
            failures[code] = failures.get(code, 0) + 1
    return GroupSummary(
        name=name, kind=kind, n_frames=len(scores), centres_hist=tuple(int(h) for h in hist),
        circle_detected=detected, n_with_circle_truth=len(with_truth), circle_correct=correct,
        frames_wrong=frames_wrong, n_pose=len(posed),
        pose_min=PoseErrors.of([s for s in posed if s.n_points >= min_centres]), pose_all=PoseErrors.of(posed),
        n_gross=sum(s.gross for s in posed), failures=dict(sorted(failures.items())), min_centres=min_centres)


# --------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class Evaluation:
    """One method's results on one dataset, scored and split."""

    method: str
    min_centres: int
    tolerance: CorrespondenceTolerance
    frames: tuple[FrameScore, ...]
    overall: GroupSummary
    conditions: dict[str, GroupSummary]
    subsets: dict[str, GroupSummary]
    unscored: tuple[str, ...] = ()
    """Result frames that have no ground truth (not counted anywhere)."""
    subset_conditions: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def groups(self) -> list[GroupSummary]:
        """All, then each condition (name order), then each subset."""
        return [self.overall, *self.conditions.values(), *self.subsets.values()]

    @property
    def distinct_groups(self) -> list[GroupSummary]:
        """``groups`` without the subsets that are just one condition (shown under that name)."""
        return [g for g in self.groups
                if not (g.kind == "subset" and len(self.subset_conditions.get(g.name, ())) == 1
                        and self.subset_conditions[g.name][0] in self.conditions)]

    def group(self, name: str) -> GroupSummary:
        for g in self.groups:
            if g.name == name:
                return g
        raise KeyError(name)

    def to_json(self, frames: bool = True) -> dict[str, Any]:
        out: dict[str, Any] = {
            "method": self.method, "min_centres": self.min_centres,
            "tolerance": {"px": self.tolerance.px, "radius_fraction": self.tolerance.radius_fraction},
            "gross_limits": {"mm": GROSS_MM, "deg": GROSS_DEG},
            "all": self.overall.to_json(),
            "conditions": {k: g.to_json() for k, g in self.conditions.items()},
            "subsets": {k: {**g.to_json(), "conditions": list(self.subset_conditions.get(k, ()))}
                        for k, g in self.subsets.items()},
            "unscored": list(self.unscored),
        }
        if frames:
            out["frames"] = [s.to_json() for s in self.frames]
        return out


def evaluate(results: Iterable[Mapping[str, Any]], truths: Mapping[str, Mapping[str, Any]], *,
             method: str | None = None, min_centres: int = 6,
             tolerance: CorrespondenceTolerance = CorrespondenceTolerance(),
             subsets: Mapping[str, Sequence[str]] | None = None) -> Evaluation:
    """Score results (one dict per frame, keyed by ``frame``) against truths (frame name → dict).

    Every frame with a truth is scored, in name order; one without a result line counts as
    a failure (status 'missing'), so a partial result file cannot flatter the numbers.
    ``subsets`` names sets of conditions, e.g. ``{"LED": ["led"]}``.
    """
    by_name: dict[str, Mapping[str, Any]] = {}
    for r in results:
        name = str(r.get("frame"))
        if name in by_name:
            raise ValueError(f"frame {name!r} has more than one result")
        by_name[name] = r
    scores = tuple(score_frame(by_name.get(n), truths[n], n, tolerance) for n in sorted(truths))
    if method is None:
        methods = sorted({str(r.get("method")) for r in by_name.values() if r.get("method")})
        method = "+".join(methods) or "unknown"
    conditions = sorted({s.condition for s in scores})
    by_cond = {c: summarise([s for s in scores if s.condition == c], c, "condition", min_centres)
               for c in conditions}
    subs = {k: tuple(v) for k, v in (subsets or {}).items()}
    by_sub = {k: summarise([s for s in scores if s.condition in v], k, "subset", min_centres)
              for k, v in subs.items()}
    return Evaluation(method, min_centres, tolerance, scores, summarise(scores, "all", "all", min_centres),
                      by_cond, by_sub, tuple(sorted(set(by_name) - set(truths))), subs)


def centres_detected(circle_ids: Iterable[int]) -> int:
    """Distinct PnP centres a set of classified circle ids gives (the tuner's count)."""
    return len({centre_index_of(int(c)) for c in circle_ids})


def _num(x: float) -> float | None:
    """JSON has no NaN: an empty statistic is null."""
    return None if x is None or not math.isfinite(x) else float(x)
