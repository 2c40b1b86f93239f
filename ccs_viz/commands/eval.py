"""``ccs-viz eval DATASET``: the thesis's chapter 5 on any dataset with ground truth.

Runs the pipeline (or reads result files) and scores it against ``DATASET/gt``: detected
centres per frame, per-circle rates, pose errors per robot axis, gross failures and wrong
correspondences, split by lighting condition. Prints the table (thesis alongside), and
optionally writes a JSON summary, PNG figures and a Rerun recording.

Several methods side by side: ``--method thesis --method robust`` (or
``--compare-methods``), or several ``--results`` files.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click

from ccs_pose.batch import load_frames, load_truths, run_all, with_detections
from ccs_pose.dataset import DatasetError
from ccs_pose.frame import Frame, Rectangles
from ccs_pose.metrics import CorrespondenceTolerance, Evaluation, evaluate
from ccs_pose.params import METHODS

from ..errors import UserError
from ..options import build_params
from ..threads import set_opencv_threads


def read_results(path: Path) -> list[dict[str, Any]]:
    """A result file: one JSON object per line (blank lines skipped)."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as e:
        raise UserError(f"{path}: {e.strerror or e}") from None
    out = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as e:
            raise UserError(f"{path} line {i}: not JSON ({e.msg})") from None
        if not isinstance(obj, dict) or "frame" not in obj or "status" not in obj:
            raise UserError(f"{path} line {i}: not a result (needs 'frame' and 'status')")
        out.append(obj)
    return out


def read_names(path: Path) -> list[str]:
    """Frame names, one per line (blank lines and # comments skipped)."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as e:
        raise UserError(f"{path}: {e.strerror or e}") from None
    names = [ln.split("#", 1)[0].strip() for ln in lines]
    names = [n for n in names if n]
    if not names:
        raise UserError(f"{path}: no frame names")
    return names


def default_led_conditions(conditions: Sequence[str]) -> list[str]:
    """The thesis's 'adequate LED light' subset: conditions named led*, unless --led says otherwise."""
    return [c for c in conditions if c.lower().startswith("led")]


def _method_of(results: list[dict[str, Any]], path: Path) -> str:
    methods = sorted({str(r["method"]) for r in results if r.get("method")})
    return methods[0] if len(methods) == 1 else path.stem


def evaluate_all(dataset: Path, results_files: Sequence[Path], methods: Sequence[str], params_file: Path | None,
                 overrides: Sequence[str], led: Sequence[str], min_centres: int, tol: CorrespondenceTolerance,
                 quiet: bool = False, detected_only: bool = False,
                 only: Sequence[str] | None = None, upper_only: bool = False,
                 no_depth: bool = False) -> list[Evaluation]:
    """One Evaluation per result file or per method run here, all on the same truths.

    ``only``: score just these frame names (e.g. a tuner's validation half). ``upper_only``:
    run on every frame as if the detector had returned only its upper (J1772) box. ``no_depth``:
    as if the camera gave no depth (the distance then comes from the circles' known sizes).
    """
    try:
        truths = load_truths(dataset)
    except DatasetError as e:
        raise UserError(str(e)) from None
    if not truths:
        raise UserError(f"{dataset}: no ground truth (expected {Path(dataset) / 'gt'}/NAME.json)")
    names = None
    if only is not None:
        unknown = sorted(set(only) - set(truths))
        if unknown:
            raise UserError(f"--names: {len(unknown)} frame(s) have no ground truth, e.g. {unknown[0]!r}")
        truths = {n: truths[n] for n in sorted(set(only))}
        names = list(truths)
    if detected_only:
        names = with_detections(dataset, list(truths))
        click.echo(f"--detected-only: {len(names)} of {len(truths)} frames have detector rectangles", err=True)
        truths = {n: truths[n] for n in names}
        if not truths:
            raise UserError(f"{dataset}: no frame has detector rectangles")
    conditions = sorted({str(t.get("condition", "unknown")) for t in truths.values()})
    led_conds = list(led) if led else default_led_conditions(conditions)
    subsets = {"LED": led_conds} if led_conds else {}
    runs: list[tuple[str, list[dict[str, Any]]]] = []
    for path in results_files:
        res = read_results(path)
        if names is not None:
            res = [r for r in res if r["frame"] in truths]
        runs.append((_method_of(res, path), res))
    if not results_files:
        try:
            loaded = load_frames(dataset, names)
        except DatasetError as e:
            raise UserError(str(e)) from None
        if not loaded:
            raise UserError(f"{dataset}: no frames (no NAME.png files); use --results to score a result file")
        if upper_only or no_depth:
            loaded = [(n, f if isinstance(f, DatasetError) else _as_if(f, upper_only, no_depth)) for n, f in loaded]
        set_opencv_threads()
        for m in methods or (None,):
            params = build_params(m, params_file, overrides)
            with click.progressbar(length=len(loaded), label=f"{params.method}", file=_stderr(quiet)) as bar:
                runs.append((params.method, run_all(loaded, params, bar.update)))
    try:
        return [evaluate(res, truths, method=name, min_centres=min_centres, tolerance=tol, subsets=subsets)
                for name, res in runs]
    except (ValueError, KeyError, TypeError) as e:
        raise UserError(f"cannot score: {e}") from None


