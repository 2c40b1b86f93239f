"""``ccs-viz bench stack``: temporal averaging of the crop on a still, dark socket.

A simulated still sequence (``simulate --trajectory still``: holds of 30 frames at one pose,
each frame its own noise) at the dark lighting, boxes on every frame, run through the live
loop (``recording.recorder.record``, tracker and stacker as a live session has them) once
with each frame alone (``stack_frames=1``) and once stacked; each run is scored against the
truth, and the stacked run is run a second time to show it reproduces itself exactly (what
a replay of its recording does). Beside them, the ideal observer's bound
(``ccs_pose.visibility``) on each frame alone and on the mean of the still frames a stack holds.

``--trajectory approach`` runs a robot's approaches instead (a socket that moves all the time,
slowly where an approach starts and ends), ``--trajectory drift`` holds that alternate with slow
drifts (``DRIFT_MM`` a frame sideways, a camera creeping or a car settling on its springs): what
stacking risks where the socket does not stand still, the frames with a wrong correspondence and
the position error against each frame alone, on the frames that move and on those that stand.

``--condition`` sets the lighting (dark by default; led, daylight, glare: lit crops, whose gray is
never averaged but whose depth is, ``Params.stack_depth``). Every run also gets its orientation
error split about the socket's axes (whole angle, roll about the face normal, tilt) with the
position error, on the frames every run posed, and the tilt error over the σ the pose claims for
it (1 when the claim is honest, below 1 when it is too modest, above when too confident).
``--condition`` and ``--family`` also take comma-separated lists, or ``all`` (with ``--trajectory still``:
the holds cycle through them, each a scene of its own), and every run ends with issue 19's targets
(``target_table``) for each frame alone, stacked, and stacked at a full stack, with a table by family
when there are several: the targets as the live loop, which stacks a still socket's frames, meets them.
``--compare-depth`` adds the stacked run with ``stack_depth=0`` (the gray stack alone) beside it;
``--fixed-depth`` gives every frame of a hold its first frame's depth map (a camera whose depth
noise repeats on a static scene, as a stereo matcher's does), where the mean depth gains nothing
and must claim nothing.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from pathlib import Path

import click

HOLD = 30
"""Frames of each hold and of each drift (``--trajectory drift``), as ``simulate --trajectory still`` holds."""
DRIFT_MM = 0.2
"""The drift's speed, mm a frame (6 mm/s at 30 frames/s): at 300 mm about half a pixel a frame,
within the still test's noise allowance on one frame, a bore's radius in some 20 frames."""


@click.command("stack")
@click.option("--frames", "n", type=click.IntRange(min=2), default=120, show_default=True,
              help="Frames (holds of 30 at one pose).")
@click.option("--seed", type=int, default=5, show_default=True)
@click.option("--stack-frames", type=click.IntRange(min=2, max=64), default=8, show_default=True,
              help="Frames averaged when still (the parameter stack_frames).")
@click.option("--family", default="default", show_default=True,
              help="Variation family of the frames; comma-separated, or 'all', with --trajectory still: the "
                   "holds cycle through them, each family through every condition.")
@click.option("--trajectory", type=click.Choice(["still", "approach", "drift"]), default="still",
              show_default=True, help="Holds of 30 frames at one pose, a robot's approaches (always moving), or "
              "holds and slow drifts in turn.")
@click.option("--dataset", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
              help="Run this sequence (frames in name order) instead of simulating one.")
@click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE",
              help="Override one parameter in both runs (repeatable); stack_frames is the option's.")
@click.option("--condition", default="dark", show_default=True,
              help="The frames' lighting (simulated sequences): dark, led, daylight or glare; comma-separated, or "
                   "'all', with --trajectory still (a hold is one lighting).")
@click.option("--compare-depth", is_flag=True, help="Also run stacked with stack_depth=0 (the gray stack alone).")
@click.option("--fixed-depth", is_flag=True,
              help="Every frame of a hold carries its first frame's depth map (the depth noise repeats).")
def bench_stack(n: int, seed: int, stack_frames: int, family: str, trajectory: str, dataset: Path | None,
                overrides: tuple[str, ...] = (), condition: str = "dark", compare_depth: bool = False,
                fixed_depth: bool = False) -> None:
    """Each frame alone against the crop averaged while still: centres, poses, gross, ms a frame."""
    import dataclasses

    from ccs_pose.sim import simulate_dataset

    from ..options import build_params

    base = build_params("robust", None, overrides)
    if fixed_depth and dataset is not None:
        raise click.UsageError("--fixed-depth rewrites a simulated sequence's depth: not with --dataset")
    from ccs_pose.sim.lighting import CONDITIONS
    from ccs_pose.sim.variants import FAMILIES

    conditions = _choices(condition, CONDITIONS, CONDITIONS, "--condition")
    families = _choices(family, tuple(f for f in FAMILIES if f not in HELD_APART), tuple(FAMILIES), "--family")
    if trajectory != "still" and len(conditions) * len(families) > 1:
        raise click.UsageError("several conditions or families only with --trajectory still (a hold is one scene)")

    with tempfile.TemporaryDirectory(prefix="ccs-bench-stack-") as tmp:
        folder = dataset
        if folder is None:
            folder = Path(tmp) / "still"
            if trajectory == "drift":
                drift_dataset(folder, n, seed, families[0], condition=conditions[0])
            else:
                simulate_dataset(folder, n, seed, conditions=conditions, trajectory=trajectory, boxes_always=True,
                                 families=families)
            if fixed_depth:
                repeat_hold_depth(folder)
        alone = _run(folder, 1, base)
        stacked = _run(folder, stack_frames, base)
        again = _run(folder, stack_frames, base)
        gray_only = _run(folder, stack_frames, dataclasses.replace(base, stack_depth=0)) if compare_depth else None
        steps = {k: _bound_steps(folder, k) for k in (1, stack_frames)}
        phase = _hold_positions(folder)
        truths = _truths(folder)
    runs = {"alone": alone, f"stacked {stack_frames}": stacked}
    if gray_only is not None:
        runs[f"stacked {stack_frames}, depth off"] = gray_only
    for label, (ev, ms, *_) in runs.items():
        click.echo(f"{label:>12}: {_line(ev.overall)}  median {ms:.2f} ms/frame")
    _rotation_lines(runs, truths, phase, stack_frames)
    for k, st in steps.items():
        b = summary(st)
        click.echo(f"ideal observer, {'each frame alone' if k == 1 else f'the mean of the last {k} still frames'}: "
                   f"all 8 visible on {100 * b['all8']:5.1f} %  >= 6 {100 * b['ge6']:5.1f} %  "
                   f"shroud {100 * b['c10']:5.1f} %")
    # the frames while a hold's stack builds up (its first stack_frames - 1) against those at a full stack
    names = sorted(phase)
    for label, pick in ((f"frames 1-{stack_frames - 1} of a hold", lambda i: i < stack_frames - 1),
                        (f"frames {stack_frames}+ of a hold", lambda i: i >= stack_frames - 1)):
        part = [n for n in names if pick(phase[n])]
        if not part:
            continue
        ev = _evaluate(stacked[2], truths, part)
        b = summary([st for n, st in zip(names, steps[stack_frames]) if pick(phase[n])])
        click.echo(f"{label}, stacked: {_line(ev.overall)}  (bound: all 8 {100 * b['all8']:5.1f} %)")
        click.echo(f"{label}, alone:   {_line(_evaluate(alone[2], truths, part).overall)}")
    moving = [n for i, n in enumerate(names) if i and not _same_pose(truths[n], truths[names[i - 1]])]
    if len(moving) > len(names) // 10:  # frames whose socket moved since the frame before
        for label, res in (("stacked", stacked), ("alone", alone)):
            click.echo(f"frames that moved, {label}: {_line(_evaluate(res[2], truths, moving).overall)}")
    same = _untimed(stacked[2]) == _untimed(again[2])
    click.echo(f"stacked run reproduced exactly by a second run: {'yes' if same else 'NO'}")
    full = [n for n in names if phase[n] >= stack_frames - 1]
    click.echo(target_table({"alone": alone[0], f"stacked {stack_frames}": stacked[0],
                             f"stacked, place {stack_frames}+": _evaluate(stacked[2], truths, full)}, truths))
    for label, res in runs.items():
        click.echo(f"tracked pose, {label:>12}: {_tracked_line(res[2], truths, names)}")
    if len({t.get("family") for t in truths.values()}) > 1:
        from ..reports.axes import axis_table

        click.echo(axis_table([dataclasses.replace(alone[0], method="alone"),
                               dataclasses.replace(stacked[0], method=f"stacked {stack_frames}")], truths, "family"))


HELD_APART = ("distortion",)
"""The families ``--family all`` leaves out: ``distortion``'s frames carry their own lens, which a held
sequence of one camera would not change hold to hold."""
TARGETS = (("≥ 6 centres ≥ 98 %", "ge6", lambda v: v >= 0.98), ("≥ 4 centres ≥ 99.5 %", "ge4", lambda v: v >= 0.995),
           ("all 8 ≥ 85 %", "ge8", lambda v: v >= 0.85), ("gross 0", "gross", lambda v: v == 0),
           ("position RMS ≤ 0.5 mm", "pos_rms", lambda v: v <= 0.5),
           ("optical-axis mean within ±0.2 mm", "axis_mean", lambda v: abs(v) <= 0.2),
           ("orientation RMS ≤ 0.3°", "rot_rms", lambda v: v <= 0.3))
"""Issue 19's targets over a run's frames (``reports.axes.stats``; pose figures over its non-gross poses)."""


def _choices(text: str, every: tuple[str, ...], known: tuple[str, ...], option: str) -> list[str]:
    """A comma-separated option's names ('all': ``every``), each one of ``known`` (``a+b`` composes)."""
    names = list(every) if text.strip() == "all" else [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names for part in n.split("+") if part not in known]
    if not names or bad:
        raise click.UsageError(f"{option}: {'nothing given' if not names else 'unknown ' + ', '.join(bad)}; "
                               f"known: {', '.join(known)}, or all")
    return names


