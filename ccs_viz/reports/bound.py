"""``ccs-viz eval --by cnr``: the ideal observer's bound beside what each method found.

For every frame with ground truth, ``ccs_pose.visibility`` reads each circle's rim (or, for a
sleeve, its pin's blob) on its true ellipse, with no search: a circle whose step stands
``IDEAL_SIGMAS`` noise σ clear is there to be seen in that one frame. Per lighting condition
and rim-CNR bin the table gives the share of frames whose eight PnP centres are all visible
(what all 8 can reach from a single frame), each method's all 8 over all frames and over
those frames only, and each circle's visible share: where a method falls short of the bound
the method is at fault, where the bound itself is low the frame is.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import pairwise
from pathlib import Path
from typing import Any

from ccs_pose.metrics import Evaluation

from .axes import CNR_EDGES, bin_of, cnr_label


def frame_steps(dataset: Path, truths: Mapping[str, Mapping[str, Any]], dark_smoothed_contrast: float
                ) -> dict[str, dict[int, float]]:
    """Frame name → circle id → its step on its true ellipse (noise σ); a frame whose image cannot
    be read, or whose truth lacks the pose or the boxes, is left out."""
    import cv2

    from ccs_pose.dataset import DatasetError, _image_path, read_image
    from ccs_pose.visibility import circle_steps

    out = {}
    for name, t in truths.items():
        if not all(k in t for k in ("R", "t_mm", "K", "rects_exact")):
            continue
        try:
            gray = cv2.cvtColor(read_image(_image_path(Path(dataset), name)), cv2.COLOR_BGR2GRAY)
        except DatasetError:
            continue
        out[name] = circle_steps(gray, t, dark_smoothed_contrast)
    return out


def bound_table(evaluations: Sequence[Evaluation], truths: Mapping[str, Mapping[str, Any]],
                steps: Mapping[str, Mapping[int, float]]) -> str:
    """Per condition and per rim-CNR bin: the ideal observer's all 8, ≥ 6, ≥ 4, each method's all 8
    (over all frames / over the frames the bound gives all 8), and the per-circle visible shares."""
    from ccs_pose.model import CIRCLE_IDS
    from ccs_pose.visibility import IDEAL_SIGMAS, pnp_visible, summary

    if not steps:
        return "Ideal observer: no frame with a truth pose, boxes and a readable image"
    groups: dict[str, list[str]] = {}
    for name in steps:
        t = truths[name]
        groups.setdefault(f"{t.get('condition', 'unknown')}", []).append(name)
    conds = sorted(groups)
    by_cnr: dict[str, list[str]] = {}
    for name in steps:
        b = bin_of("cnr", truths[name])
        if b is not None:
            by_cnr.setdefault(f"CNR {b}", []).append(name)
    order = [f"CNR {cnr_label(lo, hi)}" for lo, hi in pairwise(CNR_EDGES)]
    rows = [(c, groups[c]) for c in conds] + [(b, by_cnr[b]) for b in order if b in by_cnr] + [("all", list(steps))]
    full = {n: sum(pnp_visible(s)) == 8 for n, s in steps.items()}
    score = {ev.method: {s.frame: s.n_centres for s in ev.frames} for ev in evaluations}
    head = f"{'':<14}{'n':>5}{'ideal 8':>9}{'≥6':>7}{'≥4':>7}"
    for m in score:
        head += f"{m + ' 8':>13}{'of ideal 8':>11}"
    lines = [f"Ideal observer, one frame (each circle's step on its true ellipse, no search; visible at "
             f"≥ {IDEAL_SIGMAS:g} σ, one-sided false alarm 1.35e-3 a circle)", "  " + head]
    for label, names in rows:
        sm = summary([steps[n] for n in names])
        line = f"{label:<14}{len(names):>5}{_pct(sm['all8']):>9}{_pct(sm['ge6']):>7}{_pct(sm['ge4']):>7}"
        ideal = [n for n in names if full[n]]
        for got in score.values():
            scored = [n for n in names if n in got]
            line += f"{_pct(_share(scored, got)):>13}{_pct(_share([n for n in ideal if n in got], got)):>11}"
        lines.append("  " + line)
    lines.append("  per circle, share ideal-visible:")
    lines.append("  " + f"{'':<14}" + "".join(f"{c:>6}" for c in CIRCLE_IDS))
    for label, names in rows:
        sm = summary([steps[n] for n in names])
        lines.append("  " + f"{label:<14}" + "".join(f"{_pct(sm[f'c{c}'], 0):>6}" for c in CIRCLE_IDS))
    return "\n".join(lines)


def _share(names: Sequence[str], centres: Mapping[str, int]) -> float:
    return sum(centres[n] == 8 for n in names) / len(names) if names else float("nan")


def _pct(v: float, digits: int = 1) -> str:
    return "-" if v != v else f"{100 * v:.{digits}f}%"
