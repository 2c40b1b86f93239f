"""What changed between two runs, frame by frame, read off their per-frame results.

Two runs **agree** on a frame when all of these hold:

* same ``status`` and ``failure`` code;
* the same PnP centres (indices 0..7) and the same classified circle ids;
* every classified circle's centre within ``tol_px`` (default 1e-6 px);
* when both have a pose: translation within ``tol_mm`` (default 1e-6 mm) and rotation
  within ``tol_deg`` (default 1e-6°, the geodesic angle between the two rotations).

Timings never count. Frames are matched by their position on the ``frame`` timeline; a
frame present in only one run is a difference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class AgreementTolerance:
    """How far two runs' results may differ on a frame and still agree (``tol_mm``, ``tol_deg``, ``tol_px``)."""

    mm: float = 1e-6
    deg: float = 1e-6
    px: float = 1e-6


@dataclass
class FrameDiff:
    seq: int
    a: dict[str, Any] | None
    b: dict[str, Any] | None
    changes: list[str] = field(default_factory=list)
    dt_mm: float | None = None
    dr_deg: float | None = None

    @property
    def agree(self) -> bool:
        return not self.changes

    @property
    def name(self) -> str:
        return str((self.a or self.b or {}).get("frame", "?"))


def diff_frame(seq: int, a: dict[str, Any] | None, b: dict[str, Any] | None,
               tol: AgreementTolerance = AgreementTolerance()) -> FrameDiff:
    d = FrameDiff(seq, a, b)
    if a is None or b is None:
        d.changes.append("only in " + ("B" if a is None else "A"))
        return d
    for key in ("status", "failure"):
        if a.get(key) != b.get(key):
            d.changes.append(f"{key} {a.get(key)} → {b.get(key)}")
    if sorted(a.get("centres", [])) != sorted(b.get("centres", [])):
        d.changes.append(f"centres {_list(a.get('centres', []))} → {_list(b.get('centres', []))}")
    ca, cb = a.get("circles", {}), b.get("circles", {})
    if set(ca) != set(cb):
        d.changes.append(f"circles {_ids(ca)} → {_ids(cb)}")
    else:
        moved = [k for k in ca if _dist(ca[k].get("center"), cb[k].get("center")) > tol.px]
        if moved:
            d.changes.append(f"circle centres moved: {', '.join(sorted(moved, key=int))}")
    pa, pb = a.get("pose"), b.get("pose")
    if pa is not None and pb is not None:
        d.dt_mm = float(np.linalg.norm(np.subtract(pa["t_mm"], pb["t_mm"])))
        d.dr_deg = rotation_difference_deg(np.asarray(pa["R"]), np.asarray(pb["R"]))
        if d.dt_mm > tol.mm:
            d.changes.append(f"position moved {d.dt_mm:.3g} mm")
        if d.dr_deg > tol.deg:
            d.changes.append(f"rotation moved {d.dr_deg:.3g}°")
    elif (pa is None) != (pb is None):
        d.changes.append("pose " + ("gained" if pa is None else "lost"))
    return d


def _list(xs: list[int]) -> str:
    return ",".join(str(x) for x in sorted(xs)) or "-"


def rotation_difference_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle between two rotations, accurate near zero.

    ``acos((tr(RaᵀRb) - 1) / 2)`` cannot resolve angles below ~1e-6° (acos is flat at 1);
    ``‖Ra − Rb‖_F = 2√2 sin(θ/2)`` can, so identical poses give exactly 0.
    """
    s = np.linalg.norm(np.asarray(Ra, np.float64) - np.asarray(Rb, np.float64)) / (2.0 * np.sqrt(2.0))
    return float(np.degrees(2.0 * np.arcsin(min(1.0, s))))


def _ids(circles: dict[str, Any]) -> str:
    return ",".join(sorted(circles, key=int)) or "-"


def _dist(p: Any, q: Any) -> float:
    if p is None or q is None:
        return 0.0 if p is q else float("inf")
    return float(np.hypot(p[0] - q[0], p[1] - q[1]))


def diff_runs(a: dict[int, dict[str, Any]], b: dict[int, dict[str, Any]],
              tol: AgreementTolerance = AgreementTolerance()) -> list[FrameDiff]:
    """One FrameDiff per frame of either run: differing frames first, each group in frame order."""
    diffs = [diff_frame(s, a.get(s), b.get(s), tol) for s in sorted(set(a) | set(b))]
    return [d for d in diffs if not d.agree] + [d for d in diffs if d.agree]


def table(diffs: list[FrameDiff], limit: int | None = None) -> str:
    """An aligned text table; ``limit`` rows at most (the differing ones come first)."""
    head = ("frame", "name", "status A → B", "centres A → B", "Δt mm", "ΔR °", "changed")
    rows = []
    for d in diffs[:limit] if limit is not None else diffs:
        sa, sb = (d.a or {}).get("status", "-"), (d.b or {}).get("status", "-")
        na, nb = (d.a or {}).get("n_points", "-"), (d.b or {}).get("n_points", "-")
        rows.append((str(d.seq), d.name, f"{sa} → {sb}", f"{na} → {nb}",
                     "-" if d.dt_mm is None else f"{d.dt_mm:.2e}", "-" if d.dr_deg is None else f"{d.dr_deg:.2e}",
                     "; ".join(d.changes) or "agree"))
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def fmt(r: tuple[str, ...]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()

    out = [fmt(head), fmt(tuple("-" * w for w in widths)), *(fmt(r) for r in rows)]
    if limit is not None and len(diffs) > limit:
        out.append(f"... {len(diffs) - limit} more (--all shows every frame)")
    return "\n".join(out)


def summary(diffs: list[FrameDiff]) -> str:
    n_diff = sum(not d.agree for d in diffs)
    return (f"{len(diffs)} frames: {n_diff} differ, {len(diffs) - n_diff} agree"
            + ("" if n_diff else " - the runs agree"))