def _tracked_line(results: list[dict], truths: dict, names: list[str]) -> str:
    """The tracker's pose (what the live loop hands a robot) against the truth, on the frames whose
    own pose it took (tracking, started or restarted): orientation and position RMS, and how many."""
    import numpy as np

    from ccs_pose.geometry import rotation_angle_deg

    by = {r["frame"]: r for r in results}
    rot, pos = [], []
    for n in names:
        st = (by.get(n) or {}).get("track") or {}
        if st.get("status") not in ("tracking", "started", "restarted") or st.get("R") is None:
            continue
        rot.append(rotation_angle_deg(np.asarray(st["R"]), np.asarray(truths[n]["R"])))
        pos.append(float(np.linalg.norm(np.subtract(st["t_mm"], truths[n]["t_mm"]))))
    if not rot:
        return "no frame"
    return (f"orientation RMS {math.sqrt(np.mean(np.square(rot))):.3f} deg  position RMS "
            f"{math.sqrt(np.mean(np.square(pos))):.3f} mm  over {len(rot)} frames")


def target_table(runs: dict, truths: dict) -> str:
    """Issue 19's targets, a column per run (label → ``Evaluation``), met or not, and ≥ 6 where the
    rim CNR is ≥ 3 (target ≥ 95 %)."""
    from ..reports.axes import cell, stats

    figures = {label: stats(list(ev.frames)) for label, ev in runs.items()}
    clear = {label: stats([s for s in ev.frames if float(truths[s.frame].get("rim_cnr") or 0) >= 3.0])
             for label, ev in runs.items()}
    rows = [*((name, {k: f[key] for k, f in figures.items()}, ok) for name, key, ok in TARGETS),
            ("≥ 6 where rim CNR ≥ 3 ≥ 95 %", {k: f["ge6"] for k, f in clear.items()}, lambda v: v >= 0.95)]
    fmt = {"position RMS ≤ 0.5 mm": "{:.2f} mm", "optical-axis mean within ±0.2 mm": "{:+.2f} mm",
           "orientation RMS ≤ 0.3°": "{:.2f}°"}
    lines = ["issue 19's targets (pose figures over non-gross poses):",
             f"  {'target':<34}" + "".join(f"{label:>26}" for label in runs)]
    for name, values, ok in rows:
        cells = []
        for v in values.values():
            text = cell("", v, (lambda x, f=fmt[name]: f.format(x)) if name in fmt else None)
            cells.append(f"{text} {'met' if math.isfinite(v) and ok(v) else 'NOT met'}")
        lines.append(f"  {name:<34}" + "".join(f"{c:>26}" for c in cells))
    n = {label: len(ev.frames) for label, ev in runs.items()}
    lines.append(f"  {'frames':<34}" + "".join(f"{v:>26}" for v in n.values()))
    return "\n".join(lines)


