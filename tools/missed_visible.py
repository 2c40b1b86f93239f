"""The circles one frame shows (the ideal observer, ``ccs_pose.visibility``) that the robust method missed, and why.

``ccs-viz eval --by cnr`` gives the shares; this lists the frames. For every frame of a dataset with
ground truth it runs the pipeline (the parameters' defaults, or ``--set NAME=VALUE``), reads each
circle's step on its true ellipse as the ideal observer does, and for each of the eight PnP centres
visible there but not among the classified circles prints the crop's darkness class (dark,
smoothed, dim 2-6 σ, clear), each missed circle's ideal step and what the trace's notes say of it
(the edge measurement's gates, the faint rim's search), and the frame's status and wrong ids:

    python tools/missed_visible.py DATASET [--set NAME=VALUE ...] [--jsonl OUT]

``--jsonl`` also writes one line a frame (its steps, centres, notes), to compare two runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any


def crop_class(d: dict[str, Any] | None) -> str:
    """The darkness class of a trace's ``darkness`` note, as the robust method's rules read it."""
    from ccs_pose.darkness import CLEAN_CNR, DARK_CNR

    if d is None:
        return "none"
    if d["cnr"] < DARK_CNR or (d.get("smoothed") and not d.get("floored")):
        return "dark"
    if d.get("floored"):
        return "smoothed"
    return "clear" if d["cnr"] >= CLEAN_CNR else "dim"


def frame_record(name: str, frame: Any, truth: dict[str, Any], p: Any) -> dict[str, Any]:
    """One frame run and read against its truth (see the module)."""
    import cv2

    from ccs_pose import run
    from ccs_pose.metrics import score_frame
    from ccs_pose.visibility import circle_steps, pnp_visible

    gray = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY) if frame.image.ndim == 3 else frame.image
    steps = circle_steps(gray, truth, p.dark_smoothed_contrast)
    tr = run(frame, p)
    sc = score_frame(tr.to_result(), truth, name)
    return {"name": name, "family": truth.get("family"), "condition": truth.get("condition"),
            "rim_cnr": truth.get("rim_cnr"), "status": tr.status, "reason": tr.reason,
            "visible": pnp_visible(steps), "centres": list(sc.centres), "wrong": sc.wrong,
            "steps": {str(k): round(v, 2) for k, v in steps.items()},
            "darkness": tr.notes.get("darkness"), "edges": tr.notes.get("edges") or {},
            "dropped": tr.notes.get("dropped_outliers") or []}


def missed(rec: dict[str, Any]) -> list[int]:
    """The PnP centres (0..7) visible to the ideal observer that the method did not classify."""
    return [k for k, v in enumerate(rec["visible"]) if v and k not in rec["centres"]]


def describe(rec: dict[str, Any]) -> str:
    """One line: the frame, its class, and each missed circle's ideal step and notes."""
    from ccs_pose.model import CENTRE_SOURCES

    parts = []
    for k in missed(rec):
        for cid in CENTRE_SOURCES[k]:
            notes = {key: v for key, v in rec["edges"].items() if key.split()[0] == str(cid)}
            drop = " dropped as an outlier" if cid in rec["dropped"] else ""
            parts.append(f"{cid}: ideal {rec['steps'].get(str(cid), '-')} σ{drop} {notes}")
    d = rec["darkness"] or {}
    return (f"{rec['name']} {rec['family']} {rec['condition']} {crop_class(rec['darkness'])} (crop CNR "
            f"{d.get('cnr', '-')}, rim CNR {rec['rim_cnr']}) {rec['status']} wrong {rec['wrong']}: " + "; ".join(parts))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--jsonl", type=Path)
    args = ap.parse_args(argv)
    from ccs_pose.dataset import iter_frames
    from ccs_pose.params import Params

    try:
        p = Params().with_overrides(args.sets)
    except ValueError as e:
        print(f"missed_visible: error: {e}", file=sys.stderr)
        return 2
    out = args.jsonl.open("w") if args.jsonl else None
    seen, full = Counter(), Counter()
    for name, frame in iter_frames(args.dataset):
        gt = args.dataset / "gt" / f"{name}.json"
        if isinstance(frame, Exception) or not gt.is_file():
            continue
        rec = frame_record(name, frame, json.loads(gt.read_text()), p)
        if out is not None:
            out.write(json.dumps(rec, default=str) + "\n")
        if all(rec["visible"]):
            c = crop_class(rec["darkness"])
            seen[c] += 1
            full[c] += len(rec["centres"]) == 8
        if missed(rec):
            print(describe(rec))
    for c in sorted(seen):
        print(f"{c}: all 8 visible on {seen[c]} frames, all 8 found on {full[c]} ({100 * full[c] / seen[c]:.1f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
