"""``ccs-viz handeye DATASET --json FILE``: the camera → TCP transform from the socket poses
and the robot poses of a robot-driven dataset (``NAME_robot.json`` beside every frame).

The pipeline runs on every frame (or ``--results`` reads the lines of an earlier ``ccs-viz
run``); only frames with a trusted pose (status ``ok``) and a robot pose count. Every method
is run and compared, the chosen one is written with its bootstrap uncertainty, and when the
dataset is simulated (``gt/hand_eye.json``) each method's error from the truth is shown.
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

from ..errors import UserError
from ..options import build_params, params_options


@click.command("handeye")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Where to write the calibration (R, t_mm camera → TCP, its σ, every method).")
@click.option("--results", "results_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Use these result lines (ccs-viz run --out) instead of running the pipeline.")
@click.option("--bootstrap", type=click.IntRange(min=0), default=50, show_default=True,
              help="Bootstrap resamples for the uncertainty (0: none).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the bootstrap.")
@params_options
def handeye(dataset: Path, json_path: Path, results_path: Path | None, bootstrap: int, seed: int,
            method: str | None, params_file: Path | None, overrides: tuple[str, ...]) -> None:
    """Calibrate the camera → TCP transform of DATASET (socket poses against robot poses)."""
    from ccs_pose.dataset import DatasetError, list_names
    from ccs_pose.robot import files
    from ccs_pose.robot import handeye as he
    from ccs_pose.robot.transforms import make

    try:
        names = list_names(dataset)
        results = _read_results(results_path) if results_path else _run(dataset, build_params(method, params_file,
                                                                                              overrides))
        robots = {n: files.read_robot(dataset, n) for n in names}
        truth = None
        if (dataset / files.HAND_EYE_TRUTH).is_file():
            truth = make(*files.read_hand_eye(dataset / files.HAND_EYE_TRUTH))
    except DatasetError as e:
        raise UserError(str(e)) from None
    if not any(robots.values()):
        raise UserError(f"{dataset}: no robot poses (NAME_robot.json beside the frames); "
                        "ccs-viz simulate --trajectory approach writes them")
    samples, skipped = [], {"no trusted pose": 0, "no robot pose": 0}
    for r in results:
        rp = robots.get(r["frame"])
        if r.get("status") != "ok" or "pose" not in r:
            skipped["no trusted pose"] += 1
        elif rp is None:
            skipped["no robot pose"] += 1
        else:
            samples.append(he.Sample(r["frame"], rp.T, make(np.asarray(r["pose"]["R"]), np.asarray(r["pose"]["t_mm"]))))
    try:
        cal = he.calibrate(samples, truth, bootstrap=bootstrap, seed=seed)
    except he.HandEyeError as e:
        raise UserError(f"{dataset}: {e}") from None
    out = {"R": cal.chosen.X[:3, :3].tolist(), "t_mm": cal.chosen.X[:3, 3].tolist(), "method": cal.chosen.method,
           "sigma_mm": cal.sigma_mm, "sigma_deg": cal.sigma_deg,
           "residual_mm": cal.chosen.residual_mm, "residual_deg": cal.chosen.residual_deg,
           "socket_in_base": {"R": cal.chosen.socket_in_base[:3, :3].tolist(),
                              "t_mm": cal.chosen.socket_in_base[:3, 3].tolist()},
           "frames_used": len(samples), "frames_skipped": skipped,
           "methods": [m.to_json() for m in cal.methods], "per_frame": cal.per_frame}
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=1) + "\n")
    click.echo(table(cal, skipped))
    click.echo(f"wrote {json_path}")


def _run(dataset: Path, params) -> list[dict]:
    from ccs_pose.batch import load_frames, run_all

    from ..threads import set_opencv_threads

    set_opencv_threads()
    loaded = load_frames(dataset)
    with click.progressbar(length=len(loaded), label="frames", file=None) as bar:
        return run_all(loaded, params, progress=bar.update)


def _read_results(path: Path) -> list[dict]:
    from ccs_pose.dataset import DatasetError

    out = []
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not readable ({e})") from None
    for k, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            if not isinstance(r, dict) or not isinstance(r.get("frame"), str):
                raise ValueError("not a result line")  # noqa: TRY004 - a parse error, one line
        except ValueError as e:
            raise DatasetError(f"{path}:{k}: {str(e).splitlines()[0]}") from None
        out.append(r)
    return out


def table(cal, skipped: dict[str, int]) -> str:
    """The methods side by side: the fit they are ranked by (1: errors the size the pipeline makes),
    the residual (how still the socket stands in the base frame) and, with a truth, the error."""
    with_truth = cal.methods[0].error_mm is not None
    head = (f"{'method':<11} {'fit':>7} {'residual mm':>11} {'residual °':>10}"
            + (f" {'error mm':>9} {'error °':>8}" if with_truth else ""))
    lines = [f"hand-eye from {len(cal.frames)} frames"
             + "".join(f"; {v} skipped ({k})" for k, v in skipped.items() if v), head]
    for m in cal.methods:
        row = f"{m.method:<11} {m.fit:7.2f} {m.residual_mm:11.2f} {m.residual_deg:10.3f}"
        if with_truth:
            row += f" {m.error_mm:9.2f} {m.error_deg:8.3f}"
        lines.append(row + ("   <- chosen" if m is cal.chosen else ""))
    if cal.sigma_mm is not None:
        lines.append(f"uncertainty (bootstrap): {cal.sigma_mm:.2f} mm, {cal.sigma_deg:.3f}°")
    return "\n".join(lines)