def _rotation_lines(runs: dict, truths: dict, phase: dict[str, int], k: int) -> None:
    """Each run's orientation (whole, roll, tilt) and position RMS, and its tilt error over its claim,
    on the frames every run posed: all of them, those at a full stack (place k - 1 on of a hold,
    whose stack holds k frames when the socket stood still throughout), and those whose socket
    moved since the frame before (when more than a tenth did)."""
    posed = [set(r["frame"] for r in res[2] if r["status"] == "ok" and r.get("pose")) for res in runs.values()]
    common = sorted(set.intersection(*posed)) if posed else []
    names = sorted(truths)
    moved = {n for i, n in enumerate(names) if i and not _same_pose(truths[n], truths[names[i - 1]])}
    parts = [("posed by every run", common), (f"of them at place {k}+ of a hold",
                                              [m for m in common if phase[m] >= k - 1])]
    if len(moved) > len(names) // 10:
        parts.append(("of them moved since the frame before", [m for m in common if m in moved]))
    for label, part in parts:
        click.echo(f"rotation, {label} ({len(part)} frames):")
        for name, res in runs.items():
            click.echo(f"  {name:>24}: {_rotation_line(res, truths, part)}")


def _rotation_line(res: tuple, truths: dict, names: list[str]) -> str:
    """RMS whole angle, roll, tilt (deg) and position (mm), the RMS of tilt over its claimed σ, and the
    frames whose depth was a mean, over ``names``."""
    import numpy as np

    from .pose_budget import socket_axes_deg

    if not names:
        return "no frame"
    by, claims = {r["frame"]: r for r in res[2]}, res[3]
    e = np.array([socket_axes_deg(np.asarray(by[m]["pose"]["R"]), np.asarray(truths[m]["R"])) for m in names])
    pos = np.array([np.subtract(by[m]["pose"]["t_mm"], truths[m]["t_mm"]) for m in names])
    tilt = np.hypot(e[:, 0], e[:, 1])
    claim = np.array([claims.get(m, (math.nan, 1))[0] for m in names])
    z = tilt / claim
    mean = sum(claims.get(m, (math.nan, 1))[1] > 1 for m in names)
    return (f"whole {math.sqrt(np.mean(np.sum(e ** 2, 1))):.3f}  roll {math.sqrt(np.mean(e[:, 2] ** 2)):.3f}  "
            f"tilt {math.sqrt(np.mean(tilt ** 2)):.3f} deg  pos {math.sqrt(np.mean(np.sum(pos ** 2, 1))):.3f} mm  "
            f"tilt/claimed {math.sqrt(np.nanmean(z ** 2)):.2f} (claimed {math.sqrt(np.nanmean(claim ** 2)):.3f})  "
            f"mean depth on {mean}")


