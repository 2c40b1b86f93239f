"""Many frames through the pipeline: loading a dataset once, results as contract dicts.

Shared by ``eval`` and ``tune``: a frame that cannot be read becomes its ``error``
result, and the batch goes on.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .dataset import DatasetError, list_names, read_calibration, read_frame, read_rectangles, read_truth
from .frame import Frame
from .params import Params
from .pipeline import run
from .trace import error_result

Loaded = tuple[str, "Frame | DatasetError"]


def load_frames(folder: Path, names: Sequence[str] | None = None) -> list[Loaded]:
    """(name, Frame) or (name, DatasetError) for each name (default: every frame), read once."""
    folder = Path(folder)
    intr = read_calibration(folder)
    out: list[Loaded] = []
    for i, name in enumerate(list_names(folder) if names is None else names):
        try:
            out.append((name, read_frame(folder, name, intr, index=i)))
        except DatasetError as e:
            out.append((name, e))
    return out


PIPELINE_ERROR = "pipeline_error"
"""The failure of a frame the pipeline raised on: a bug, reported on that frame's line, not the end of the run."""


def run_one(name: str, item: Frame | DatasetError, params: Params) -> dict[str, Any]:
    """The result-contract dict of one loaded frame; a frame the pipeline raises on is its ``error`` line."""
    if isinstance(item, DatasetError):
        return error_result(name, str(item))
    try:
        return run(item, params).to_result()
    except Exception as e:  # noqa: BLE001 - one frame's failure must not cost the others
        text = " ".join(str(e).split())[:200]
        return error_result(name, f"pipeline failed: {type(e).__name__}" + (f": {text}" if text else ""),
                            failure=PIPELINE_ERROR)


def run_all(loaded: Iterable[Loaded], params: Params,
            progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
    out = []
    for name, item in loaded:
        out.append(run_one(name, item, params))
        if progress is not None:
            progress(1)
    return out


def with_detections(folder: Path, names: Sequence[str]) -> list[str]:
    """The names whose rectangle file holds at least the upper box.

    The thesis studied only images "for which the neural network generates valid output"
    (§4.7, chapter 5); this is that selection. A missing or corrupt rectangle file counts
    as no output.
    """
    out = []
    for name in names:
        try:
            if read_rectangles(Path(folder) / f"{name}.txt").count > 0:
                out.append(name)
        except DatasetError:
            continue
    return out


def truth_names(folder: Path) -> list[str]:
    """Names that have ``gt/NAME.json``, in name order."""
    gt = Path(folder) / "gt"
    return sorted(p.stem for p in gt.glob("*.json")) if gt.is_dir() else []


def load_truths(folder: Path, names: Sequence[str] | None = None) -> dict[str, Mapping[str, Any]]:
    """Frame name → ground-truth dict (``gt/NAME.json`` as written); raises DatasetError if corrupt."""
    out = {}
    for name in truth_names(folder) if names is None else names:
        t = read_truth(Path(folder), name)
        if t is None:
            raise DatasetError(f"{Path(folder) / 'gt' / name}.json: ground truth missing")
        out[name] = t.to_dict()
    return out
