"""The robust method's rotation error budget: roll against tilt, each against the σ the pose claims.

``ccs-viz eval`` gives one orientation RMS, the whole angle (``bench pose-budget`` takes it apart by
socket axis and group). This splits every ok frame's rotation error in the socket's own frame, ω =
log(R_trueᵀ R) (so the same for every view), into the **roll** about the face normal (socket z) and
the **tilt** (socket x and y), and holds each against what the method said of it:

- ``claimed``: the pose's covariance as the trace keeps it (PnP's, fused with the face plane),
  carried into the socket frame: roll z-score ω_z / σ_z, tilt χ² (2 dof) over 2, both 1 on
  average where the claim is honest;
- ``pnp``: what the centres' own claimed σ (``notes.centre_sigma_px``) give PnP alone,
  (Jᵀ W J)⁻¹ at the pose, not scaled by the fit's residuals: the method's own Cramér–Rao bound;
- every centre's true error, e = measured − projected at the true pose (its object point as
  the method placed it, edge depth included), in px, over its σ, and in socket mm; carried
  through PnP's weighted solution G = (Jᵀ W J)⁻¹ Jᵀ W it gives the linearised PnP roll each
  circle put in (``share``), so a biased circle shows as its mean, a noisy one as its RMS.

Tables by family, rim CNR band, distance band, with or without the face plane and by how many
centres; the tilt of the fused pose beside the face plane's alone and PnP's alone; one row per
circle, with the depth its edge is seen at against its object point (``seen_depth``); and for a
still sequence (``--windows``) the error of the mean of k consecutive poses, which shows what part
of each error is the frames' noise and what part the pose's own.

The simulator renders the circles at the model's centres (``sim/socket3d``: "the ten circles keep
the positions and radii of ``model.CIRCLES``"; the ``tolerance`` family changes the sleeves' radii
and the chamfers, not the centres), so a rendered frame holds no physical floor from the socket's
geometry: what is left is measurement.

    python tools/rot_budget.py DATASET [--no-depth] [--set NAME=VALUE ...] [--jsonl OUT] [--windows 4,8]
    python tools/rot_budget.py --from OUT.jsonl [--tuned-on a,b] [--by family ...]

``--jsonl`` keeps one line a frame so the tables can be made again (``--from``) without running.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

H_RAD = 1e-6


def rot_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector (rad) of rotation matrix R (cv2.Rodrigues gives 0 below 1e-5 rad, where the
    derivatives here step)."""
    R = np.asarray(R, np.float64)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s, c = float(np.linalg.norm(v)), 0.5 * (float(np.trace(R)) - 1.0)
    theta = math.atan2(s, c)
    return v * (theta / s if s > 1e-12 else 1.0)


