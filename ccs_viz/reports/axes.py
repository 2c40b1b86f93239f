"""``ccs-viz eval --by cnr|family``: the chapter-5 figures along an axis of the ground truth.

The simulator writes each frame's rim contrast-to-noise ratio (``rim_cnr``) and, with
``--family``, its variation family into the truth. Along CNR the table shows where a
method stops seeing the circles; along family, which real-world variation it does not
hold against. ``holdout_table`` reads the family axis as a leave-one-family-out check:
each family's figures beside those of all the other families together, so a method tuned
on some families is seen on the ones it was not tuned on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from itertools import pairwise
from typing import Any

import numpy as np

from ccs_pose.metrics import Evaluation, FrameScore

CNR_EDGES = (0.0, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, math.inf)
"""Bins of rim CNR: below 1 nothing is visible (Rose), 3–5 a person sees the circles, ≥ 20 clean."""
AXES = ("cnr", "family")


def bin_of(axis: str, truth: Mapping[str, Any]) -> str | None:
    """The frame's bin along ``axis`` (None when its truth does not say)."""
    if axis == "family":
        fam = truth.get("family")
        return None if fam is None else str(fam)
    cnr = truth.get("rim_cnr")
    if cnr is None or not math.isfinite(float(cnr)):
        return None
    for lo, hi in pairwise(CNR_EDGES):
        if lo <= float(cnr) < hi:
            return cnr_label(lo, hi)
    return None


def cnr_label(lo: float, hi: float) -> str:
    return f"≥{lo:g}" if math.isinf(hi) else f"{lo:g}–{hi:g}"


def stats(scores: Sequence[FrameScore]) -> dict[str, float]:
    """n, shares with ≥ 4 / ≥ 6 / 8 centres, gross share, position RMS, mean along the optical axis
    (robot x), orientation RMS, over ``scores``."""
    n = len(scores)
    posed = [s for s in scores if s.has_pose]
    out = {"n": float(n)}
    for k in (4, 6, 8):
        out[f"ge{k}"] = sum(s.n_centres >= k for s in scores) / n if n else math.nan
    out["gross"] = sum(s.gross for s in posed) / n if n else math.nan
    pos = np.array([s.position_error_mm for s in posed], float)
    rot = np.array([s.rotation_error_deg for s in posed], float)
    ax = np.array([s.error["x"] for s in posed], float)
    ok = [s for s in posed if not s.gross]  # RMS of the non-gross poses: gross failures are counted apart
    pos_ok = np.array([s.position_error_mm for s in ok], float)
    out["pos_rms"] = float(np.sqrt(np.mean(pos_ok ** 2))) if len(pos_ok) else math.nan
    out["axis_mean"] = float(np.mean([s.error["x"] for s in ok])) if ok else math.nan
    out["rot_rms"] = float(np.sqrt(np.mean(np.array([s.rotation_error_deg for s in ok]) ** 2))) if ok else math.nan
    out["pos_rms_all"] = float(np.sqrt(np.mean(pos ** 2))) if len(pos) else math.nan
    out["rot_rms_all"] = float(np.sqrt(np.mean(rot ** 2))) if len(rot) else math.nan
    out["axis_mean_all"] = float(np.mean(ax)) if len(ax) else math.nan
    return out


def grouped(ev: Evaluation, truths: Mapping[str, Mapping[str, Any]], axis: str) -> dict[str, list[FrameScore]]:
    """Bin label → the evaluation's frames in it, bins in axis order."""
    groups: dict[str, list[FrameScore]] = {}
    for s in ev.frames:
        b = bin_of(axis, truths.get(s.frame, {}))
        if b is not None:
            groups.setdefault(b, []).append(s)
    if axis == "cnr":
        order = [cnr_label(lo, hi) for lo, hi in pairwise(CNR_EDGES)]
        return {b: groups[b] for b in order if b in groups}
    return dict(sorted(groups.items()))


_COLS = (("n", "n", lambda v: f"{v:.0f}"), ("≥4", "ge4", None), ("≥6", "ge6", None), ("8", "ge8", None),
         ("gross", "gross", None), ("pos RMS mm", "pos_rms", lambda v: f"{v:.2f}"),
         ("axis mean mm", "axis_mean", lambda v: f"{v:+.2f}"), ("rot RMS °", "rot_rms", lambda v: f"{v:.2f}"))


def cell(key: str, v: float, fmt) -> str:
    if not math.isfinite(v):
        return "-"
    return fmt(v) if fmt else f"{100 * v:.1f}%"


