"""``ccs-viz bench handeye``: the robot targets, measured on simulated robot approaches.

For each seed: a dataset flown by the xArm 5 of that seed's cell (a random hand-eye
transform and socket placement, ``simulate --trajectory approach``), the pipeline on every
frame, the hand-eye calibration from the trusted poses, and against the simulator's truth:

* the calibration's error (translation mm, rotation °), every method's;
* the socket's position in the base frame, RMS over every trusted frame, under the
  calibrated transform, under the true one (what the vision alone costs) and under the
  thesis's fixed axis permutation (the ``robot`` field's assumption: the camera exactly on
  the tool's axes), the baseline a calibration replaces.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import click
import numpy as np


@click.command("handeye")
@click.option("--seeds", default="1,2,3", show_default=True, help="Simulator seeds, comma-separated.")
@click.option("--frames", "n", type=click.IntRange(min=20), default=240, show_default=True,
              help="Frames per seed (approaches of 60).")
@click.option("--bootstrap", type=click.IntRange(min=0), default=30, show_default=True)
@click.option("--keep", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Keep the datasets here (default: a temporary folder).")
def bench_handeye(seeds: str, n: int, bootstrap: int, keep: Path | None) -> None:
    """Hand-eye error and the socket's base-frame RMS on simulated approaches, per seed and median."""
    from ..errors import UserError

    try:
        seed_list = [int(s) for s in seeds.split(",") if s.strip()]
    except ValueError:
        raise UserError(f"--seeds expects integers, got {seeds!r}") from None
    rows = []
    with tempfile.TemporaryDirectory(prefix="ccs-bench-handeye-") as tmp:
        root = keep or Path(tmp)
        for seed in seed_list:
            t0 = time.perf_counter()
            rows.append(_one(root / f"seed{seed}", seed, n, bootstrap))
            click.echo(_row(rows[-1]) + f"   ({time.perf_counter() - t0:.0f} s)")
    med = {k: float(np.median([r[k] for r in rows])) for k in rows[0] if k not in ("seed", "method", "frames")}
    click.echo(f"median over {len(rows)} seeds: hand-eye {med['err_mm']:.2f} mm {med['err_deg']:.3f}° "
               f"(σ {med['sigma_mm']:.2f} mm {med['sigma_deg']:.3f}°); socket in base RMS: calibrated "
               f"{med['base_rms_mm']:.2f} mm, true transform {med['true_rms_mm']:.2f} mm, "
               f"thesis's fixed permutation {med['nominal_rms_mm']:.1f} mm")


def _one(folder: Path, seed: int, n: int, bootstrap: int) -> dict:
    from ccs_pose.batch import load_frames, run_all
    from ccs_pose.params import Params
    from ccs_pose.robot import files, handeye
    from ccs_pose.robot.cell import NOMINAL_MOUNT
    from ccs_pose.robot.transforms import make
    from ccs_pose.sim import simulate_dataset

    simulate_dataset(folder, n, seed, trajectory="approach")
    results = run_all(load_frames(folder), Params())
    X_true = make(*files.read_hand_eye(folder / files.HAND_EYE_TRUTH))
    import json

    sb = json.loads((folder / files.HAND_EYE_TRUTH).read_text())["socket_in_base"]
    p_true = np.array(sb["t_mm"])
    samples = []
    for r in results:
        if r["status"] == "ok":
            rp = files.read_robot(folder, r["frame"])
            socket_to_camera = make(np.array(r["pose"]["R"]), np.array(r["pose"]["t_mm"]))
            samples.append(handeye.Sample(r["frame"], rp.T, socket_to_camera))
    cal = handeye.calibrate(samples, X_true, bootstrap=bootstrap, seed=seed)

    def rms(X: np.ndarray) -> float:
        d = handeye.sockets_in_base(samples, X)[:, :3, 3] - p_true
        return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))

    return {"seed": seed, "frames": len(samples), "method": cal.chosen.method, "err_mm": cal.chosen.error_mm,
            "err_deg": cal.chosen.error_deg, "sigma_mm": cal.sigma_mm or float("nan"),
            "sigma_deg": cal.sigma_deg or float("nan"), "base_rms_mm": rms(cal.chosen.X), "true_rms_mm": rms(X_true),
            "nominal_rms_mm": rms(make(NOMINAL_MOUNT, np.zeros(3))),
            **{f"{m.method}_mm": m.error_mm for m in cal.methods},
            **{f"{m.method}_deg": m.error_deg for m in cal.methods}}


def _row(r: dict) -> str:
    methods = ", ".join(f"{m} {r[m + '_mm']:.1f} mm/{r[m + '_deg']:.2f}°"
                        for m in ("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS", "REFINED"))
    return (f"seed {r['seed']}: {r['frames']} trusted frames; {r['method']} {r['err_mm']:.2f} mm {r['err_deg']:.3f}° "
            f"from the truth (σ {r['sigma_mm']:.2f} mm {r['sigma_deg']:.3f}°); socket in base RMS "
            f"{r['base_rms_mm']:.2f} mm (true X {r['true_rms_mm']:.2f}, fixed permutation {r['nominal_rms_mm']:.1f}); "
            f"methods: {methods}")
