"""``ccs-viz bench overhead``: CPU per frame of ``live folder DATASET --save`` against ``run DATASET``.

What recording costs a machine, on the very same frames: both commands run as a user runs
them (separate processes, all their threads counted: Rerun's encoder and file writer
included), on a simulated dataset of ``--frames`` frames and on its first frame alone; the
difference over the extra frames is the CPU per frame without the start-up (imports, the
first frame's caches). Repeated ``--repeats`` times, alternating; medians quoted.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import click

TARGET_RATIO = 1.3
"""Issue 18: recording may cost at most 1.3× the pipeline alone."""


def child_cpu_s(args: list[str]) -> float:
    """CPU seconds (user + system) of ``ccs-viz ARGS`` and the children it reaped; exit status checked."""
    t0 = os.times()
    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", *args],
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False)
    if p.returncode != 0:
        raise click.ClickException(f"ccs-viz {' '.join(args)} failed: {p.stderr.strip().splitlines()[-1:]}")
    t1 = os.times()
    return (t1.children_user + t1.children_system) - (t0.children_user + t0.children_system)


@click.command("overhead")
@click.option("--frames", type=click.IntRange(min=3), default=40, show_default=True)
@click.option("--repeats", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--dataset", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
              help="Use this dataset folder (its first --frames frames are not selected: all of it runs) "
                   "instead of a simulated one.")
@click.option("--seed", type=int, default=0, show_default=True)
def bench_overhead(frames: int, repeats: int, dataset: Path | None, seed: int) -> None:
    """CPU per frame: live folder DATASET --save against run DATASET (target ≤ 1.3×)."""
    with tempfile.TemporaryDirectory(prefix="ccs-viz-overhead-") as tmp:
        t = Path(tmp)
        one = t / "one"
        if dataset is None:
            dataset = t / "data"
            click.echo(f"simulating {frames} frames ...", err=True)
            for out, n in ((dataset, frames), (one, 1)):
                child_cpu_s(["simulate", str(out), "--frames", str(n), "--seed", str(seed), "--quiet"])
        else:
            one = _first_frame_copy(dataset, one)
        n = _count(dataset)
        runs: dict[str, list[float]] = {"run": [], "live": []}
        for _ in range(repeats):
            for kind in ("run", "live"):
                cpu = {}
                for name, data in (("all", dataset), ("one", one)):
                    args = (["run", str(data), "--out", str(t / "r.jsonl"), "--quiet"] if kind == "run"
                            else ["live", "folder", str(data), "--save", str(t / "l.rrd")])
                    cpu[name] = child_cpu_s(args)
                runs[kind].append(1e3 * (cpu["all"] - cpu["one"]) / (n - 1))
    med = {k: statistics.median(v) for k, v in runs.items()}
    ratio = med["live"] / med["run"]
    click.echo(f"frames: {n} ({dataset.name if dataset else ''}), {repeats} repeats, CPU of all threads and children, "
               "start-up removed (the same command on the first frame alone)")
    for k, label in (("run", "run DATASET"), ("live", "live folder DATASET --save")):
        each = ", ".join(f"{v:.1f}" for v in runs[k])
        click.echo(f"  {label:28s} {med[k]:6.1f} ms CPU per frame (median; runs {each})")
    click.echo(f"  ratio                        {ratio:6.2f}×")
    click.echo(f"target: ratio <= {TARGET_RATIO:g}  {'met' if ratio <= TARGET_RATIO else 'NOT met'} ({ratio:.2f}×)")


def _count(dataset: Path) -> int:
    from ccs_pose.dataset import list_names

    return len(list_names(dataset))


def _first_frame_copy(dataset: Path, out: Path) -> Path:
    """A dataset folder holding only the first frame of ``dataset`` (its files, and the rest of
    the folder's shared files such as the calibration)."""
    import shutil

    from ccs_pose.dataset import list_names

    first = list_names(dataset)[0]
    out.mkdir()
    names = set(list_names(dataset))
    for f in dataset.rglob("*"):
        if f.is_dir():
            continue
        rel = f.relative_to(dataset)
        stem = f.name.split(".")[0].removesuffix("_depth")  # 0001.png, 0001_depth.npy, gt/0001.json
        if stem in names and stem != first:
            continue
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, out / rel)
    return out