def _as_if(f: Frame, upper_only: bool, no_depth: bool) -> Frame:
    """The frame as the detector with only its upper box, or a camera without depth, would give it."""
    changes: dict[str, Any] = {}
    if upper_only:
        changes["rects"] = Rectangles(f.rects.upper)
    if no_depth:
        changes["depth_mm"] = None
    return dataclasses.replace(f, **changes)


def _stderr(quiet: bool):
    import sys

    return _Null() if quiet else sys.stderr


class _Null:
    def write(self, *_: object) -> None: ...

    def flush(self) -> None: ...

    def isatty(self) -> bool:
        return False


def write_outputs(dataset: Path, evaluations: list[Evaluation], table: str, json_path: Path | None,
                  out_dir: Path | None, rrd: Path | None) -> list[Path]:
    written = []
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"dataset": str(dataset), "evaluations": [ev.to_json() for ev in evaluations]}
        json_path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
        written.append(json_path)
    if out_dir is None and rrd is None:
        return written
    from ..reports.figures import eval_figures
    from ..reports.plots import save_png

    figures = eval_figures(evaluations)
    if out_dir is not None:
        written += [save_png(out_dir / f"{name}.png", img) for name, img in figures.items()]
        rrd = rrd or out_dir / "eval.rrd"
    from ..reports.stats_log import log_evaluation, stats_recording

    rec = stats_recording(rrd, f"eval {Path(dataset).name}")
    log_evaluation(rec, evaluations, table, figures)
    rec.flush()
    written.append(rrd)
    return written


@click.command("eval")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--results", "results_files", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Score this result file (JSON lines) instead of running the pipeline; repeat for columns.")
@click.option("--method", "methods", multiple=True, type=click.Choice(METHODS),
              help="Method to run (repeatable: one column each). Default: the parameters' method.")
@click.option("--compare-methods", is_flag=True, help="Same as --method thesis --method robust.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Start from parameters saved as JSON.")
@click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE", help="Override one parameter (repeatable).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path), help="Write the summary as JSON.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the PNG figures and eval.rrd.")
@click.option("--rrd", type=click.Path(dir_okay=False, path_type=Path), help="Rerun recording (default OUT/eval.rrd).")
@click.option("--min-centres-for-pose-stats", "min_centres", type=click.IntRange(4, 8), default=6, show_default=True,
              help="Pose statistics over poses from at least this many centres (also given over all poses).")
@click.option("--led", multiple=True, metavar="CONDITION",
              help="Conditions forming the 'adequate LED light' subset (repeatable). Default: those named led*.")
@click.option("--tolerance-px", type=click.FloatRange(min=0), default=3.0, show_default=True,
              help="A classified circle farther than this from its id's true projection is a wrong correspondence...")
@click.option("--tolerance-radius", type=click.FloatRange(min=0), default=0.25, show_default=True,
              help="... or farther than this fraction of its fitted radius, whichever is larger.")
