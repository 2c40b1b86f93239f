"""``ccs-viz replay DIR --compare``: a folder of recordings as a regression suite.

Every ``.rrd`` in the folder is replayed (its own recorded parameters, with the same
``--method``/``--set``/``--params`` applied to each) and compared with what it recorded;
one row per recording. A file that cannot be read, or holds no frame, is reported on its
row and counts as a difference: a suite that silently skips a case proves nothing. The
replays are not logged anywhere (no viewer, no file): only their results count here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ccs_pose.reach import OUTSIDE_RECORDING

from ..errors import UserError
from ..reports.diff import AgreementTolerance, diff_runs


@dataclass
class Row:
    name: str
    frames: int = 0
    differ: int = 0
    outside: int = 0
    problem: str | None = None
    changes: list[str] = field(default_factory=list)

    @property
    def agree(self) -> bool:
        return self.problem is None and self.differ == 0 and self.frames > 0

    def cells(self) -> tuple[str, ...]:
        if self.problem is not None:
            return (self.name, "-", "-", "-", self.problem)
        verdict = "agree" if self.agree else _short(self.changes[0]) + (
            f" (+{len(self.changes) - 1} more)" if len(self.changes) > 1 else "")
        return (self.name, str(self.frames), str(self.differ), str(self.outside), verdict)

    @property
    def word(self) -> str:
        return "agree" if self.agree else ("unreadable" if self.problem else "DIFFERS")


def _short(text: str, n: int = 90) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def recordings_in(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise UserError(f"{folder}: no such folder")
    files = sorted(p for p in folder.iterdir() if p.suffix == ".rrd" and p.is_file())
    if not files:
        raise UserError(f"{folder}: no .rrd recordings in it")
    return files


def replay_folder(folder: Path, params_for: Callable[[Any], Any], tol: AgreementTolerance,
                  on_row: Callable[[Row], None] | None = None) -> list[Row]:
    """One row per recording of ``folder``; ``params_for(recorded Params)`` gives the replay's."""
    from ..recording.recorder import record_recording
    from .rrd import open_recording

    rows = []
    for path in recordings_in(folder):
        row = Row(path.name)
        try:
            with open_recording(path) as recording:
                recording.require_frames()
                params = params_for(recording.params)
                stats = record_recording(recording, None, params)  # None: nothing logged
                recorded = recording.results()
                if recording.truncated_at is not None:
                    row.changes.append(f"cut short at byte {recording.truncated_at}")
            diffs = diff_runs({s: r for s, r in recorded.items() if s in stats.results}, stats.results, tol)
            row.frames = len(diffs)
            row.differ = sum(not d.agree for d in diffs)
            row.outside = sum((d.b or {}).get("status") == OUTSIDE_RECORDING for d in diffs)
            row.changes += [f"frame {d.seq} ({d.name}): {'; '.join(d.changes)}" for d in diffs if not d.agree]
            if row.frames == 0:
                row.problem = "no complete frame to replay"
        except UserError as e:
            row.problem = "unreadable: " + str(e).removeprefix(f"{path}: ")
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def table(rows: list[Row]) -> str:
    head = ("recording", "frames", "differ", "outside", "result")
    cells = [r.cells() for r in rows]
    widths = [max(len(c[i]) for c in [head, *cells]) for i in range(len(head) - 1)]

    def fmt(c: tuple[str, ...]) -> str:
        return "  ".join([*(x.ljust(w) for x, w in zip(c[:-1], widths)), c[-1]]).rstrip()

    return "\n".join([fmt(head), fmt(tuple("-" * w for w in widths) + ("-" * 6,)), *(fmt(c) for c in cells)])


def summary(rows: list[Row]) -> str:
    bad = [r for r in rows if not r.agree]
    frames = sum(r.frames for r in rows)
    if not bad:
        return f"{len(rows)} recordings, {frames} frames: all agree"
    return (f"{len(rows)} recordings, {frames} frames: {len(bad)} "
            f"{'differ' if len(bad) != 1 else 'differs'} or could not be replayed ({', '.join(r.name for r in bad)})")
