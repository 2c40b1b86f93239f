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


def kind_of(position_mm: float, rotation_deg: float, bad_mm: float, bad_deg: float) -> str:
    """gross, bad or good, by the larger of the two errors against its limit."""
    if position_mm > GROSS_MM or rotation_deg > GROSS_DEG:
        return "gross"
    return "bad" if position_mm > bad_mm or rotation_deg > bad_deg else "good"


def judge_frames(loaded: Iterable[tuple[str, Any]], truths: Mapping[str, Mapping[str, Any]], params: Any,
                 bad_mm: float, bad_deg: float) -> list[Judged]:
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
                          "" if trusted else str(tr.reason or "")))
    return out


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
def bench_trust(dataset: Path, no_depth: bool, upper_only: bool, overrides: Sequence[str], bad_mm: float,
                bad_deg: float, by: Sequence[str], lists: Sequence[str], only_condition: str | None) -> None:
    """Trusted and untrusted poses against good, bad and gross ones, by condition."""
    from ccs_pose.batch import load_frames, load_truths

    from ..commands.eval import _as_if
    from ..options import build_params

    params = build_params("robust", None, overrides)
    truths = load_truths(dataset)
    loaded = [(n, f if not hasattr(f, "rects") else _as_if(f, upper_only, no_depth))
              for n, f in load_frames(dataset)]
    rows = judge_frames(loaded, truths, params, bad_mm, bad_deg)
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
