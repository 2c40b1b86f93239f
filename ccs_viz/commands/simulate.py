"""``ccs-viz simulate OUT``: a simulated dataset in the thesis's format, with ground truth.

    ccs-viz simulate OUT --frames 240 --seed 1 --conditions led,daylight,dark,glare \\
        --distance 200:450 --angles 15

writes ``OUT/calibration.json``, ``OUT/NAME.png``, ``OUT/NAME.txt``, ``OUT/NAME_depth.npy``
and ``OUT/gt/NAME.json`` (R, t_mm socket → camera, K, the eight projected centres, the
condition, …) for every frame.
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import click

from ..errors import UserError


def parse_range(text: str) -> tuple[float, float]:
    """'200:450' → (200.0, 450.0); a single number means a fixed distance."""
    parts = text.replace(",", ":").split(":")
    try:
        vals = [float(p) for p in parts if p.strip()]
    except ValueError:
        raise UserError(f"--distance expects MIN:MAX in mm, got {text!r}") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2:
        raise UserError(f"--distance expects MIN:MAX in mm, got {text!r}")
    return vals[0], vals[1]


@click.command("simulate")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--frames", "n", type=click.IntRange(min=1), default=240, show_default=True, help="Frames to render.")
@click.option("--seed", type=int, default=0, show_default=True, help="Same seed, same bytes.")
@click.option("--conditions", default="led,daylight,dark,glare", show_default=True,
              help="Lighting conditions, comma-separated; frame i gets the (i mod n)-th (with --trajectory still, "
                   "hold i: a hold is one scene).")
@click.option("--distance", default="200:450", show_default=True, help="Distance range MIN:MAX in mm.")
@click.option("--angles", type=float, default=15.0, show_default=True,
              help="Roll, pitch and yaw each uniform within ± this many degrees.")
@click.option("--trajectory", type=click.Choice(["random", "protocol", "approach", "still"]), default="random",
              show_default=True, help="random poses, the thesis's 36 protocol poses, robot approaches, or "
                                      "holds of 30 frames at one pose (a still socket: one lighting and one family's "
                                      "draw a hold, each frame its own noise).")
@click.option("--depth-format", type=click.Choice(["npy", "txt", "png"]), default="npy", show_default=True)
@click.option("--jitter", type=float, default=None, help="Detector rectangle jitter in px (default 2).")
@click.option("--family", "families", multiple=True, metavar="NAME",
              help="Variation family (repeatable; a+b composes): frames cycle through them, each family "
                   "through every condition. Known: default, chamfer0, chamfer1, chamfer2, tolerance, housing, "
                   "material, exposure, dark, processing, real, distortion (an unrectified lens: each "
                   "frame's NAME_calibration.json), video (H.264; needs PyAV: pip install 'ccs-viz[video]'), "
                   "stereo (the depth map's quality: disparity σ 0.25–2 px, more invalid blotches).")
@click.option("--boxes", type=click.Choice(["network", "always"]), default="network", show_default=True,
              help="network: the emulated detector misses dark sockets; always: both boxes on every frame.")
@click.option("--force", is_flag=True, help="Write into OUT even if it already holds a dataset.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def simulate(out: Path, n: int, seed: int, conditions: str, distance: str, angles: float, trajectory: str,
             depth_format: str, jitter: float | None, families: tuple[str, ...], boxes: str, force: bool,
             quiet: bool) -> None:
    """Render simulated CCS Type 1 scenes with ground truth into the dataset folder OUT."""
    from ccs_pose.sim import SceneConfig, simulate_dataset
    from ccs_pose.sim.simulate import scene_index

    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder")
    if (out / "calibration.json").exists() and not force:
        raise UserError(f"{out}: already holds a dataset; pass --force to write into it")
    conds = tuple(c.strip() for c in conditions.split(",") if c.strip())
    try:
        cfg = SceneConfig(conditions=conds, distance_mm=parse_range(distance), max_angle_deg=angles,
                          **({} if jitter is None else {"rect_jitter_px": jitter}))
    except ValueError as e:
        raise UserError(str(e)) from None
    from ccs_pose.sim.variants import FAMILIES

    for fam in families:
        bad = [f for f in fam.split("+") if f not in FAMILIES]
        if bad:
            raise UserError(f"unknown family {bad[0]!r}; known: {', '.join(FAMILIES)}")
    t0 = time.perf_counter()
    done = [0]

    def progress(i: int, _total: int) -> None:
        done[0] = i
        bar.update(1)

    with click.progressbar(length=n, label="rendering", file=None if not quiet else _Null()) as bar:
        try:
            names = simulate_dataset(out, n, seed, config=cfg, trajectory=trajectory, depth_format=depth_format,
                                     progress=progress, families=families or None,
                                     boxes_always=boxes == "always")
        except OSError as e:
            raise UserError(_write_failed(out, done[0], e)) from None
        except ValueError as e:
            raise UserError(str(e).splitlines()[0]) from None
    dt = time.perf_counter() - t0
    per = Counter(conds[scene_index(i, trajectory) % len(conds)] for i in range(len(names)))
    click.echo(f"wrote {len(names)} frames to {out} in {dt:.1f} s "
               f"({', '.join(f'{c} {k}' for c, k in per.items())}; seed {seed})")


def _write_failed(out: Path, done: int, e: OSError) -> str:
    """Why frame ``done`` could not be written, and what the folder holds.

    numpy reports a full disk as "N requested and M written", with no errno: the free
    space tells.
    """
    import shutil

    why = e.strerror or str(e)
    try:
        free = shutil.disk_usage(out).free
    except OSError:
        free = None
    if free is not None and free < FULL_BELOW_BYTES:
        why = f"the disk is full, {free / 2**20:.0f} MB free"
    kept = f"the {done} frames before it are complete" if done else "no frame was written"
    return f"{out}: cannot write frame {done} ({why}); its partial files are removed, {kept}"


FULL_BELOW_BYTES = 64 * 2**20
"""Free space under which a failed write is put down to a full disk (a frame takes about 7 MB)."""


class _Null:
    def write(self, *_: object) -> None: ...

    def flush(self) -> None: ...

    def isatty(self) -> bool:
        return False