def rvec_to_socket(rvec: np.ndarray) -> np.ndarray:
    """3×3 A with log(R(r)ᵀ R(r + δ)) ≈ A δ: a step of the pose's rvec as a rotation in the socket frame
    (the trace's covariance is of the camera-side rvec)."""
    from ccs_pose.geometry import R_from_rvec

    r = np.asarray(rvec, np.float64).ravel()
    R0 = R_from_rvec(r)
    A = np.zeros((3, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = H_RAD
        A[:, i] = rot_log(R0.T @ R_from_rvec(r + d)) / H_RAD
    return A


def row_circles(tr: Any) -> list[int]:
    """The circle id each PnP row was measured on (a DC centre from its bore or its pin)."""
    from ccs_pose.model import CENTRE_SOURCES

    return [next(c for c in CENTRE_SOURCES[k] if c in tr.circles) for k in tr.centre_ids]


def socket_mm_jacobian(obj: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, intr: Any) -> np.ndarray:
    """(n, 2, 2) image px per socket mm (x, y) at each object point: to read a centre's error in the socket's terms."""
    import cv2

    pts = np.asarray(obj, np.float64).reshape(-1, 3)
    out = np.zeros((len(pts), 2, 2))
    base = cv2.projectPoints(pts.reshape(-1, 1, 3), rvec, tvec, intr.K, intr.dist_array)[0].reshape(-1, 2)
    for a in range(2):
        moved = pts.copy()
        moved[:, a] += 1e-3
        uv = cv2.projectPoints(moved.reshape(-1, 1, 3), rvec, tvec, intr.K, intr.dist_array)[0].reshape(-1, 2)
        out[:, :, a] = (uv - base) / 1e-3
    return out


def frame_budget(tr: Any, truth: dict[str, Any], intr: Any) -> dict[str, Any]:
    """One ok trace's rotation error split and held against its claims (see the module)."""
    from ccs_pose.geometry import rvec_from_R

    R = np.asarray(tr.pose.R, np.float64)
    R_gt = np.asarray(truth["R"], np.float64)
    w = rot_log(R_gt.T @ R)  # socket frame
    rvec = rvec_from_R(R).reshape(3, 1)
    A = rvec_to_socket(rvec)
    out: dict[str, Any] = {"roll": math.degrees(w[2]), "tilt": [math.degrees(w[0]), math.degrees(w[1])],
                           "whole": math.degrees(float(np.linalg.norm(w)))}
    cov = tr.pose.covariance
    if cov is not None and np.isfinite(cov[:3, :3]).all():
        out["claimed"] = _claim(A @ cov[:3, :3] @ A.T, w)
    cids = row_circles(tr)
    notes = tr.notes.get("centre_sigma_px") or {}
    if len(cids) >= 4 and all(str(c) in notes for c in cids):
        sigma = np.array([float(notes[str(c)]) for c in cids])
        out.update(centre_terms(tr, truth, intr, sigma, w, A))
        out.update(alone(tr, truth, intr, sigma))
    return out


def centre_terms(tr: Any, truth: dict[str, Any], intr: Any, sigma: np.ndarray, w: np.ndarray,
                 A: np.ndarray) -> dict[str, Any]:
    """PnP's own bound at the pose from the centres' claimed σ ((Jᵀ W J)⁻¹, unscaled), each centre's
    true error e (px; socket mm) and what it puts into PnP's rotation (G e), and e over σ before and
    after the part a pose explains is taken out."""
    import cv2

    from ccs_pose.geometry import rvec_from_R

    rvec, t = rvec_from_R(np.asarray(tr.pose.R)).reshape(3, 1), np.asarray(tr.pose.t_mm, np.float64).reshape(3, 1)
    obj, img = np.asarray(tr.object_points, np.float64), np.asarray(tr.image_points, np.float64)
    J = cv2.projectPoints(obj.reshape(-1, 1, 3), rvec, t, intr.K, intr.dist_array)[1][:, :6]
    Wh = np.repeat(1.0 / sigma, 2)
    Jw = J * Wh[:, None]
    ok, cov = cv2.invert(Jw.T @ Jw)
    if not ok:
        return {}
    rv_gt = rvec_from_R(np.asarray(truth["R"], np.float64)).reshape(3, 1)
    t_gt = np.asarray(truth["t_mm"], np.float64).reshape(3, 1)
    e = img - cv2.projectPoints(obj.reshape(-1, 1, 3), rv_gt, t_gt, intr.K, intr.dist_array)[0].reshape(-1, 2)
    G = cov @ (Jw.T * Wh[None, :])  # δpose = G e  (6 × 2n)
    Gs = A @ G[:3]  # socket-frame rotation per px
    Jmm = socket_mm_jacobian(obj, rv_gt, t_gt, intr)
    circles = {}
    for k, c in enumerate(row_circles(tr)):
        share = Gs[:, 2 * k:2 * k + 2] @ e[k]
        circles[str(c)] = {"e_px": e[k].round(4).tolist(), "sigma_px": float(sigma[k]),
                           "mm": np.linalg.solve(Jmm[k], e[k]).round(4).tolist(),
                           "roll_share": round(math.degrees(share[2]), 5),
                           "tilt_share": np.degrees(share[:2]).round(5).tolist(),
                           "source": tr.fits[tr.circles[c]].source}
    lin = Gs @ e.ravel()
    ez = e.ravel() * Wh
    left = (ez - Jw @ (G @ e.ravel())) * math.sqrt(len(ez) / max(len(ez) - 6, 1))
    return {"pnp": _claim(A @ cov[:3, :3] @ A.T, w), "circles": circles,
            "e_over_sigma": {"at_truth": float(np.sqrt(np.mean(ez ** 2))),
                             "after_pose": float(np.sqrt(np.mean(left ** 2)))},
            "pnp_linear": {"roll": math.degrees(lin[2]), "tilt": np.degrees(lin[:2]).tolist()}}


def alone(tr: Any, truth: dict[str, Any], intr: Any, sigma: np.ndarray) -> dict[str, Any]:
    """The two measurements the fusion weighs, each alone against the truth: PnP's own weighted
    solution on the trace's centres (from the fused pose) and its tilt's claimed covariance
    (``pnp_sigma_floor_px`` as the fusion floors it), and the face plane's normal (socket-frame
    tilt error ω_x = −n_y, ω_y = n_x of R_trueᵀ n) with its claimed σ (``notes.plane.sigma_deg``)."""
    from ccs_pose.geometry import R_from_rvec, rvec_from_R
    from ccs_pose.pose import pose_covariance, weighted_lm_fit

    R_gt = np.asarray(truth["R"], np.float64)
    obj, img = np.asarray(tr.object_points, np.float64), np.asarray(tr.image_points, np.float64)
    r0, t0 = rvec_from_R(np.asarray(tr.pose.R)), np.asarray(tr.pose.t_mm, np.float64)
    r1, t1, _, _ = weighted_lm_fit(img, obj, intr, r0, t0, sigma)
    w = rot_log(R_gt.T @ R_from_rvec(r1))
    floor = tr.params.pnp_sigma_floor_px or 0.05
    cov = pose_covariance(img, obj, intr, np.ravel(r1), np.ravel(t1), sigma_floor_px=floor, sigma_px=sigma)
    A1 = rvec_to_socket(r1)
    deep = with_edge_depths(img, obj, intr, r1, t1, np.maximum(sigma, floor), row_circles(tr))
    out: dict[str, Any] = {"pnp_alone": {"roll": math.degrees(w[2]), "tilt": np.degrees(w[:2]).tolist(),
                                         **_claim(A1 @ cov[:3, :3] @ A1.T, w)},
                           "pnp_alone_depths": _claim(A1 @ deep[:3, :3] @ A1.T, w)}
    plane = tr.notes.get("plane")
    if isinstance(plane, dict):
        n = R_gt.T @ np.asarray(plane["normal"], np.float64)
        n = n if n[2] > 0 else -n
        tilt = np.degrees([-n[1], n[0]])
        s = float(plane["sigma_deg"])
        out["plane_alone"] = {"tilt": tilt.tolist(), "sigma": s, "chi2": float(tilt @ tilt) / s**2}
    return out


def with_edge_depths(img: np.ndarray, obj: np.ndarray, intr: Any, rvec: np.ndarray, tvec: np.ndarray,
                     sigma: np.ndarray, cids: list[int]) -> np.ndarray:
    """PnP's 6×6 covariance (σ² (Jᵀ W J)⁻¹ as ``pose.pose_covariance``) with the circles' groups' edge depths
    (``sigma.edge_depth_jacobian``: the socket model's tolerances) as unknowns of the fit, marginalised."""
    import cv2

    from ccs_pose.robust import sigma as S

    proj, J = cv2.projectPoints(obj.reshape(-1, 1, 3), np.ravel(rvec), np.ravel(tvec), intr.K, intr.dist_array)
    Jz, tol = S.edge_depth_jacobian(obj, cids, rvec, tvec, intr.K, intr.dist_array)
    w = np.repeat(1.0 / sigma, 2)
    A = np.hstack([J[:, :6], Jz]) * w[:, None]
    info = A.T @ A
    info[6:, 6:] += np.diag(1.0 / tol**2)
    res = (img - proj.reshape(-1, 2)).ravel() * w
    s2 = max(float(res @ res) / max(len(res) - 6, 1), 1.0)
    return s2 * np.linalg.inv(info)[:6, :6]


def _claim(C: np.ndarray, w: np.ndarray) -> dict[str, float]:
    """σ of roll and tilt (deg) claimed by the socket-frame rotation covariance C, and the error
    ω's roll z-score and tilt χ² (2 dof) against it."""
    s_roll = math.sqrt(max(C[2, 2], 1e-30))
    Cxy = C[:2, :2]
    try:
        chi2 = float(w[:2] @ np.linalg.solve(Cxy, w[:2]))
    except np.linalg.LinAlgError:
        chi2 = math.inf
    return {"roll_sigma": math.degrees(s_roll), "tilt_sigma": math.degrees(math.sqrt(max(np.trace(Cxy), 0.0))),
            "roll_z": float(w[2] / s_roll), "tilt_chi2": chi2}


def camera_in_socket(truth: dict[str, Any]) -> list[float]:
    """The camera's position in the socket's frame (mm), true pose."""
    return (-np.asarray(truth["R"], float).T @ np.asarray(truth["t_mm"], float)).round(3).tolist()


def frame_record(name: str, frame: Any, truth: dict[str, Any], p: Any) -> dict[str, Any]:
    """One frame run and budgeted: its labels (family, CNR, distance, depth, circles) and ``frame_budget``."""
    from ccs_pose import run

    tr = run(frame, p)
    plane = tr.notes.get("plane")
    rec: dict[str, Any] = {"name": name, "family": truth.get("family"), "condition": truth.get("condition"),
                           "rim_cnr": truth.get("rim_cnr"), "distance_mm": float(np.linalg.norm(truth["t_mm"])),
                           "status": tr.status, "failure": tr.failure,
                           "camera_socket_mm": camera_in_socket(truth),
                           "plane": isinstance(plane, dict), "n_points": tr.n_points,
                           "plane_sigma_deg": plane.get("sigma_deg") if isinstance(plane, dict) else None,
                           "centres": sorted(tr.centre_ids)}
    if tr.ok and tr.pose is not None:
        rec.update(frame_budget(tr, truth, frame.intrinsics))
    return rec


def run_dataset(folder: Path, no_depth: bool, overrides: list[str]) -> Iterable[dict[str, Any]]:
    """Every frame with truth run and budgeted, in name order."""
    import dataclasses

    from ccs_pose import dataset
    from ccs_pose.batch import load_truths
    from ccs_pose.params import Params

    p = Params().with_overrides(overrides)
    truths = load_truths(folder)
    for name, frame in dataset.iter_frames(folder):
        if name not in truths or isinstance(frame, Exception):
            continue
        if no_depth:
            frame = dataclasses.replace(frame, depth_mm=None)
        yield frame_record(name, frame, dict(truths[name]), p)


# ----------------------------------------------------------------------------- tables


def cnr_band(r: dict[str, Any]) -> str:
    c = r.get("rim_cnr")
    return "?" if c is None else "CNR<1" if c < 1 else "CNR 1-3" if c < 3 else "CNR>=3"


def distance_band(r: dict[str, Any]) -> str:
    d = r["distance_mm"]
    return "<280mm" if d < 280 else "280-360mm" if d < 360 else ">=360mm"


def centres_label(r: dict[str, Any]) -> str:
    n = r["n_points"]
    if n == 8:
        return "8 centres"
    missing = sorted(set(range(8)) - set(r["centres"]))
    return f"{n} (no {','.join(map(str, missing))})" if n >= 6 else f"{n} centres"


GROUPS: dict[str, Callable[[dict[str, Any]], str]] = {
    "family": lambda r: str(r["family"]), "cnr": cnr_band, "distance": distance_band,
    "plane": lambda r: "face plane" if r["plane"] else "no plane", "centres": centres_label,
    "condition": lambda r: str(r["condition"])}


def _rms(v: list[float]) -> float:
    return math.sqrt(sum(x * x for x in v) / len(v)) if v else math.nan


def _mean_se(v: list[float]) -> tuple[float, float]:
    if len(v) < 2:
        return (v[0] if v else math.nan), math.nan
    m = sum(v) / len(v)
    return m, math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1) / len(v))


