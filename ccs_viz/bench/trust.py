"""``ccs-viz bench trust``: whether the robust method trusts the right poses.

Every frame of a simulated dataset is run by the robust method and, where it made a pose
(trusted, or ``untrusted`` with its reasons), the pose is scored against the truth: good,
bad (off by more than ``--bad-mm`` or ``--bad-deg``) or gross (more than 10 mm or 5°, the
eval's gross failure). The table crosses trusted and untrusted with good, bad and gross by
condition (and family), over the frames with at least four centres; it shows whether trust
is too loose (a bad or gross pose trusted) or too strict (good poses untrusted, with the
reasons that untrusted them). ``eval`` cannot show this: an untrusted pose is not a result.
"""

from __future__ import annotations

import math
import re
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np

GROSS_MM, GROSS_DEG = 10.0, 5.0
"""The eval's gross failure (``metrics``)."""
MIN_CENTRES = 4
"""Frames with fewer centres never make a pose."""
KINDS = ("good", "bad", "gross")


@dataclass(frozen=True)
class Judged:
    """One frame's pose, whether it was trusted, and how far it is from the truth."""

    frame: str
    condition: str
    family: str
    n_points: int
    trusted: bool
    position_mm: float
    rotation_deg: float
    kind: str
    """good, bad or gross."""
    reason: str
    """Why it was untrusted ('' when trusted)."""
    centres: tuple[Centre, ...] = ()
    """Each PnP centre's error against its σ (``--sigma``)."""


@dataclass(frozen=True)
class Centre:
    """One PnP centre of a pose: how it was measured, the σ the method gave it, and its errors in
    that σ (per image axis): against the pose's own reprojection, made up for the pull the pose's
    fit gave it (its leverage), and against the truth's exact centre once the frame's common
    shift is out (which moves the position only)."""

    cid: int
    source: str
    sigma_px: float
    radius_px: float
    n_points: int
    z_pose: tuple[float, float]
    z_truth: tuple[float, float] | None
    """None on a lens-distorted frame (the method measures it rectified)."""


def kind_of(position_mm: float, rotation_deg: float, bad_mm: float, bad_deg: float) -> str:
    """gross, bad or good, by the larger of the two errors against its limit."""
    if position_mm > GROSS_MM or rotation_deg > GROSS_DEG:
        return "gross"
    return "bad" if position_mm > bad_mm or rotation_deg > bad_deg else "good"


def judge_frames(loaded: Iterable[tuple[str, Any]], truths: Mapping[str, Mapping[str, Any]], params: Any,
                 bad_mm: float, bad_deg: float, centres: bool = False) -> list[Judged]:
    """Each frame through the robust method, its pose (trusted or not) scored against its truth."""
    from ccs_pose import trace as T
    from ccs_pose.dataset import DatasetError
    from ccs_pose.geometry import rotation_angle_deg
    from ccs_pose.pipeline import run

    out = []
    for name, frame in loaded:
        if isinstance(frame, DatasetError) or name not in truths:
            continue
        tr = run(frame, params)
        truth = truths[name]
        trusted = tr.ok and tr.pose is not None
        if tr.pose is None or tr.n_points < MIN_CENTRES or not (trusted or tr.failure == T.UNTRUSTED):
            continue
        R, t = np.asarray(tr.pose.R, dtype=np.float64), np.asarray(tr.pose.t_mm, dtype=np.float64).ravel()
        pos = float(np.linalg.norm(t - np.asarray(truth["t_mm"], dtype=np.float64).ravel()))
        rot = float(rotation_angle_deg(R, np.asarray(truth["R"], dtype=np.float64)))
        out.append(Judged(name, str(truth.get("condition", "unknown")), str(truth.get("family", "default")),
                          tr.n_points, trusted, pos, rot, kind_of(pos, rot, bad_mm, bad_deg),
                          "" if trusted else str(tr.reason or ""),
                          centre_errors(tr, frame, truth) if centres else ()))
    return out


