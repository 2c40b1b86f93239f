"""The grid search of the thesis's section 4.7, over any ``Params`` fields.

The thesis scored each (gamma, block size) cell by the share of training frames with at
least 4 detected centres (Figure 4.22), looked at the share with at least 6 (Figure 4.23),
and chose among the cells with ≥ 93 % on the first the one best on the second. Here:

- ``parse_axis`` turns ``a:b:step`` (inclusive) or ``v1,v2,...`` into validated values;
- ``split_names`` halves a dataset deterministically (seeded shuffle);
- ``run_grid`` scores every cell on the training frames, frames loaded once per worker;
- ``select`` applies the thesis's rule (ties: higher ≥ 4 share, then nearest the defaults);
- ``leave_one_family_out`` re-applies that rule once per variation family, on every other
  family's frames, so each family is scored with parameters chosen without it.

Pure library code: no logging, no plotting; progress is a callback.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing as mp
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .batch import load_frames, run_one
from .metrics import N_CENTRES, centres_detected
from .model import CIRCLE_IDS
from .params import Params, field_names


@dataclass(frozen=True)
class Axis:
    """One grid axis: a ``Params`` field and the values it takes, in order."""

    name: str
    values: tuple[Any, ...]


def _field_type(name: str) -> str:
    return str({f.name: f.type for f in fields(Params)}[name])


def parse_axis(name: str, spec: str, base: Params | None = None) -> Axis:
    """``gamma``, ``"0.1:1.0:0.1"`` → Axis(gamma, (0.1, ..., 1.0)); also ``"5,9,13"``.

    Names may use dashes (``block-size``). Every value is checked by building the
    ``Params`` it gives, so ``block_size=6`` fails here, before any work is done.
    """
    base = base or Params()
    key = name.strip().replace("-", "_")
    if key not in field_names():
        raise ValueError(f"unknown parameter {name!r} for a grid axis; known: {', '.join(field_names())}")
    kind = _field_type(key)
    spec = spec.strip()
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ValueError(f"--{name}: expected start:stop:step, got {spec!r}")
        try:
            a, b, step = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"--{name}: start:stop:step must be numbers, got {spec!r}") from None
        if not step > 0 or b < a:
            raise ValueError(f"--{name}: need stop >= start and step > 0, got {spec!r}")
        n = int(math.floor((b - a) / step + 1e-9)) + 1
        decimals = max(_decimals(p) for p in parts)
        raw: list[Any] = [round(a + i * step, decimals) for i in range(n)]
    else:
        raw = [p.strip() for p in spec.split(",") if p.strip()]
        if not raw:
            raise ValueError(f"--{name}: no values in {spec!r}")
    values = []
    for v in raw:
        try:
            p = base.replace(**{key: v})
        except ValueError as e:
            raise ValueError(f"--{name}: {str(e).splitlines()[0]}") from None
        values.append(getattr(p, key))
    if len(set(values)) != len(values):
        raise ValueError(f"--{name}: repeated values in {spec!r}")
    if kind not in ("int", "float") and ":" in spec:
        raise ValueError(f"--{name}: {key} is not numeric; list the values instead")
    return Axis(key, tuple(values))


def _decimals(s: str) -> int:
    s = s.strip()
    return len(s.split(".")[1]) if "." in s else 0


def grid_cells(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """Every combination, the last axis varying fastest."""
    return [dict(zip((a.name for a in axes), combo)) for combo in itertools.product(*(a.values for a in axes))]


def split_names(names: Sequence[str], train_fraction: float, seed: int) -> tuple[list[str], list[str]]:
    """(training, validation) names: a seeded shuffle, each half returned in name order."""
    if not 0 < train_fraction < 1:
        raise ValueError(f"split must be between 0 and 1 (exclusive), got {train_fraction}")
    names = sorted(names)
    if len(names) < 2:
        raise ValueError(f"need at least 2 frames to split, got {len(names)}")
    order = np.random.default_rng(seed).permutation(len(names))
    n_train = min(len(names) - 1, max(1, int(round(train_fraction * len(names)))))
    train = sorted(names[i] for i in order[:n_train])
    val = sorted(names[i] for i in order[n_train:])
    return train, val


# --------------------------------------------------------------------------- scores
@dataclass(frozen=True)
class CellScore:
    """One grid cell on a set of frames: detected centres per frame, poses, circles."""

    values: dict[str, Any]
    centres: tuple[int, ...]
    """Detected centres (0..8) of each frame, in frame order."""
    n_pose: int
    circle_detected: tuple[int, ...]
    """Frames in which circle id 1..10 was classified."""

    @property
    def n_frames(self) -> int:
        return len(self.centres)

    @property
    def hist(self) -> tuple[int, ...]:
        return tuple(int(h) for h in np.bincount(self.centres, minlength=N_CENTRES + 1)[: N_CENTRES + 1])

    def n_at_least(self, k: int) -> int:
        return sum(c >= k for c in self.centres)

    def share_at_least(self, k: int) -> float:
        return self.n_at_least(k) / self.n_frames if self.n_frames else math.nan

    @property
    def mean_centres(self) -> float:
        return float(np.mean(self.centres)) if self.centres else math.nan


def score_results(values: Mapping[str, Any], results: Sequence[Mapping[str, Any]]) -> CellScore:
    """A cell's score from result-contract dicts."""
    ids = [set(int(k) for k in (r.get("circles") or {})) for r in results]
    return CellScore(dict(values), tuple(centres_detected(s) for s in ids),
                     sum(r.get("status") == "ok" for r in results),
                     tuple(sum(cid in s for s in ids) for cid in CIRCLE_IDS))