HEADER = (f"{'group':<22}{'n':>4} {'whole':>6} {'roll':>6} {'tilt':>6} {'roll mean±se':>14} "
          f"{'tilt x mean':>12} {'tilt y mean':>12} | {'σroll':>6} {'zroll':>6} {'σtilt':>6} {'χ²/2':>6} "
          f"| {'pnpσr':>6} {'pnp zr':>6} {'pnpσt':>6} {'lin r':>6}")


def row(label: str, rs: list[dict[str, Any]]) -> str:
    """One group's line: RMS (deg) of the whole angle, roll, tilt (both axes); roll and tilt means (bias) ± their
    standard errors; the fused claim (RMS σ, RMS z of roll, RMS σ of tilt, mean χ²/2) and PnP's own
    (RMS σ, RMS z of roll against it, RMS tilt σ, RMS of the linearised PnP roll from the centres' true errors)."""
    rs = [r for r in rs if "roll" in r]
    if not rs:
        return f"{label:<22}{0:>4}"
    roll = [r["roll"] for r in rs]
    tx, ty = [r["tilt"][0] for r in rs], [r["tilt"][1] for r in rs]
    m, se = _mean_se(roll)
    mx, sx = _mean_se(tx)
    my, sy = _mean_se(ty)
    cl = [r["claimed"] for r in rs if "claimed" in r]
    pn = [r["pnp"] for r in rs if "pnp" in r]
    lin = [r["pnp_linear"]["roll"] for r in rs if "pnp_linear" in r]
    f = (f"{label:<22}{len(rs):>4} {_rms([r['whole'] for r in rs]):6.3f} {_rms(roll):6.3f} "
         f"{math.sqrt(_rms(tx) ** 2 + _rms(ty) ** 2):6.3f} {m:+7.3f}±{se:5.3f} {mx:+6.3f}±{sx:5.3f} "
         f"{my:+6.3f}±{sy:5.3f} | ")
    f += (f"{_rms([c['roll_sigma'] for c in cl]):6.3f} {_rms([c['roll_z'] for c in cl]):6.2f} "
          f"{_rms([c['tilt_sigma'] for c in cl]):6.3f} {np.mean([min(c['tilt_chi2'], 1e6) for c in cl]) / 2:6.2f} | ")
    f += (f"{_rms([c['roll_sigma'] for c in pn]):6.3f} {_rms([c['roll_z'] for c in pn]):6.2f} "
          f"{_rms([c['tilt_sigma'] for c in pn]):6.3f} {_rms(lin):6.3f}")
    return f