def axis_table(evaluations: Sequence[Evaluation], truths: Mapping[str, Mapping[str, Any]], axis: str) -> str:
    """One block per method: a row per bin, the figures in columns (RMS and mean over non-gross poses)."""
    lines = [(f"By {'rim CNR' if axis == 'cnr' else 'family'} (pose figures over non-gross poses; "
              f"axis mean = mean error along the optical axis)")]
    for ev in evaluations:
        groups = grouped(ev, truths, axis)
        if not groups:
            lines.append(f"  {ev.method}: no frame's truth has {'rim_cnr' if axis == 'cnr' else 'a family'}")
            continue
        lines.append(f"  {ev.method}")
        lines.append("    " + f"{'bin':<14}" + "".join(f"{h:>13}" for h, _, _ in _COLS))
        for b, scores in [*groups.items(), ("all", list(ev.frames))]:
            st = stats(scores)
            lines.append("    " + f"{b:<14}" + "".join(f"{cell(k, st[k], f):>13}" for _, k, f in _COLS))
        if axis == "cnr":
            hi = [s for s in ev.frames if float(truths.get(s.frame, {}).get("rim_cnr", 0) or 0) >= 3.0]
            st = stats(hi)
            lines.append("    " + f"{'CNR ≥ 3':<14}" + "".join(f"{cell(k, st[k], f):>13}" for _, k, f in _COLS))
    return "\n".join(lines)


def holdout_table(evaluations: Sequence[Evaluation], truths: Mapping[str, Mapping[str, Any]],
                  tuned_on: Sequence[str]) -> str:
    """Leave-one-family-out: per family, its figures against all the others', and whether the
    parameters were tuned on it (``tuned_on``: the families the parameters were tuned on)."""
    lines = [(f"Leave one family out (parameters tuned on: {', '.join(tuned_on) or 'none named'}); "
              "each row: the held-out family, then every other family together")]
    for ev in evaluations:
        groups = grouped(ev, truths, "family")
        lines.append(f"  {ev.method}")
        lines.append("    " + f"{'held out':<16}{'tuned?':>7}" + "".join(f"{h:>9}" for h in
                                                                     ("≥6", "≥6 rest", "gross", "pos", "pos rest",
                                                                      "axis", "rot")))
        for fam, scores in groups.items():
            rest = [s for f, g in groups.items() if f != fam for s in g]
            a, r = stats(scores), stats(rest)
            row = [cell("", a["ge6"], None), cell("", r["ge6"], None), cell("", a["gross"], None),
                   cell("", a["pos_rms"], lambda v: f"{v:.2f}"), cell("", r["pos_rms"], lambda v: f"{v:.2f}"),
                   cell("", a["axis_mean"], lambda v: f"{v:+.2f}"), cell("", a["rot_rms"], lambda v: f"{v:.2f}")]
            lines.append("    " + f"{fam:<16}{'yes' if fam in tuned_on else 'no':>7}" + "".join(f"{c:>9}" for c in row))
        untuned = [s for f, g in groups.items() if f not in tuned_on for s in g]
        st = stats(untuned)
        lines.append("    " + f"{'never tuned on':<16}{'':>7}" + "".join(f"{c:>9}" for c in (
            cell("", st["ge6"], None), "", cell("", st["gross"], None),
            cell("", st["pos_rms"], lambda v: f"{v:.2f}"),
            "", cell("", st["axis_mean"], lambda v: f"{v:+.2f}"), cell("", st["rot_rms"], lambda v: f"{v:.2f}"))))
    return "\n".join(lines)


def cnr_figure(evaluations: Sequence[Evaluation], truths: Mapping[str, Mapping[str, Any]]) -> np.ndarray | None:
    """PNG-ready plot: ≥ 6 centres and gross failures per method against the rim-CNR bins."""
    from .plots import line_chart

    labels: list[str] = []
    series: dict[str, list[float]] = {}
    for ev in evaluations:
        for b in grouped(ev, truths, "cnr"):
            if b not in labels:
                labels.append(b)
    order = [cnr_label(lo, hi) for lo, hi in pairwise(CNR_EDGES)]
    labels.sort(key=order.index)
    if not labels:
        return None
    for ev in evaluations:
        g = grouped(ev, truths, "cnr")
        series[f"{ev.method} >=6"] = [stats(g[b])["ge6"] if b in g else math.nan for b in labels]
        series[f"{ev.method} gross"] = [stats(g[b])["gross"] if b in g else math.nan for b in labels]
    xs = list(range(len(labels)))
    return line_chart("Frames with >= 6 centres and gross failures against rim CNR", xs, series,
                      xlabel="rim contrast-to-noise ratio (bin)", ylabel="share of frames",
                      x_fmt=lambda v: labels[int(v)].replace("≥", ">=").replace("–", "-"), ylim=(0.0, 1.0),
                      hline=(0.95, "95 %"))