def repeat_hold_depth(folder: Path) -> None:
    """Every frame of a hold (the same true pose as the frame before) gets the depth map of the hold's
    first frame: a static scene whose depth noise does not change from frame to frame."""
    import shutil

    truths = _truths(folder)
    first, before = None, {}
    for name in sorted(truths):
        if _same_pose(truths[name], before) and first is not None:
            shutil.copyfile(folder / f"{first}_depth.npy", folder / f"{name}_depth.npy")
        else:
            first = name
        before = truths[name]


def _line(a) -> str:  # noqa: ANN001 - metrics' overall scores
    pos = math.sqrt(sum(a.pose_all.axes[k].rms ** 2 for k in ("x", "y", "z"))) if a.pose_all.n else math.nan
    return (f"{a.n_frames} frames  >= 4 {100 * a.share_at_least(4):5.1f} %  >= 6 {100 * a.share_at_least(6):5.1f} %  "
            f"all 8 {100 * a.share_at_least(8):5.1f} %  pose {100 * a.share_pose:5.1f} %  "
            f"gross {100 * a.share_gross_of_frames:4.1f} %  wrong {100 * a.share_wrong:4.1f} %  pos RMS {pos:.2f} mm")


def _evaluate(results: list[dict], truths: dict, names: list[str]):  # noqa: ANN202 - Evaluation
    """``results`` scored on the frames ``names`` only."""
    from ccs_pose.metrics import evaluate

    keep = set(names)
    return evaluate([r for r in results if r.get("frame") in keep], {n: truths[n] for n in names}, method="robust")


def _truths(folder: Path) -> dict:
    """The frames' ground truths (an approach's folder also holds the robot's hand-eye truth)."""
    from ccs_pose.batch import load_truths
    from ccs_pose.dataset import list_names

    return load_truths(folder, list_names(folder))


def _same_pose(a: dict, b: dict) -> bool:
    return a["R"] == b.get("R") and a["t_mm"] == b.get("t_mm")


