"""``ccs-viz bench pose-budget``: where the robust method's orientation error comes from.

On a simulated dataset (its ground truth), every frame with a robust pose is taken apart:

* each PnP centre against the truth's image-ellipse centre of its circle at the depth the model
  puts it (``predict.circle_z``): bias and scatter per circle, and the scatter left once the
  frame's common shift (which moves the position, not the rotation) is taken out;
* the pose from the TRUE centres through the method's own solve (``solve.solve``), with and
  without the perspective correction: not ~0 means the model or the correction is wrong;
* PnP alone on the measured centres (the same solve, no depth), the face plane's tilt alone
  against the σ it claims, and the fused pose, per socket axis (the two tilts, the roll about
  the socket's axis, which the plane does not see), by distance band and by rim CNR;
* the tilt the circles' images give without the depth map: each large circle's ellipse shape
  (acos of its axis ratio, the tilt's magnitude) and the DC bores' size ratio (the yaw), against
  the truth's, to set beside the plane's;
* the same three by group (a wrong correspondence or not, centres, lighting, family), each with
  its error over the σ it claims per socket axis (the fused covariance, PnP's as the fusion
  weighs it, the plane's): 1 where the σ is honest, and the fusion weighs them by these.

Lens-distorted frames are left out (the method runs them rectified). Not a unit test: it takes
about a tenth of a second a frame.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np

DISTANCE_BANDS = ((0.0, 300.0), (300.0, 380.0), (380.0, math.inf))
CNR_BANDS = ((0.0, 1.0), (1.0, 3.0), (3.0, 10.0), (10.0, 20.0), (20.0, math.inf))


def truth_centres(R: np.ndarray, t: np.ndarray, K: np.ndarray, cids: Sequence[int], zs: Sequence[float]) -> np.ndarray:
    """(n, 2) image-ellipse centres of the model's circles ``cids``, each in the plane z = ``zs`` (mm
    below the face), at the pose (R, t): what an exact measurement of each rim would give."""
    from ccs_pose.conics import centre_offsets, homographies_at
    from ccs_pose.robust.predict import MODEL

    H = homographies_at(R, t, K, list(zs))
    off = centre_offsets(H, {c: MODEL[c] for c in cids}).reshape(-1, 2)
    X = np.array([[MODEL[c][0], MODEL[c][1], z] for c, z in zip(cids, zs)]) @ R.T + np.ravel(t)
    uv = X @ K.T
    return uv[:, :2] / uv[:, 2:] - off


def solve_on(frame: Any, p: Any, fits: Mapping[int, Any], correct: bool = True) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, t_mm) the method's own PnP (``robust.solve.solve``: IPPE, the centres weighed by their σ,
    outliers dropped, corrected for perspective unless ``correct`` is False) gives on these fits
    (circle id → ``EllipseFit``); None when it gives none."""
    sol = solve_with_covariance(frame, p, fits, correct)
    return None if sol is None else sol[:2]


