"""``ccs-viz run DATASET --out results.jsonl``: the pipeline over a dataset folder.

One JSON line per frame in name order (the result contract of docs/data-format.md), written and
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
@click.option("--hand-eye", "hand_eye_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Camera → TCP calibration (ccs-viz handeye --json): add the socket in the robot's base frame "
                   "(base: R, t_mm) from each frame's NAME_robot.json.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def run(dataset: Path, out_path: Path, method: str | None, params_file: Path | None, overrides: tuple[str, ...],
        hand_eye_path: Path | None, quiet: bool) -> None:
    """Run the pipeline on every frame of DATASET and write one JSON line per frame."""
    params = build_params(method, params_file, overrides)
    add_base = _base_adder(dataset, hand_eye_path)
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
                if add_base is not None:
                    add_base(res)
                res["version"] = __version__
                out.write(json.dumps(res) + "\n")
                out.flush()
                results.append(res)
    except DatasetError as e:  # calibration went missing mid-run
        raise UserError(str(e)) from None
    click.echo(summary_table(results, params.method), err=False)
    if add_base is not None:
        click.echo(base_summary(results))
    click.echo(f"wrote {len(results)} lines to {out_path}")


def _base_adder(dataset: Path, hand_eye_path: Path | None):
    """A function that adds ``base`` (socket → robot base) to a result, or None without ``--hand-eye``.

    A frame whose robot file is missing or corrupt gets ``base: null`` and ``base_reason``.
    """
    if hand_eye_path is None:
        return None
    from ccs_pose.robot import files
    from ccs_pose.robot.base import base_entry
    from ccs_pose.robot.transforms import make

    try:
        X = make(*files.read_hand_eye(hand_eye_path))
    except DatasetError as e:
        raise UserError(str(e)) from None

    def add(res: dict) -> None:
        try:
            rp = files.read_robot(dataset, res["frame"])
        except DatasetError as e:
            res["base"], res["base_reason"] = None, str(e)
            return
        res["base"] = base_entry(res, None if rp is None else rp.T, X)
        if res["base"] is None:
            res["base_reason"] = "no robot pose" if rp is None else "no trusted pose"

    return add


def base_summary(results: list[dict]) -> str:
    """Where the socket stands in the base frame, and how still (it must not move while the arm does)."""
    import numpy as np

    pts = np.array([r["base"]["t_mm"] for r in results if r.get("base")])
    if not len(pts):
        return "socket in the base frame: no frame with both a trusted pose and a robot pose"
    mean = pts.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1))))
    return (f"socket in the base frame: {len(pts)} frames, at ({mean[0]:.1f}, {mean[1]:.1f}, {mean[2]:.1f}) mm, "
            f"{rms:.2f} mm RMS about it")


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
