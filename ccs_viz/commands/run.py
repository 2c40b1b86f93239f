"""``ccs-viz run DATASET --out results.jsonl``: the pipeline over a dataset folder.

One JSON line per frame in name order (DATASET.md's result contract), written and
flushed as each frame finishes so an interrupted run keeps every finished frame. A
frame whose files are missing or corrupt gets an ``error`` line and the run goes on.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import click

from ccs_pose import __version__
from ccs_pose.batch import run_one
from ccs_pose.dataset import DatasetError, iter_frames, list_names

from ..errors import UserError
from ..options import build_params, params_options
from ..threads import set_opencv_threads


@click.command("run")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--out", "out_path", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Result file (JSON lines), one line per frame.")
@params_options
@click.option("--quiet", is_flag=True, help="No progress bar.")
def run(dataset: Path, out_path: Path, method: str | None, params_file: Path | None, overrides: tuple[str, ...],
        quiet: bool) -> None:
    """Run the pipeline on every frame of DATASET and write one JSON line per frame."""
    params = build_params(method, params_file, overrides)
    set_opencv_threads()
    try:
        names = list_names(dataset)
        frames = iter_frames(dataset)
        next_item = iter(frames)
    except DatasetError as e:
        raise UserError(str(e)) from None
    if not names:
        raise UserError(f"{dataset}: no frames (no NAME.png files)")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    results = []
    try:
        with open(out_path, "w") as out, click.progressbar(next_item, length=len(names), label="frames",
                                                           file=None if not quiet else _Null()) as bar:
            for name, item in bar:
                res = run_one(name, item, params)
                res["version"] = __version__
                out.write(json.dumps(res) + "\n")
                out.flush()
                results.append(res)
    except DatasetError as e:  # calibration went missing mid-run
        raise UserError(str(e)) from None
    click.echo(summary_table(results, params.method), err=False)
    click.echo(f"wrote {len(results)} lines to {out_path}")


class _Null:
    def write(self, *_: object) -> None: ...

    def flush(self) -> None: ...

    def isatty(self) -> bool:
        return False


def summary_table(results: list[dict], method: str) -> str:
    """Frames, centre thresholds and failures by reason, as a small aligned table."""
    n = len(results)
    pts = [r.get("n_points", 0) for r in results]

    def share(k: int) -> str:
        c = sum(p >= k for p in pts)
        return f"{c:5d}  {100.0 * c / n:5.1f} %" if n else "    0      - "

    lines = [f"method {method}: {n} frames",
             f"  >= 4 centres {share(4)}", f"  >= 6 centres {share(6)}", f"  all 8         {share(8)}",
             f"  pose ok       {sum(r['status'] == 'ok' for r in results):5d}"]
    fails = Counter(r.get("failure") or r["status"] for r in results if r["status"] != "ok")
    if fails:
        lines.append("  failures:")
        lines += [f"    {k:<18} {v:5d}" for k, v in fails.most_common()]
    return "\n".join(lines)