def centre_errors(tr: Any, frame: Any, truth: Mapping[str, Any]) -> tuple[Centre, ...]:
    """Each PnP centre of the trace's pose against its σ (``Centre``); none when PnP did not weigh them."""
    from ccs_pose.geometry import rvec_from_R
    from ccs_pose.pose import weighted_lm_fit
    from ccs_pose.robust.predict import circle_z
    from ccs_pose.robust.solve import _leverage, select_centres

    from .pose_budget import truth_centres

    sig_note = tr.notes.get("centre_sigma_px") or {}
    _, cids = select_centres(tr.circles)
    if len(cids) != len(tr.image_points) or any(str(c) not in sig_note for c in cids):
        return ()
    sigma = np.array([sig_note[str(c)] for c in cids], float)
    rvec, tvec = rvec_from_R(np.asarray(tr.pose.R, float)), np.ravel(np.asarray(tr.pose.t_mm, float))
    _, _, res, jac = weighted_lm_fit(tr.image_points, tr.object_points, frame.intrinsics, rvec, tvec, sigma, 0)
    h = np.clip(_leverage(jac), 0.0, 0.95)
    z_pose = res.reshape(-1, 2) / np.sqrt(1.0 - h)[:, None]
    z_truth = None
    if not frame.intrinsics.distorted:
        raw = np.array([tr.fits[tr.circles[c]].center for c in cids], float)
        p = tr.params
        exact = truth_centres(np.asarray(truth["R"], float), np.asarray(truth["t_mm"], float), frame.intrinsics.K,
                              cids, [circle_z(c, p) for c in cids])
        e = raw - exact
        z_truth = (e - np.median(e, axis=0)) / sigma[:, None]
    out = []
    for j, c in enumerate(cids):
        f = tr.fits[tr.circles[c]]
        out.append(Centre(c, f.source, float(sigma[j]), float(np.mean(f.axes)) if f.axes else math.nan,
                          int(f.n_points), (float(z_pose[j, 0]), float(z_pose[j, 1])),
                          None if z_truth is None else (float(z_truth[j, 0]), float(z_truth[j, 1]))))
    return tuple(out)


SIGMA_BANDS = {"distance mm": ((0.0, 300.0), (300.0, 400.0), (400.0, 500.0), (500.0, math.inf)),
               "rim radius px": ((0.0, 6.0), (6.0, 10.0), (10.0, 16.0), (16.0, math.inf))}


def robust_scale(z: np.ndarray) -> float:
    """The scale of errors in σ (1.0 if honest) from their median square, which a few wrong
    centres among many do not move: √(median z² / 0.455), the median of χ² with 1 dof."""
    return float(np.sqrt(np.median(np.ravel(z) ** 2) / 0.4549))