# --------------------------------------------------------------------------- selection
@dataclass(frozen=True)
class Selection:
    index: int
    """Index of the chosen cell in the grid."""
    cell: CellScore
    eligible: tuple[int, ...]
    """Cells meeting the ≥ 4 threshold."""
    threshold_met: bool
    """False when no cell reached the threshold and the best ≥ 4 cell was taken instead."""
    min_share4: float


def _distance(values: Mapping[str, Any], default: Mapping[str, Any], spans: Mapping[str, float]) -> float:
    d = 0.0
    for k, v in values.items():
        ref = default.get(k)
        if isinstance(v, (int, float)) and isinstance(ref, (int, float)):
            d += abs(float(v) - float(ref)) / (spans.get(k) or 1.0)
        else:
            d += 0.0 if v == ref else 1.0
    return d


def select(cells: Sequence[CellScore], min_share4: float = 0.93, default: Mapping[str, Any] | None = None) -> Selection:
    """The thesis's rule: among cells with ≥ 4 share ≥ ``min_share4``, the best ≥ 6 share.

    Ties: the higher ≥ 4 share, then the cell nearest ``default`` (the thesis's values;
    distance in units of each axis's span), then grid order. When no cell reaches the
    threshold, the best ≥ 4 cell is taken (``threshold_met`` False) by the same ties.
    Shares are compared as counts, so 0.93 × 120 = 111.6 needs 112 frames.
    """
    if not cells:
        raise ValueError("no grid cells to select from")
    default = dict(default or Params().to_dict())
    spans = {}
    for k in cells[0].values:
        nums = [c.values[k] for c in cells if isinstance(c.values[k], (int, float))]
        spans[k] = (max(nums) - min(nums)) if nums else 1.0
    eligible = tuple(i for i, c in enumerate(cells) if c.n_at_least(4) >= min_share4 * c.n_frames - 1e-9)

    def key(i: int) -> tuple:
        c = cells[i]
        return (-c.n_at_least(6), -c.n_at_least(4), _distance(c.values, default, spans), i)

    def key4(i: int) -> tuple:
        c = cells[i]
        return (-c.n_at_least(4), -c.n_at_least(6), _distance(c.values, default, spans), i)

    if eligible:
        best = min(eligible, key=key)
    else:
        best = min(range(len(cells)), key=key4)
    return Selection(best, cells[best], eligible, bool(eligible), min_share4)


# --------------------------------------------------------------------------- running
_LOADED: list = []