@click.option("--names", "names_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Score only the frames named in this file, one per line (e.g. tune's validation.txt).")
@click.option("--detected-only", is_flag=True,
              help="Only frames with detector rectangles (the thesis scored only those).")
@click.option("--upper-only", is_flag=True,
              help="Drop every frame's lower (DC) box first: the detector's one-rectangle case.")
@click.option("--no-depth", is_flag=True,
              help="Drop every frame's depth first: a camera without depth (the distance from the circles' sizes).")
@click.option("--by", "axes", multiple=True, type=click.Choice(["cnr", "family"]),
              help="Also a table along the truth's rim CNR or variation family (repeatable); with --out, "
                   "cnr also writes by_cnr.png (>= 6 centres and gross against CNR) and the ideal observer's "
                   "bound (which circles one frame shows at all, per condition and CNR bin).")
@click.option("--tuned-on", "tuned_on", default="", metavar="FAMILIES",
              help="Comma-separated families the parameters were tuned on: adds the leave-one-family-out "
                   "table (each family against the rest, and all the never-tuned-on families together).")
@click.option("--no-thesis", is_flag=True, help="Leave out the thesis's published numbers.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def eval_cmd(dataset: Path, results_files: tuple[Path, ...], methods: tuple[str, ...], compare_methods: bool,
             params_file: Path | None, overrides: tuple[str, ...], json_path: Path | None, out_dir: Path | None,
             rrd: Path | None, min_centres: int, led: tuple[str, ...], tolerance_px: float, tolerance_radius: float,
             names_file: Path | None, detected_only: bool, upper_only: bool, no_depth: bool,
             axes: tuple[str, ...], tuned_on: str, no_thesis: bool, quiet: bool) -> None:
    """Score results on DATASET against DATASET/gt, as the thesis's chapter 5."""
    from ..reports.tables import format_evaluation

    if results_files and (methods or compare_methods or overrides or params_file or upper_only or no_depth):
        raise UserError("--results scores existing results; it cannot be combined with "
                        "--method/--set/--params/--upper-only/--no-depth")
    if compare_methods:
        methods = tuple(dict.fromkeys((*methods, "thesis", "robust")))
    evaluations = evaluate_all(dataset, results_files, methods, params_file, overrides, led, min_centres,
                               CorrespondenceTolerance(tolerance_px, tolerance_radius), quiet, detected_only,
                               read_names(names_file) if names_file else None, upper_only, no_depth)
    table = format_evaluation(evaluations, show_thesis=not no_thesis)
    tuned = [f.strip() for f in tuned_on.split(",") if f.strip()]
    if axes or tuned:
        table += "\n" + _axis_tables(dataset, evaluations, axes, tuned, out_dir)
    click.echo(f"{dataset}: {evaluations[0].overall.n_frames} frames with ground truth")
    click.echo(table)
    for p in write_outputs(dataset, evaluations, table, json_path, out_dir, rrd):
        click.echo(f"wrote {p}")


def _axis_tables(dataset: Path, evaluations: list[Evaluation], axes: Sequence[str], tuned: Sequence[str],
                 out_dir: Path | None) -> str:
    """The --by tables and the leave-one-family-out table (and by_cnr.png into OUT)."""
    from ..reports import axes as A

    try:
        truths = load_truths(dataset)
    except DatasetError as e:
        raise UserError(str(e)) from None
    parts = [A.axis_table(evaluations, truths, a) for a in dict.fromkeys(axes)]
    if tuned:
        parts.append(A.holdout_table(evaluations, truths, tuned))
    if "cnr" in axes:
        from ccs_pose.params import Params

        from ..reports.bound import bound_table, frame_steps

        parts.append(bound_table(evaluations, truths, frame_steps(dataset, truths, Params().dark_smoothed_contrast)))
    if "cnr" in axes and out_dir is not None:
        img = A.cnr_figure(evaluations, truths)
        if img is not None:
            from ..reports.plots import save_png

            click.echo(f"wrote {save_png(out_dir / 'by_cnr.png', img)}")
    return "\n".join(parts)