def drift_dataset(folder: Path, n: int, seed: int, family: str, hold: int = HOLD, condition: str = "dark") -> None:
    """``n`` frames at the lighting ``condition``: a hold of ``hold`` frames at a random pose, then
    ``hold`` frames drifting from it ``DRIFT_MM`` a frame along a random sideways direction, then a
    jump to the next random pose; each frame its own noise, boxes on every frame."""
    import numpy as np

    from ccs_pose.dataset import write_calibration, write_frame
    from ccs_pose.sim.config import SceneConfig
    from ccs_pose.sim.render import render
    from ccs_pose.sim.trajectory import random_poses
    from ccs_pose.sim.variants import draw_variant

    cfg = SceneConfig()
    rng = np.random.default_rng([seed, 0xD21F7])
    segments = -(-n // (2 * hold))
    starts = random_poses(segments, rng, cfg.distance_mm, cfg.max_angle_deg, intrinsics=cfg.intrinsics,
                          width=cfg.width, height=cfg.height)
    headings = rng.uniform(0.0, 2.0 * np.pi, segments)
    write_calibration(folder, cfg.intrinsics)
    for i in range(n):
        (R, t), a = starts[i // (2 * hold)], headings[i // (2 * hold)]
        step = max(0, i % (2 * hold) - hold + 1)  # 0 while holding, then 1, 2, ... hold
        t = np.asarray(t, float) + DRIFT_MM * step * np.array([np.cos(a), np.sin(a), 0.0])
        variant = draw_variant(family, np.random.default_rng([seed, i, 0xFA]), True)
        write_frame(folder, render(R, t, condition, [seed, i], cfg, name=f"{i:04d}", index=i, variant=variant), "npy",
                    cfg.intrinsics)


def _hold_positions(folder: Path) -> dict[str, int]:
    """Each frame's place in its hold (0: the first frame at a new true pose), frames in name order."""

    truths = _truths(folder)
    out: dict[str, int] = {}
    before: dict = {}
    place = 0
    for name in sorted(truths):
        t = truths[name]
        place = place + 1 if t["R"] == before.get("R") and t["t_mm"] == before.get("t_mm") else 0
        out[name], before = place, t
    return out


def summary(steps: list) -> dict[str, float]:
    """The ideal observer's shares over these frames' steps (``visibility.summary``)."""
    from ccs_pose.visibility import summary as shares

    return shares(steps)


def _bound_steps(folder: Path, k: int) -> list[dict[int, float]]:
    """The ideal observer's steps (``ccs_pose.visibility``) on each frame averaged with the up to
    k − 1 frames before it that show the socket at the same true pose (what a stack of k can hold),
    frames in name order."""
    import cv2
    import numpy as np

    from ccs_pose.dataset import _image_path, read_image
    from ccs_pose.params import Params
    from ccs_pose.visibility import circle_steps

    truths = _truths(folder)
    names = sorted(truths)
    grays: list[np.ndarray] = []
    steps = []
    for i, name in enumerate(names):
        g = cv2.cvtColor(read_image(_image_path(folder, name)), cv2.COLOR_BGR2GRAY).astype(np.float32)
        before = truths[names[i - 1]] if i else {}
        same = truths[name]["R"] == before.get("R") and truths[name]["t_mm"] == before.get("t_mm")
        grays = (grays if same else [])[-(k - 1):] + [g] if k > 1 else [g]
        steps.append(circle_steps(np.mean(grays, axis=0), truths[name], Params().dark_smoothed_contrast))
    return steps


def _untimed(results: list[dict]) -> str:
    """The results as JSON without their timings (the only part a second run may change)."""
    return json.dumps([{k: v for k, v in r.items() if k != "timings_ms"} for r in results], sort_keys=True)


def _run(folder: Path, stack_frames: int, base=None):  # noqa: ANN001, ANN202 - Params; (Evaluation, median ms, results, claims)
    """The live loop over the folder's frames; with each frame's claim: (its tilt σ, deg, from the pose's
    covariance; the frames its depth averaged) by name."""
    import dataclasses

    import numpy as np

    from ccs_pose.batch import load_frames
    from ccs_pose.metrics import evaluate
    from ccs_pose.params import Params

    from ..recording.recorder import record

    p = dataclasses.replace(base if base is not None else Params(), stack_frames=stack_frames)
    frames = [f for _, f in load_frames(folder)]
    times: list[float] = []

    def items():
        for seq, frame in enumerate(frames):
            times.append(time.perf_counter())
            yield seq, frame, seq * 33_333_333

    claims: dict[str, tuple[float, int]] = {}

    def claim(item) -> None:  # noqa: ANN001 - LogItem
        notes = item.trace.notes or {}
        rot = (notes.get("sigma") or {}).get("rot_deg")
        claims[item.trace.frame] = (math.hypot(rot[0], rot[1]) if rot else math.nan,
                                    int(notes.get("stack_depth_frames", 1)))

    stats = record(items(), None, p, on_item=claim)
    times.append(time.perf_counter())
    results = [stats.results[k] for k in sorted(stats.results)]
    ms = float(np.median(np.diff(times))) * 1e3
    return evaluate(results, _truths(folder), method="robust"), ms, results, claims