def seen_depth(rows: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float]:
    """How much deeper (mm, ± its standard error) than its object point a circle's edge is seen, from its
    centre's error in socket mm across views: a point Δ deeper than assumed is seen where the ray to it
    crosses the assumed plane, shifted by −Δ·(d_x, d_y)/d_z (d: the camera from the circle, socket
    frame); fitted with a constant offset per axis (which moves the position only). ``rows``: (error
    mm, d) per frame."""
    n = len(rows)
    X, y = np.zeros((2 * n, 3)), np.zeros(2 * n)
    for i, (e, d) in enumerate(rows):
        X[i, 0] = X[n + i, 1] = 1.0
        X[i, 2], X[n + i, 2] = -d[0] / d[2], -d[1] / d[2]
        y[i], y[n + i] = e[0], e[1]
    b = np.linalg.lstsq(X, y, rcond=None)[0]
    r = y - X @ b
    cov = float(r @ r) / max(2 * n - 3, 1) * np.linalg.pinv(X.T @ X)
    return float(b[2]), math.sqrt(max(cov[2, 2], 0.0))


def circle_table(rs: list[dict[str, Any]]) -> list[str]:
    """One line per circle: frames, its true centre error in socket mm (mean ± se, x and y), RMS of e/σ per axis,
    how much deeper than its object point its edge is seen (``seen_depth``), the roll it put into PnP (mean ± se:
    a bias; RMS: its share of the scatter), deg."""
    from ccs_pose.model import CIRCLES

    by: dict[str, list[dict[str, Any]]] = defaultdict(list)
    views: dict[str, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
    for r in rs:
        for c, v in (r.get("circles") or {}).items():
            by[c].append(v)
            if "camera_socket_mm" in r:
                d = np.asarray(r["camera_socket_mm"], float) - np.array([*CIRCLES[int(c)].center_mm, 0.0])
                views[c].append((np.asarray(v["mm"], float), d))
    lines = [f"{'circle':<8}{'n':>5} {'x mm mean±se':>16} {'y mm mean±se':>16} {'rms |e| px':>10} {'rms e/σ':>8} "
             f"{'deeper mm±se':>14} {'roll mean±se':>15} {'roll rms':>8}"]
    for c in sorted(by, key=int):
        vs = by[c]
        mx, sx = _mean_se([v["mm"][0] for v in vs])
        my, sy = _mean_se([v["mm"][1] for v in vs])
        epx = _rms([math.hypot(*v["e_px"]) for v in vs])
        z = _rms([x / v["sigma_px"] for v in vs for x in v["e_px"]])
        rm, rse = _mean_se([v["roll_share"] for v in vs])
        dz, dse = seen_depth(views[c]) if len(views[c]) >= 10 else (math.nan, math.nan)
        lines.append(f"{c:<8}{len(vs):>5} {mx:+8.4f}±{sx:6.4f} {my:+8.4f}±{sy:6.4f} {epx:10.3f} {z:8.2f} "
                     f"{dz:+7.3f}±{dse:5.3f} {rm:+8.4f}±{rse:6.4f} {_rms([v['roll_share'] for v in vs]):8.4f}")
    return lines


FUSION_HEADER = (f"{'group':<22}{'n':>4} {'fused':>6} {'plane':>6} {'claim':>6} {'χ²/2':>5} {'pnp':>6} {'claim':>6} "
                 f"{'χ²/2':>5} {'x mean':>7} {'scalar':>7} {'+depths':>7}")


def fusion_row(label: str, rs: list[dict[str, Any]]) -> str:
    """The tilt (2-D RMS, deg) of the fused pose, of the face plane alone and of PnP alone, each alone with its
    RMS claimed σ and mean χ²/2; PnP's mean tilt about socket x; and what an inverse-variance mean of
    the two alone gives with their claimed σ (``scalar``) and with PnP's σ holding the edge depths
    (``+depths``): where ``fused`` is above ``plane`` the fusion lost to the plane alone."""
    rs = [r for r in rs if "plane_alone" in r and "pnp_alone" in r]
    if not rs:
        return f"{label:<22}{0:>4}"
    P = np.array([r["pnp_alone"]["tilt"] for r in rs])
    L = np.array([r["plane_alone"]["tilt"] for r in rs])
    F = np.array([r["tilt"] for r in rs])
    sl = np.array([r["plane_alone"]["sigma"] for r in rs])

    def rms2(X: np.ndarray) -> float:
        return float(np.sqrt((X ** 2).sum(axis=1).mean()))

    def mixed(key: str) -> float:
        wp = 2.0 / np.array([r[key]["tilt_sigma"] for r in rs]) ** 2  # per axis
        wl = 1.0 / sl ** 2
        return rms2((P * wp[:, None] + L * wl[:, None]) / (wp + wl)[:, None])

    return (f"{label:<22}{len(rs):>4} {rms2(F):6.3f} {rms2(L):6.3f} {math.sqrt(2.0 * np.mean(sl ** 2)):6.3f} "
            f"{np.mean([r['plane_alone']['chi2'] for r in rs]) / 2:5.2f} {rms2(P):6.3f} "
            f"{_rms([r['pnp_alone']['tilt_sigma'] for r in rs]):6.3f} "
            f"{np.mean([min(r['pnp_alone']['tilt_chi2'], 1e6) for r in rs]) / 2:5.2f} {P[:, 0].mean():+7.3f} "
            f"{mixed('pnp_alone'):7.3f} {mixed('pnp_alone_depths'):7.3f}")


def holds(recs: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """Runs of consecutive frames at one true pose (a still socket: ``simulate --trajectory still``)."""
    out: list[list[dict[str, Any]]] = []
    for r in recs:
        if out and out[-1][-1].get("camera_socket_mm") == r.get("camera_socket_mm"):
            out[-1].append(r)
        else:
            out.append([r])
    return [h for h in out if len(h) > 1]


def window_errors(hs: list[list[dict[str, Any]]], k: int) -> dict[str, float] | None:
    """RMS (deg) of the mean of k consecutive ok frames' socket-frame errors within the holds ``hs``: whole,
    roll, tilt, and the face plane's tilt averaged alike; None without a window of k ok frames."""
    roll, tilt, plane = [], [], []
    for h in hs:
        for s in range(0, len(h) - k + 1, k):
            win = h[s:s + k]
            if all("roll" in r for r in win):
                roll.append(float(np.mean([r["roll"] for r in win])))
                tilt.append(np.mean([r["tilt"] for r in win], axis=0))
                if all("plane_alone" in r for r in win):
                    plane.append(np.mean([r["plane_alone"]["tilt"] for r in win], axis=0))
    if not roll:
        return None
    t2 = float(np.mean([float(v @ v) for v in tilt]))
    p2 = float(np.mean([float(v @ v) for v in plane])) if plane else math.nan
    return {"n": len(roll), "whole": math.sqrt(_rms(roll) ** 2 + t2), "roll": _rms(roll), "tilt": math.sqrt(t2),
            "plane": math.sqrt(p2)}


def window_lines(recs: list[dict[str, Any]], sizes: list[int]) -> list[str]:
    """``window_errors`` for k = 1 and each of ``sizes``: what averaging the poses of a still socket
    reaches, roll and tilt apart. A part that does not average down is the pose's own (the same
    error every frame of the hold), the rest the frames' noise."""
    hs = holds(recs)
    out = [f"-- still holds: {len(hs)} of {sum(len(h) for h in hs)} frames; the mean of k consecutive ok poses"]
    for k in [1] + sizes:
        e = window_errors(hs, k)
        if e is not None:
            out.append(f"k={k:<3} {e['n']:>4} windows  whole {e['whole']:.3f}  roll {e['roll']:.3f}  "
                       f"tilt {e['tilt']:.3f}  (face plane alone {e['plane']:.3f})")
    return out


def report(recs: list[dict[str, Any]], tuned_on: set[str], groups: list[str], windows: list[int] | None = None) -> str:
    """The tables: all, never-tuned, each grouping, then the circles."""
    ok = [r for r in recs if "roll" in r]
    out = [f"{len(ok)} ok frames of {len(recs)} (rotation in the socket frame; deg)", HEADER, row("all", ok)]
    if tuned_on:
        out.append(row("never-tuned", [r for r in ok if r["family"] not in tuned_on]))
    for g in groups:
        out.append(f"-- by {g}")
        labels: dict[str, list[dict[str, Any]]] = defaultdict(list)
        for r in ok:
            labels[GROUPS[g](r)].append(r)
        out.extend(row(k, v) for k, v in sorted(labels.items()))
    ez = [r["e_over_sigma"] for r in ok if "e_over_sigma" in r]
    if ez:
        out.append(f"centres' true error over their claimed σ, RMS per axis: {_rms([z['at_truth'] for z in ez]):.2f} "
                   f"at the true pose, {_rms([z['after_pose'] for z in ez]):.2f} of it not explained by a pose "
                   "(dof-corrected)")
    out += ["-- tilt: the fused pose against the face plane alone and PnP alone (deg)", FUSION_HEADER,
            fusion_row("all", ok)]
    for g in ("cnr", "distance"):
        labels = defaultdict(list)
        for r in ok:
            labels[GROUPS[g](r)].append(r)
        out.extend(fusion_row(k, v) for k, v in sorted(labels.items()))
    out.append("-- circles (true centre error at the true pose; roll it puts into PnP's solution)")
    out.extend(circle_table(ok))
    if windows:
        out.extend(window_lines(recs, windows))
    return "\n".join(out)


def _records(a: argparse.Namespace) -> list[dict[str, Any]]:
    """The frames' records: read from ``--from``, or run on the dataset (and kept in ``--jsonl``)."""
    if a.source is not None:
        return [json.loads(line) for line in a.source.read_text().splitlines() if line.strip()]
    recs = []
    sink = a.jsonl.open("w") if a.jsonl else None
    try:
        for rec in run_dataset(a.dataset, a.no_depth, a.overrides):
            recs.append(rec)
            if sink:
                sink.write(json.dumps(rec) + "\n")
    finally:
        if sink:
            sink.close()
    return recs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", nargs="?", type=Path)
    ap.add_argument("--from", dest="source", type=Path, help="tabulate a --jsonl file instead of running")
    ap.add_argument("--no-depth", action="store_true", help="drop every frame's depth first")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--jsonl", type=Path, help="write one line a frame here")
    ap.add_argument("--tuned-on", default="default,chamfer1,housing,material,exposure,dark")
    ap.add_argument("--windows", default="", help="for still holds: average k consecutive poses, e.g. 4,8")
    ap.add_argument("--by", action="append", choices=sorted(GROUPS), help="groupings (default: all but condition)")
    a = ap.parse_args(argv)
    if (a.dataset is None) == (a.source is None):
        print("rot_budget: error: give a DATASET or --from JSONL", file=sys.stderr)
        return 2
    from ccs_pose.dataset import DatasetError

    try:
        recs = _records(a)
    except (DatasetError, OSError, ValueError) as e:  # a missing folder or file, a bad --set or line
        print(f"rot_budget: error: {e}", file=sys.stderr)
        return 2
    tuned = {s for s in a.tuned_on.split(",") if s}
    try:
        windows = [int(k) for k in a.windows.split(",") if k]
    except ValueError:
        print(f"rot_budget: error: --windows wants whole numbers, got {a.windows!r}", file=sys.stderr)
        return 2
    print(report(recs, tuned, a.by or ["family", "cnr", "distance", "plane", "centres"], windows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
