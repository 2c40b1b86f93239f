"""The thesis pipeline on simulated frames, scored as the thesis's chapter 5, per condition.

    python scripts/sim_thesis_numbers.py --frames 240 --seed 2024 [--conditions led,daylight,dark,glare]

Renders the frames in memory (random poses, conditions cycled), runs ``ccs_pose.run`` with
the thesis's parameters, and prints the share of frames with >= 4 / >= 6 / 8 detected
centres, the per-circle detection rates and the pose-error spreads, per condition, next
to the thesis's real-data figures (SOCKET.md). Not a command of the product: ``ccs-viz
eval`` is; this script only documents the simulator against the thesis.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ccs_pose import Params, run
from ccs_pose.metrics import evaluate
from ccs_pose.sim import SceneConfig, random_poses, render

THESIS = {"all (120 real)": (94, 80, 49), "LED (93 real)": (98, 91, None)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--conditions", default="led,daylight,dark,glare")
    ap.add_argument("--method", default="thesis", help="Pipeline method (default: the thesis's).")
    ap.add_argument("--json", help="Also write the evaluation (without frames) here.")
    args = ap.parse_args()
    cfg = SceneConfig(conditions=tuple(args.conditions.split(",")))
    poses = random_poses(args.frames, np.random.default_rng([args.seed, 0x7A1]), cfg.distance_mm, cfg.max_angle_deg)
    params = Params(method=args.method)
    results, truths = [], {}
    t0 = time.perf_counter()
    for i, (R, t) in enumerate(poses):
        name = f"{i:04d}"
        frame = render(R, t, cfg.conditions[i % len(cfg.conditions)], [args.seed, i], cfg, name=name, index=i)
        results.append(run(frame, params).to_result())
        truths[name] = frame.truth.to_dict()
    ev = evaluate(results, truths, method=args.method, subsets={"LED": ["led"]})
    print(f"{args.frames} simulated frames, seed {args.seed}, method {args.method} (default parameters), "
          f"{time.perf_counter() - t0:.0f} s")
    print(f"{'group':16s} {'n':>4s} {'>=4':>6s} {'>=6':>6s} {'8':>6s} {'circle mean':>11s}  "
          + " ".join(f"{c:>4d}" for c in range(1, 11)) + "   wrong  std x/y/z mm  std roll/pitch/yaw deg")
    for g in ev.groups:
        rates = g.circle_rate
        pe = g.pose_min
        std = " ".join(f"{_f(pe, a)}" for a in ("x", "y", "z")) + "  " + " ".join(_f(pe, a) for a in ("roll", "pitch", "yaw"))
        wrong = "-" if g.frames_wrong is None else f"{100 * g.share(g.frames_wrong):4.0f}%"
        print(f"{g.name:16s} {g.n_frames:4d} {100 * g.share_at_least(4):5.0f}% {100 * g.share_at_least(6):5.0f}% "
              f"{100 * g.share_at_least(8):5.0f}% {100 * g.circle_rate_mean:10.0f}%  "
              + " ".join(f"{100 * rates[c]:3.0f}%" for c in range(1, 11)) + f"   {wrong}  {std}")
    for k, (a, b, c) in THESIS.items():
        print(f"{'thesis ' + k:16s}      {a:5d}% {b:5d}% {'' if c is None else f'{c:5d}%':>6s}  (mean per-circle 80 %, "
              "weakest 3, 4, 10; real ZED Mini images)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(ev.to_json(frames=False), f, indent=1)


def _f(pe, axis: str) -> str:
    st = pe.axes.get(axis)
    v = None if st is None else st.std
    return "  -" if v is None or not np.isfinite(v) else f"{v:4.1f}"


if __name__ == "__main__":
    main()
