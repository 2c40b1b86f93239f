"""How often white noise alone passes a faint rim's search (``robust.faint``), against the rate its gate states.

``faint.search_and_gate`` sets the gate at the Gaussian quantile of the false-alarm rate over the
search's independent cells, a count of (1 + 2·range / band) cells along each of its three axes. This
measures what that count delivers: it renders a flat crop of white noise, runs ``find_rim``'s first
search (``measure_rim`` over the window the centre's σ sets, no gate) around a rim of the given size
many times, and prints the highest step's upper quantiles beside the gate, and the share of trials
over it (the false-alarm rate the gate delivers), with a binomial 95 % interval:

    python tools/faint_null.py [--radius PX] [--centre-sigma PX] [--rate A] [--trials N] [--seed S]

A rate over the one asked means the search holds more independent cells than it counts.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np


def null_maxima(radius: float, centre_sigma: float, trials: int, seed: int, sigma: float = 8.0) -> np.ndarray:
    """The highest step (noise σ) of each trial's search on white noise; −inf where the search's best
    lay on its border (``measure_rim`` then finds nothing, whatever the gate)."""
    from ccs_pose.robust.faint import measure_rim, search_and_gate

    rng = np.random.default_rng(seed)
    shift, _ = search_and_gate(radius, radius, centre_sigma, 1e-3)
    size = int(2 * radius + 40)
    centre = np.array([size / 2, size / 2])
    out = np.full(trials, -np.inf)
    for i in range(trials):
        img = rng.normal(100.0, sigma, (size, size)).astype(np.float32)
        found = measure_rim(img, (0, 0), centre, (radius, radius), 0.0, sigma, -1e9, None, shift, None, True)
        if found is not None:
            out[i] = found[2]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=30.0, help="the rim's semi-axes, px")
    ap.add_argument("--centre-sigma", type=float, default=1.0, help="the predicted centre's σ, px")
    ap.add_argument("--rate", type=float, default=1e-3, help="the false-alarm rate asked (Params.faint_false_alarm)")
    ap.add_argument("--trials", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    if not (args.radius >= 8 and args.centre_sigma > 0 and 0 < args.rate < 0.5 and args.trials >= 10):
        print("faint_null: error: needs --radius >= 8, --centre-sigma > 0, 0 < --rate < 0.5, --trials >= 10",
              file=sys.stderr)
        return 2
    from ccs_pose.robust.faint import search_and_gate

    shift, gate = search_and_gate(args.radius, args.radius, args.centre_sigma, args.rate)
    m = null_maxima(args.radius, args.centre_sigma, args.trials, args.seed)
    hits = int(np.count_nonzero(m >= gate))
    share = hits / args.trials
    half = 1.96 * math.sqrt(max(share * (1 - share), 1.0 / args.trials) / args.trials)
    print(f"rim {args.radius:g} px, centre σ {args.centre_sigma:g} px: shift ±{shift:.2f} px, gate {gate:.2f} σ "
          f"for a rate of {args.rate:g}; {args.trials} trials of white noise")
    for q in (0.9, 0.99, 0.999):
        print(f"  highest step's {q:g} quantile: {np.quantile(m, q):.2f} σ")
    print(f"  over the gate: {hits} ({100 * share:.2f} %, 95 % within ±{100 * half:.2f}) against "
          f"{100 * args.rate:.2f} % asked; best on the search's border: {100 * np.mean(~np.isfinite(m)):.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