def _init_worker(folder: str, names: Sequence[str]) -> None:
    """Per worker: read the training frames once; one OpenCV thread (the workers are the parallelism)."""
    cv2.setNumThreads(1)
    _LOADED[:] = load_frames(Path(folder), names)


def _run_cell(task: tuple[int, dict[str, Any], Params]) -> tuple[int, list[dict[str, Any]]]:
    index, values, base = task
    return index, run_loaded(_LOADED, base.replace(**values))


def run_loaded(loaded: Sequence, params: Params) -> list[dict[str, Any]]:
    """One parameter set's result dicts on loaded frames, in their order."""
    return [run_one(name, item, params) for name, item in loaded]


def score_loaded(loaded: Sequence, params: Params, values: Mapping[str, Any]) -> CellScore:
    """Run one parameter set on loaded frames and score it."""
    return score_results(values, run_loaded(loaded, params))


def run_grid(folder: Path, names: Sequence[str], base: Params, axes: Sequence[Axis], jobs: int = 2,
             progress: Callable[[int], None] | None = None) -> list[CellScore]:
    """Score every cell of the grid on the named frames; cells in ``grid_cells`` order."""
    results = run_grid_results(folder, names, base, axes, jobs, progress)
    return [score_results(v, r) for v, r in zip(grid_cells(axes), results)]


def run_grid_results(folder: Path, names: Sequence[str], base: Params, axes: Sequence[Axis], jobs: int = 2,
                     progress: Callable[[int], None] | None = None) -> list[list[dict[str, Any]]]:
    """Every cell's result dicts on the named frames (frame order); cells in ``grid_cells`` order.

    ``jobs`` processes (spawned, so safe whatever threads OpenCV has started) each load the
    frames once and take whole cells; ``progress(1)`` is called as each cell finishes.
    Kept whole, not scored, so one grid run can be scored on any subset of its frames.
    """
    cells = grid_cells(axes)
    tasks = [(i, v, base) for i, v in enumerate(cells)]
    out: list[list[dict[str, Any]] | None] = [None] * len(cells)
    if jobs <= 1:
        loaded = load_frames(Path(folder), names)
        for i, v, b in tasks:
            out[i] = run_loaded(loaded, b.replace(**v))
            if progress:
                progress(1)
        return out  # type: ignore[return-value]
    ctx = mp.get_context("spawn")
    with ctx.Pool(min(jobs, len(cells)), initializer=_init_worker, initargs=(str(folder), list(names))) as pool:
        for i, results in pool.imap_unordered(_run_cell, tasks):
            out[i] = results
            if progress:
                progress(1)
    return out  # type: ignore[return-value]


# --------------------------------------------------------------------------- leave one family out
@dataclass(frozen=True)
class Fold:
    """One family held out: the cell the selection rule picks on all the other families' frames."""

    family: str
    held: tuple[int, ...]
    """Indices (frame order) of the held-out family's frames."""
    selection: Selection
    """The rule applied to the other families' frames only."""


def leave_one_family_out(values: Sequence[Mapping[str, Any]], results: Sequence[Sequence[Mapping[str, Any]]],
                         families: Sequence[str], min_share4: float = 0.93,
                         default: Mapping[str, Any] | None = None) -> list[Fold]:
    """Per family (name order), the grid cell chosen without it.

    ``results[c][i]`` is cell ``c``'s result on frame ``i``, whose family is ``families[i]``.
    A family whose fold picks the same cell as the whole set shows the rule does not lean on
    it; one whose fold picks another shows where a constant was fitted to that family.
    """
    if not results or any(len(r) != len(families) for r in results):
        raise ValueError("every cell needs one result per frame")
    names = sorted(set(families))
    if len(names) < 2:
        raise ValueError(f"leaving one family out needs at least 2 families, got {names or 'none'}")
    folds = []
    for fam in names:
        held = tuple(i for i, f in enumerate(families) if f == fam)
        rest = [i for i, f in enumerate(families) if f != fam]
        scores = [score_results(v, [r[i] for i in rest]) for v, r in zip(values, results)]
        folds.append(Fold(fam, held, select(scores, min_share4, default)))
    return folds