def solve_with_covariance(frame: Any, p: Any, fits: Mapping[int, Any],
                          correct: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``solve_on``'s (R, t_mm) and the covariance of (rvec, t) the fusion gives PnP's pose
    (``pose_covariance`` floored at ``pnp_sigma_floor_px``, each centre at the σ PnP weighed it by)."""
    import dataclasses

    from ccs_pose import trace as T
    from ccs_pose.geometry import R_from_rvec
    from ccs_pose.pose import pose_covariance
    from ccs_pose.robust import solve
    from ccs_pose.robust.state import Look, Scene

    q = p if correct else dataclasses.replace(p, correct_centres=0)
    tr = T.Trace(frame=frame.name, params=q)
    tr.fits = list(fits.values())
    tr.circles = {c: i for i, c in enumerate(fits)}
    look = Look(Scene(frame, q, None), tr)
    sol = solve.solve(look)
    if sol is None:
        return None
    cov = pose_covariance(tr.image_points, tr.object_points, frame.intrinsics, sol[0], sol[1],
                          sigma_floor_px=p.pnp_sigma_floor_px, sigma_px=look.pnp_sigma)
    return R_from_rvec(sol[0]), np.ravel(sol[1]), cov


def socket_sigma_deg(rvec: np.ndarray, cov: np.ndarray | None) -> np.ndarray | None:
    """σ (deg) of the rotation about the socket's x, y and z axes from a covariance of (rvec, t):
    the rotation vector's covariance carried (numerically) to a small turn in the socket's frame,
    the frame ``socket_axes_deg`` reports its errors in."""
    from ccs_pose.geometry import R_from_rvec, rvec_from_R

    if cov is None or not np.isfinite(cov).all():
        return None
    r = np.ravel(rvec).astype(float)
    R = R_from_rvec(r)
    eps = 1e-3  # central differences (OpenCV's Rodrigues rounds a turn of 1e-6 rad to none)
    J = np.column_stack([(rvec_from_R(R.T @ R_from_rvec(r + eps * e)) - rvec_from_R(R.T @ R_from_rvec(r - eps * e)))
                         / (2 * eps) for e in np.eye(3)])
    C = J @ np.asarray(cov, float)[:3, :3] @ J.T
    return np.degrees(np.sqrt(np.maximum(np.diag(C), 0.0)))


def socket_axes_deg(R: np.ndarray, R_true: np.ndarray) -> np.ndarray:
    """The rotation error as a rotation vector in the socket's frame, degrees: the tilt about the
    socket's x and y axes, and the roll about its axis (z)."""
    from ccs_pose.geometry import rvec_from_R

    return np.degrees(np.ravel(rvec_from_R(R_true.T @ R)))


@dataclass
class FrameBudget:
    """One frame's terms."""

    distance_mm: float
    cnr: float
    final: np.ndarray
    """Socket-axis rotation error (deg) of the method's pose."""
    pnp: np.ndarray | None
    """... of PnP alone on the measured centres."""
    true_corrected: np.ndarray | None
    true_uncorrected: np.ndarray | None
    plane_tilt_deg: float | None
    plane_sigma_deg: float | None
    pnp_tilt_deg: float | None
    pnp_sigma_deg: float | None
    position_mm: np.ndarray
    """Camera-frame position error of the method's pose."""
    centre_errors: dict[int, np.ndarray]
    """Per PnP circle: measured minus exact centre, px."""
    family: str = "?"
    condition: str = "?"
    n_centres: int = 0
    wrong: bool | None = None
    """Whether the frame carries a wrong correspondence (``metrics``'s definition); None: no truth."""
    final_sigma: np.ndarray | None = None
    """σ (deg) about the socket's axes the method's covariance claims."""
    pnp_axes_sigma: np.ndarray | None = None
    """... PnP alone's, as the fusion weighs it."""
    shape_tilt: dict[int, tuple[float, float]] | None = None
    """Per large circle: the tilt its fitted ellipse's shape gives (acos minor/major) minus the truth
    ellipse's, and the truth's, deg (``shape_tilts``)."""
    size_ratio_yaw_deg: float | None = None
    """The turn about the socket's vertical axis that the two DC bores' fitted sizes give against the
    truth's (``size_ratio_yaw_deg``), deg."""


def frame_budget(frame: Any, truth: Mapping[str, Any], p: Any) -> FrameBudget | None:
    """The budget of one frame, or None when the method gave no pose."""
    from ccs_pose import trace as T
    from ccs_pose.geometry import rvec_from_R
    from ccs_pose.metrics import score_frame
    from ccs_pose.pipeline import run
    from ccs_pose.robust.predict import circle_z

    tr = run(frame, p)
    score = score_frame(tr.to_result(), truth, frame.name)
    if not tr.ok or tr.pose is None:
        return None
    R_true, t_true = np.asarray(truth["R"], float), np.asarray(truth["t_mm"], float).ravel()
    K = frame.intrinsics.K
    used = [c for c in tr.circles if _provides_centre(c, tr.circles)]
    fits = {c: tr.fits[tr.circles[c]] for c in used}
    exact = truth_centres(R_true, t_true, K, used, [circle_z(c, p) for c in used])
    errors = {c: np.asarray(fits[c].center, float) - exact[j] for j, c in enumerate(used)}
    true_fits = {c: T.EllipseFit(-1, fits[c].n_points, tuple(exact[j]), fits[c].axes, fits[c].angle_deg, None, None,
                                 None, fits[c].edge_rms, fits[c].source) for j, c in enumerate(used)}

    def err(sol: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
        return None if sol is None else socket_axes_deg(sol[0], R_true)

    pnp_cov = solve_with_covariance(frame, p, fits)
    pnp = None if pnp_cov is None else pnp_cov[:2]
    plane = tr.notes.get("plane")
    plane_tilt = plane_sigma = pnp_sigma = None
    if isinstance(plane, dict):
        plane_tilt = _tilt_deg(np.asarray(plane["normal"], float), R_true)
        plane_sigma, pnp_sigma = plane["sigma_deg"], plane["pnp_sigma_deg"]
    return FrameBudget(
        distance_mm=float(t_true[2]), cnr=float(truth.get("rim_cnr", math.nan)),
        final=socket_axes_deg(tr.pose.R, R_true), pnp=err(pnp),
        true_corrected=err(solve_on(frame, p, true_fits)), true_uncorrected=err(solve_on(frame, p, true_fits, False)),
        plane_tilt_deg=plane_tilt, plane_sigma_deg=plane_sigma,
        pnp_tilt_deg=None if pnp is None else _tilt_deg(pnp[0][:, 2], R_true),
        pnp_sigma_deg=pnp_sigma, position_mm=np.ravel(tr.pose.t_mm) - t_true, centre_errors=errors,
        family=str(truth.get("family", "?")), condition=str(truth.get("condition", "?")),
        n_centres=len(tr.centre_ids or ()), wrong=None if score.wrong is None else bool(score.wrong),
        final_sigma=socket_sigma_deg(rvec_from_R(tr.pose.R), tr.pose.covariance),
        pnp_axes_sigma=None if pnp_cov is None else socket_sigma_deg(rvec_from_R(pnp_cov[0]), pnp_cov[2]),
        shape_tilt=shape_tilts(tr, R_true, t_true, K, p),
        size_ratio_yaw_deg=size_ratio_yaw_deg(tr, R_true, t_true, K, p))


SHAPE_CIRCLES = (10, 1, 2, 7, 8, 9)
"""The circles whose ellipse shapes are scored: the shroud, the DC bores, the medium sleeves."""
DC_SPAN_MM = 25.34
"""The DC bores' centres apart (``model``): the lever their size ratio turns the yaw with."""


def truth_axes(R: np.ndarray, t: np.ndarray, K: np.ndarray, cid: int, z: float) -> tuple[float, float]:
    """(major, minor) semi-axes (px) of circle ``cid``'s image at depth ``z`` below the face, pose (R, t)."""
    import cv2

    from ccs_pose.robust.predict import MODEL

    x, y, r = MODEL[cid]
    a = np.linspace(0.0, 2.0 * np.pi, 180, endpoint=False)
    X = np.stack([x + r * np.cos(a), y + r * np.sin(a), np.full_like(a, z)], axis=1) @ R.T + t
    uv = X @ K.T
    _, (A, B), _ = cv2.fitEllipse((uv[:, :2] / uv[:, 2:]).astype(np.float32))
    return max(A, B) / 2.0, min(A, B) / 2.0


def _fitted_axes(tr: Any, cid: int) -> tuple[float, float] | None:
    f = tr.fits[tr.circles[cid]] if cid in tr.circles else None
    if f is None or f.axes is None or min(f.axes) <= 0:
        return None
    return max(f.axes), min(f.axes)


def shape_tilts(tr: Any, R: np.ndarray, t: np.ndarray, K: np.ndarray, p: Any) -> dict[int, tuple[float, float]]:
    """Per circle of ``SHAPE_CIRCLES`` the trace measured: (the tilt its ellipse's axis ratio gives minus the
    truth ellipse's, the truth's), deg. A circle seen θ off its axis images nearly as an ellipse of axis
    ratio cos θ: a tilt measurement beside the face plane's, free of the depth map (magnitude only)."""
    from ccs_pose.robust.predict import circle_z

    out = {}
    for cid in SHAPE_CIRCLES:
        fit = _fitted_axes(tr, cid)
        if fit is None:
            continue
        A, B = truth_axes(R, t, K, cid, circle_z(cid, p))
        true = math.degrees(math.acos(min(1.0, B / A)))
        out[cid] = (math.degrees(math.acos(min(1.0, fit[1] / fit[0]))) - true, true)
    return out


def size_ratio_yaw_deg(tr: Any, R: np.ndarray, t: np.ndarray, K: np.ndarray, p: Any) -> float | None:
    """The yaw error (deg) the DC bores' size ratio would give: their images' mean radii go as 1/Z, so
    ln(r₁/r₂) changes by the span ``DC_SPAN_MM`` over the distance per radian; the fitted ratio's error
    against the truth's, so turned. None unless both bores were measured."""
    from ccs_pose.robust.predict import circle_z

    fits = [_fitted_axes(tr, c) for c in (1, 2)]
    if fits[0] is None or fits[1] is None:
        return None
    true = [truth_axes(R, t, K, c, circle_z(c, p)) for c in (1, 2)]
    err = math.log(sum(fits[0]) / sum(fits[1])) - math.log(sum(true[0]) / sum(true[1]))
    return math.degrees(err * float(t[2]) / DC_SPAN_MM)


def _tilt_deg(normal: np.ndarray, R_true: np.ndarray) -> float:
    """Angle (deg) between a face normal and the true socket axis."""
    return math.degrees(math.acos(min(1.0, abs(float(normal @ R_true[:, 2])))))


def _provides_centre(cid: int, circles: Mapping[int, int]) -> bool:
    """Whether circle ``cid`` is the one PnP takes its centre from (a DC bore's rim before its pin)."""
    from ccs_pose.model import CENTRE_SOURCES

    for sources in CENTRE_SOURCES:
        if cid in sources:
            return next(c for c in sources if c in circles) == cid
    return False


def rms(values: Sequence[float] | np.ndarray) -> float:
    v = np.asarray(values, float)
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def whole_rms(errs: Sequence[np.ndarray | None]) -> float:
    """RMS of the whole rotation angle (deg) over the frames that have the pose."""
    return rms([float(np.linalg.norm(e)) for e in errs if e is not None])


def summary_lines(rows: Sequence[FrameBudget]) -> list[str]:
    """The budget as text: per circle, the rotation terms, the plane, and the bands."""
    out = [f"{len(rows)} frames with a pose", "",
           "per PnP circle: measured - exact centre (px): mean u, v | sd u, v | "
           "sd once each frame's median shift is out"]
    per: dict[int, list[np.ndarray]] = defaultdict(list)
    rest: dict[int, list[np.ndarray]] = defaultdict(list)
    for r in rows:
        med = np.median(np.array(list(r.centre_errors.values())), axis=0)
        for c, e in r.centre_errors.items():
            per[c].append(e)
            rest[c].append(e - med)
    for c in sorted(per):
        a, b = np.array(per[c]), np.array(rest[c])
        out.append(f"  {c:2d}  n {len(a):4d}  ({a[:, 0].mean():+.3f}, {a[:, 1].mean():+.3f}) | "
                   f"({a[:, 0].std():.3f}, {a[:, 1].std():.3f}) | ({b[:, 0].std():.3f}, {b[:, 1].std():.3f})")
    out += ["", "rotation error RMS, deg: whole angle | tilt about x, y, roll about the socket's axis"]
    for label, key in (("the method's pose", "final"), ("PnP alone, measured centres", "pnp"),
                       ("PnP on the exact centres, corrected", "true_corrected"),
                       ("PnP on the exact centres, not corrected", "true_uncorrected")):
        errs = [getattr(r, key) for r in rows]
        have = np.array([e for e in errs if e is not None]).reshape(-1, 3)
        axes = " ".join(f"{v:6.3f}" for v in np.sqrt((have**2).mean(0)))
        out.append(f"  {label:42s} {whole_rms(errs):7.3f} | {axes}")
    pos = np.array([r.position_mm for r in rows]).reshape(-1, 3)
    out.append(f"  position error, camera x y z: mean {np.round(pos.mean(0), 3).tolist()} rms "
               f"{np.round(np.sqrt((pos**2).mean(0)), 3).tolist()}; 3-D rms {rms(np.linalg.norm(pos, axis=1)):.3f} mm")
    out += ["", "by band: n | method's rot RMS | its tilt, roll | plane tilt RMS (claimed median) | "
            "PnP tilt RMS (claimed median)", "  all: " + _band_line(rows)]
    for what, key, bands in (("distance mm", "distance_mm", DISTANCE_BANDS), ("rim CNR", "cnr", CNR_BANDS)):
        for lo, hi in bands:
            sel = [r for r in rows if lo <= getattr(r, key) < hi]
            if sel:
                out.append(f"  {what} {lo:g}-{hi:g}: " + _band_line(sel))
    return out + shape_lines(rows) + group_lines(rows)


def shape_lines(rows: Sequence[FrameBudget]) -> list[str]:
    """The tilt the circles' own images give without the depth map, against the face plane's: per circle
    the ellipse shape's tilt error (median, RMS, by the truth's tilt), and the DC bores' size ratio's yaw."""
    out = ["", "tilt without depth, deg: ellipse shape (acos minor/major; magnitude only) minus the truth's | "
           "RMS where the truth's tilt is < 8, 8-16, >= 16 deg  (beside the plane's tilt RMS above)"]
    for cid in SHAPE_CIRCLES:
        pairs = [r.shape_tilt[cid] for r in rows if r.shape_tilt and cid in r.shape_tilt]
        if not pairs:
            continue
        e, th = np.array(pairs).T
        bands = " ".join(f"{rms(e[(th >= lo) & (th < hi)]) if ((th >= lo) & (th < hi)).any() else math.nan:6.2f}"
                         for lo, hi in ((0, 8), (8, 16), (16, math.inf)))
        out.append(f"  circle {cid:2d}: n {len(e):4d} median {np.median(e):+.2f} RMS {rms(e):.2f} | {bands}")
    yaw = [r.size_ratio_yaw_deg for r in rows if r.size_ratio_yaw_deg is not None]
    if yaw:
        out.append(f"  DC bores' size ratio as yaw: n {len(yaw)} median {np.median(yaw):+.2f} RMS {rms(yaw):.2f}")
    return out


def group_lines(rows: Sequence[FrameBudget]) -> list[str]:
    """The rotation error split by what the frame carries (a wrong correspondence, how many centres,
    lighting, family), the fused pose against PnP alone and the plane alone, and whether each σ is
    honest: error over claimed σ, RMS per axis (1 when it is)."""
    out = ["", "by group: n | fused whole, tilt, roll | PnP alone whole, tilt, roll | plane tilt || "
           "error/sigma RMS: fused tilt, roll | PnP tilt, roll | plane tilt"]
    groups: list[tuple[str, Any]] = [
        ("wrong correspondence", lambda r: {True: "yes", False: "no", None: "?"}[r.wrong]),
        ("centres", lambda r: str(r.n_centres)), ("condition", lambda r: r.condition),
        ("family", lambda r: r.family)]
    for what, key in groups:
        by: dict[str, list[FrameBudget]] = defaultdict(list)
        for r in rows:
            by[key(r)].append(r)
        for name in sorted(by):
            out.append(f"  {what} {name}: " + _group_line(by[name]))
    return out


def _tilt_roll(errs: Sequence[np.ndarray | None]) -> str:
    e = np.array([x for x in errs if x is not None]).reshape(-1, 3)
    if not len(e):
        return "   -      -      -  "
    return f"{whole_rms(list(e)):6.3f} {rms(np.hypot(e[:, 0], e[:, 1])):6.3f} {rms(e[:, 2]):6.3f}"


def _z_scores(pairs: Sequence[tuple[np.ndarray | None, np.ndarray | None]]) -> str:
    """'tilt, roll' RMS of error / σ per socket axis over the frames that have both."""
    z = np.array([e / s for e, s in pairs if e is not None and s is not None and (s > 0).all()]).reshape(-1, 3)
    return "  -     -  " if not len(z) else f"{rms(z[:, :2].ravel()):5.2f} {rms(z[:, 2]):5.2f}"


def _group_line(rows: Sequence[FrameBudget]) -> str:
    planes = [r for r in rows if r.plane_tilt_deg is not None and r.plane_sigma_deg]
    plane = f"{rms([r.plane_tilt_deg for r in planes]):6.3f}" if planes else "   -  "
    plane_z = (f"{rms([r.plane_tilt_deg / (r.plane_sigma_deg * math.sqrt(2.0)) for r in planes]):5.2f}"
               if planes else "  -  ")
    return (f"n {len(rows):4d} | {_tilt_roll([r.final for r in rows])} | {_tilt_roll([r.pnp for r in rows])} | "
            f"{plane} || {_z_scores([(r.final, r.final_sigma) for r in rows])} | "
            f"{_z_scores([(r.pnp, r.pnp_axes_sigma) for r in rows])} | {plane_z}")


def _band_line(rows: Sequence[FrameBudget]) -> str:
    f = np.array([r.final for r in rows])
    planes = [r for r in rows if r.plane_tilt_deg is not None]
    plane = (f"{rms([r.plane_tilt_deg for r in planes]):.3f} ({np.median([r.plane_sigma_deg for r in planes]):.3f})"
             if planes else "-")
    pnps = [r for r in rows if r.pnp_tilt_deg is not None and r.pnp_sigma_deg is not None]
    pnp = (f"{rms([r.pnp_tilt_deg for r in pnps]):.3f} ({np.median([r.pnp_sigma_deg for r in pnps]):.3f})"
           if pnps else "-")
    return (f"n {len(rows):4d} | {whole_rms(list(f)):.3f} | {rms(np.hypot(f[:, 0], f[:, 1])):.3f}, "
            f"{rms(f[:, 2]):.3f} | {plane} | {pnp}")


@click.command("pose-budget")
@click.argument("dataset", type=click.Path(file_okay=False, path_type=Path))
@click.option("--frames", type=click.IntRange(min=1), default=None, help="Only the first N frames.")
@click.option("--min-cnr", type=float, default=None, help="Only frames whose rim CNR is at least this.")
@click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE", help="Parameter override (repeatable).")
def bench_pose_budget(dataset: Path, frames: int | None, min_cnr: float | None, overrides: tuple[str, ...]) -> None:
    """The robust method's orientation error taken apart on a simulated dataset's ground truth."""
    from ccs_pose.batch import load_frames, load_truths
    from ccs_pose.dataset import DatasetError
    from ccs_pose.params import Params

    from ..errors import UserError

    try:
        p = Params().with_overrides(list(overrides)) if overrides else Params()
        loaded = load_frames(dataset)[:frames]
        truths = load_truths(dataset, [n for n, _ in loaded])
    except (DatasetError, ValueError, OSError) as e:
        raise UserError(str(e).splitlines()[0]) from None
    if p.method != "robust":
        raise UserError("pose-budget takes the robust method apart; drop method=thesis")
    rows = []
    for name, frame in loaded:
        truth = truths[name]
        if isinstance(frame, DatasetError) or frame.intrinsics.distorted:
            continue
        if min_cnr is not None and not truth.get("rim_cnr", -math.inf) >= min_cnr:
            continue
        row = frame_budget(frame, truth, p)
        if row is not None:
            rows.append(row)
    if not rows:
        raise UserError(f"{dataset}: no frame with a pose and ground truth")
    for line in summary_lines(rows):
        click.echo(line)