def sigma_table(rows: Sequence[Judged], truths: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Whether the centres' σ is honest: the RMS of each centre's error in its σ (1.0 if honest; per
    image axis) against the pose and against the truth, and the share beyond 3.29 σ (0.1 % if
    honest and Gaussian), by source, circle, distance, rim size, lighting, family and CNR; and the
    good poses' χ² over its 1e-3 quantile."""
    from ccs_pose.robust.trust import chi2_quantile

    groups: dict[str, list[Centre]] = defaultdict(list)
    for r in rows:
        if r.kind != "good":
            continue
        z = float(np.ravel(truths[r.frame]["t_mm"])[2])
        cnr = truths[r.frame].get("rim_cnr", math.nan)
        for c in r.centres:
            keys = [f"source {c.source}", f"circle {c.cid}", f"lighting {r.condition}", f"family {r.family}",
                    "all", "cnr " + ("<1" if cnr < 1 else "1-3" if cnr < 3 else "3-10" if cnr < 10 else ">=10")]
            for what, bands in SIGMA_BANDS.items():
                v = z if what.startswith("distance") else c.radius_px
                keys += [f"{what} {lo:g}-{hi:g}" for lo, hi in bands if lo <= v < hi]
            for k in keys:
                groups[k].append(c)
    lines = [f"{'good poses centres':>26} {'n':>5} | {'z vs pose RMS':>13} {'>3.29σ':>7} | "
             f"{'z vs truth RMS':>14} {'robust':>6} {'>3.29σ':>7} | {'σ px median':>11}"]
    for k in sorted(groups, key=lambda k: (k.split(" ")[0], k)):
        cs = groups[k]
        zp = np.array([c.z_pose for c in cs])
        zt = np.array([c.z_truth for c in cs if c.z_truth is not None]).reshape(-1, 2)
        t = (f"{np.sqrt(np.mean(zt**2)):14.2f} {robust_scale(zt):6.2f} {100 * np.mean(np.abs(zt) > 3.29):6.1f}%"
             if len(zt) else f"{'-':>29}")
        pose = f"{np.sqrt(np.mean(zp**2)):13.2f} {100 * np.mean(np.abs(zp) > 3.29):6.1f}%"
        lines.append(f"{k:>26} {len(cs):>5} | {pose} | {t} | {np.median([c.sigma_px for c in cs]):11.3f}")
    chis = [(sum(c.z_pose[0] ** 2 + c.z_pose[1] ** 2 for c in r.centres), 2 * len(r.centres) - 6)
            for r in rows if r.kind == "good" and len(r.centres) > 3]
    over = sum(chi > chi2_quantile(1 - 1e-3, dof) for chi, dof in chis)
    lines.append(f"good poses whose centres' χ² passes its 1e-3 quantile: {over} of {len(chis)}")
    return lines


def table(rows: Sequence[Judged], key: str) -> list[str]:
    """The trusted/untrusted × good/bad/gross counts, one line per value of ``key``, and all."""
    groups: dict[str, list[Judged]] = defaultdict(list)
    for r in rows:
        groups[getattr(r, key)].append(r)
    head = f"{key:>12} {'poses':>6} | {'trusted good':>12} {'bad':>4} {'gross':>5} | " \
           f"{'untrusted good':>14} {'bad':>4} {'gross':>5} | {'trusted %':>9}"
    lines = [head, "-" * len(head)]
    for name, rs in [*sorted(groups.items()), ("all", list(rows))]:
        c = Counter((r.trusted, r.kind) for r in rs)
        share = 100.0 * sum(r.trusted for r in rs) / max(len(rs), 1)
        lines.append(f"{name:>12} {len(rs):>6} | {c[True, 'good']:>12} {c[True, 'bad']:>4} {c[True, 'gross']:>5} | "
                     f"{c[False, 'good']:>14} {c[False, 'bad']:>4} {c[False, 'gross']:>5} | {share:>8.1f}%")
    return lines


def reason_tally(rows: Sequence[Judged]) -> list[str]:
    """How often each rule untrusted a good pose and a bad or gross one (a rule's numbers elided),
    and how often it was the only reason: what loosening that rule alone would let through."""
    tally: dict[str, Counter] = defaultdict(Counter)
    alone: dict[str, Counter] = defaultdict(Counter)
    for r in rows:
        if r.trusted:
            continue
        said = r.reason.removeprefix("untrusted pose: ").split("; ")
        parts = {re.sub(r"[-+]?\d+(\.\d+)?", "#", part) for part in said}
        for rule in parts:
            tally[rule][r.kind] += 1
            if len(parts) == 1:
                alone[rule][r.kind] += 1
    lines = [f"{'good':>5} {'bad':>4} {'gross':>5} | {'only reason: good':>17} {'bad':>4} {'gross':>5}  "
             "untrusted because"]
    for rule, c in sorted(tally.items(), key=lambda kv: -sum(kv[1].values())):
        a = alone[rule]
        lines.append(f"{c['good']:>5} {c['bad']:>4} {c['gross']:>5} | {a['good']:>17} {a['bad']:>4} {a['gross']:>5}  "
                     f"{rule}")
    return lines


def listing(rows: Sequence[Judged], which: str) -> list[str]:
    """One line per frame: the trusted bad and gross ('loose') or the untrusted good ('strict')."""
    pick = [r for r in rows if (r.trusted and r.kind != "good") if which == "loose"] if which == "loose" else \
        [r for r in rows if not r.trusted and r.kind == "good"]
    return [f"{r.frame} {r.family}/{r.condition} n={r.n_points} {r.kind} {r.position_mm:.2f} mm "
            f"{r.rotation_deg:.2f}° {r.reason}" for r in pick]


@click.command("trust")
@click.argument("dataset", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--no-depth", is_flag=True, help="Drop every frame's depth first (a camera without depth).")
@click.option("--upper-only", is_flag=True, help="Drop every frame's lower (DC) box first.")
@click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE", help="Override one parameter.")
@click.option("--bad-mm", type=click.FloatRange(min=0), default=2.0, show_default=True,
              help="A pose farther than this from the truth is bad.")
@click.option("--bad-deg", type=click.FloatRange(min=0), default=1.0, show_default=True,
              help="... or turned by more than this.")
@click.option("--by", "by", type=click.Choice(["condition", "family"]), multiple=True,
              help="Table rows (repeatable; default condition).")
@click.option("--list", "lists", type=click.Choice(["loose", "strict"]), multiple=True,
              help="List the trusted bad and gross poses (loose) or the untrusted good ones (strict).")
@click.option("--condition", "only_condition", default=None, help="Tally the reasons of this lighting only.")
@click.option("--sigma", "sigma", is_flag=True,
              help="Also check the centres' σ on the good poses: each centre's error in its σ, by source, "
                   "circle, distance, rim size, lighting, family and CNR.")
def bench_trust(dataset: Path, no_depth: bool, upper_only: bool, overrides: Sequence[str], bad_mm: float,
                bad_deg: float, by: Sequence[str], lists: Sequence[str], only_condition: str | None,
                sigma: bool) -> None:
    """Trusted and untrusted poses against good, bad and gross ones, by condition."""
    from ccs_pose.batch import load_frames, load_truths
    from ccs_pose.dataset import DatasetError

    from ..commands.eval import _as_if
    from ..errors import UserError
    from ..options import build_params

    params = build_params("robust", None, overrides)
    try:
        truths = load_truths(dataset)
        frames = load_frames(dataset)
    except (DatasetError, ValueError, OSError) as e:  # a folder that is no dataset: one line, as pose-budget
        raise UserError(str(e).splitlines()[0]) from None
    loaded = [(n, f if not hasattr(f, "rects") else _as_if(f, upper_only, no_depth)) for n, f in frames]
    rows = judge_frames(loaded, truths, params, bad_mm, bad_deg, centres=sigma)
    click.echo(f"{dataset}: {len(truths)} frames, {len(rows)} poses from >= {MIN_CENTRES} centres; "
               f"bad: > {bad_mm:g} mm or > {bad_deg:g}°, gross: > {GROSS_MM:g} mm or > {GROSS_DEG:g}°"
               + (" (no depth)" if no_depth else "") + (" (upper box only)" if upper_only else ""))
    for key in by or ("condition",):
        click.echo("\n".join(["", *table(rows, key)]))
    tallied = [r for r in rows if only_condition is None or r.condition == only_condition]
    click.echo("\n".join(["", *([f"reasons, {only_condition} frames only:"] if only_condition else []),
                           *reason_tally(tallied)]))
    for which in lists:
        click.echo("\n".join(["", f"{which}:", *listing(rows, which)]))
    if sigma:
        click.echo("\n".join(["", *sigma_table(rows, truths)]))
