"""Whether two source trees give the same traces, field by field and frame by frame.

A speed change must leave every result as it was. This runs the pipeline of a tree on dataset
folders, as ``ccs-viz eval`` does (plain, as if without depth ``--no-depth``, as if with only
the upper box ``--upper-only``), and digests every field of each frame's trace: status,
failure, reason, crop, every stage image the trace offers (the lazy ones computed by being
read, as the Rerun log reads them), contours, fits, circles, centres, points, pose (R, t,
covariance, robot), reprojection, depth samples, notes, and which stages were timed (not
their times); also where the run read the frame (``reach.run_watched``: a recording keeps
those pixels). Floats are compared to the last bit.

    python tools/same_traces.py compare BASE_TREE NEW_TREE [DATASET ...] [--method robust]

runs each tree in a subprocess of its own (``PYTHONPATH`` set to it) and lists every field that
differs (exit 1), or says the traces are identical (exit 0). ``dump TREE OUT DATASET ...`` writes
one tree's digests (run with ``PYTHONPATH`` set to that tree). Defaults: /work/data/tune13 and
/work/data/held41, both methods.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import pickle
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

DATASETS = ("/work/data/tune13", "/work/data/held41")
VARIANTS = ("plain", "no_depth", "upper_only")


def _feed(h: Any, v: Any) -> None:
    """Feed a value's exact content (type, shape, bits) into the hash h."""
    import numpy as np

    if v is None or isinstance(v, (bool, int, str)):
        h.update(repr((type(v).__name__, v)).encode())
    elif isinstance(v, float):
        h.update(b"f" + v.hex().encode())
    elif isinstance(v, np.ndarray):
        a = np.ascontiguousarray(v)
        h.update(repr(("nd", a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    elif isinstance(v, np.generic):
        _feed(h, np.asarray(v))
    elif isinstance(v, Mapping):
        h.update(b"{")
        for k in sorted(v, key=repr):
            _feed(h, k)
            _feed(h, v[k])
        h.update(b"}")
    elif isinstance(v, (list, tuple)):
        h.update(b"[" if isinstance(v, list) else b"(")
        for x in v:
            _feed(h, x)
        h.update(b"]")
    elif dataclasses.is_dataclass(v):
        h.update(type(v).__name__.encode())
        for f in dataclasses.fields(v):
            h.update(f.name.encode())
            _feed(h, getattr(v, f.name))
    else:
        raise TypeError(f"cannot digest a {type(v).__name__}")


def _digest(v: Any) -> str:
    h = hashlib.sha1()
    _feed(h, v)
    return h.hexdigest()


def trace_digests(tr: Any, reads: Any) -> dict[str, str]:
    """One digest per field of a trace (stage images one each; notes one per key)."""
    out: dict[str, str] = {}
    for f in dataclasses.fields(tr):
        v = getattr(tr, f.name)
        if f.name in ("params", "reads"):
            continue
        if f.name == "timings_ms":
            out["timings_ms.keys"] = _digest(sorted(v))
        elif f.name == "images":
            out["images.keys"] = _digest(sorted(v))
            for k in sorted(v):
                out[f"images.{k}"] = _digest(v[k])
        elif f.name == "notes":
            out["notes.keys"] = _digest(sorted(v))
            for k in sorted(v):
                out[f"notes.{k}"] = _digest(v[k])
        else:
            out[f.name] = _digest(v)
    out["reads"] = _digest(reads)
    return out


def dump(out: Path, datasets: list[str], methods: list[str]) -> None:
    """Every frame's digests under this interpreter's ccs_pose, pickled to out."""
    from ccs_pose.dataset import DatasetError, iter_frames
    from ccs_pose.frame import Rectangles
    from ccs_pose.params import Params
    from ccs_pose.reach import run_watched
    from ccs_viz.threads import set_opencv_threads

    set_opencv_threads()
    result: dict[tuple[str, str, str, str], dict[str, str]] = {}
    for ds in datasets:
        for variant in VARIANTS:
            for method in methods:
                params = Params(method=method)
                n_frames = 0
                # read again for each pass rather than held: a 352-frame set is some 2 GB of images, and
                # the two trees' runs side by side on a shared machine were killed for it
                for name, f in ((n, f) for n, f in iter_frames(Path(ds)) if not isinstance(f, DatasetError)):
                    n_frames += 1
                    if variant == "no_depth":
                        f = dataclasses.replace(f, depth_mm=None)
                    elif variant == "upper_only":
                        f = dataclasses.replace(f, rects=Rectangles(f.rects.upper))
                    tr, reads = run_watched(f, params)
                    result[(Path(ds).name, variant, method, name)] = trace_digests(tr, reads)
        print(f"{ds}: {n_frames} frames x {len(VARIANTS)} variants x {len(methods)} methods", file=sys.stderr)
    with open(out, "wb") as fh:
        pickle.dump(result, fh)


def compare(base: dict, new: dict) -> list[str]:
    """Every (set, variant, method, frame, field) that differs, as lines."""
    diffs = []
    for key in sorted(set(base) | set(new)):
        a, b = base.get(key), new.get(key)
        if a is None or b is None:
            diffs.append(f"{key}: only in {'new' if a is None else 'base'}")
            continue
        for field in sorted(set(a) | set(b)):
            if a.get(field) != b.get(field):
                diffs.append(f"{'/'.join(key)}: {field}")
    return diffs


def _dump_in(tree: str, out: Path, datasets: list[str], methods: list[str]) -> subprocess.Popen:
    """``dump`` in a subprocess whose ``PYTHONPATH`` is the tree (the two trees run side by side)."""
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    return subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "dump", tree, str(out), *datasets,
                             *sum((["--method", m] for m in methods), [])], env=env, cwd=tree)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("tree")
    d.add_argument("out", type=Path)
    d.add_argument("datasets", nargs="+")
    c = sub.add_parser("compare")
    c.add_argument("base")
    c.add_argument("new")
    c.add_argument("datasets", nargs="*", default=list(DATASETS))
    for s in (d, c):
        s.add_argument("--method", action="append", choices=("robust", "thesis"))
    a = ap.parse_args()
    methods = a.method or ["robust", "thesis"]
    if a.cmd == "dump":
        dump(a.out, a.datasets, methods)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        paths = [Path(tmp) / "base.pkl", Path(tmp) / "new.pkl"]
        runs = [_dump_in(tree, path, a.datasets, methods) for tree, path in zip((a.base, a.new), paths)]
        codes = [r.wait() for r in runs]  # both waited for, so neither writes into a removed folder
        if any(codes):
            print(f"same_traces: a tree's run failed (exit codes {codes}; see above)", file=sys.stderr)
            return 2
        base, new = (pickle.loads(p.read_bytes()) for p in paths)
    diffs = compare(base, new)
    for line in diffs[:30]:
        print(line)
    if len(diffs) > 30:
        tally: dict[str, int] = {}
        for line in diffs:
            field = line.rsplit(": ", 1)[-1]
            tally[field] = tally.get(field, 0) + 1
        print("... by field: " + ", ".join(f"{k} {v}" for k, v in sorted(tally.items(), key=lambda kv: -kv[1])))
    print(f"{len(base)} traces compared: " + (f"{len(diffs)} field(s) differ" if diffs else "identical"))
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
