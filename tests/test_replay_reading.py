"""The fast replay read path: only the messages of the rows a replay reads (``reading.rows_index``),
a vet verdict remembered (``reading.rrd_vet``), frames rebuilt ahead on a thread
(``reading.prefetch``) — each must give the very frames and results of reading the whole file."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from sessions import record_to

from ccs_pose import Params
from ccs_pose.sim import SimSource
from ccs_viz.reading import rrd_vet
from ccs_viz.reading.prefetch import prefetched
from ccs_viz.reading.rrd import open_recording


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    """Eight frames of the simulated approach, tracked, everything logged."""
    path = tmp_path_factory.mktemp("reading") / "s.rrd"
    with SimSource("approach", frames=8, seed=3) as src:
        frames = list(src)
    record_to(path, frames, Params())
    return path


def _read(path: Path, small: bool | None = None) -> tuple[list, dict, dict, int | None]:
    with open_recording(path) as rec:
        if small is not None:
            assert (rec._rows_file is not None) == small  # read from the rows' messages alone, or not
        frames = list(rec.frames())
        return frames, rec.results(), rec.properties, rec.truncated_at


def _same_frames(a: list, b: list) -> None:
    assert [r.seq for r in a] == [r.seq for r in b] and a
    for x, y in zip(a, b):
        assert x.frame.name == y.frame.name and x.capture_ns == y.capture_ns
        assert np.array_equal(x.frame.image, y.frame.image)
        assert np.array_equal(x.frame.depth_mm, y.frame.depth_mm, equal_nan=True)
        assert x.frame.intrinsics == y.frame.intrinsics and x.frame.rects == y.frame.rects


def test_the_rows_file_and_the_whole_file_give_the_same_frames(session, monkeypatch):
    plan = rrd_vet.vet(session)
    assert plan.safe is None and plan.rows is not None and plan.properties["format"] == 3
    fast = _read(session, small=True)
    monkeypatch.setenv("CCS_VIZ_RRD_VET", "0")  # no vet: the whole file streamed, properties read here
    slow = _read(session, small=False)
    _same_frames(fast[0], slow[0])
    assert fast[1] == slow[1] and len(fast[1]) == 8
    assert fast[2] == slow[2] and fast[3] is None and slow[3] is None


def test_a_remembered_verdict_reads_as_the_first(session, monkeypatch, tmp_path):
    monkeypatch.setenv("CCS_VIZ_CACHE_DIR", str(tmp_path))
    first = _read(session, small=True)
    assert len(list((tmp_path / "vetted").iterdir())) == 1
    monkeypatch.setattr(rrd_vet, "_child", lambda path: pytest.fail("a remembered file was read by a child"))
    again = _read(session, small=True)
    _same_frames(first[0], again[0])
    assert first[1:] == again[1:]


def test_a_cut_file_recovers_its_complete_frames_either_way(session, monkeypatch, tmp_path):
    data = session.read_bytes()
    cut = tmp_path / "cut.rrd"
    # raw rows reach the file as they are made, the views in batches: a cut in the raw rows' stretch
    # (a third into this file) is one that loses frames
    cut.write_bytes(data[: len(data) // 3])
    fast = _read(cut, small=True)
    monkeypatch.setenv("CCS_VIZ_RRD_VET", "0")
    slow = _read(cut, small=False)
    _same_frames(fast[0], slow[0])
    assert 0 < len(fast[0]) < 8 and fast[3] == slow[3] == cut.stat().st_size
    assert fast[1] == slow[1]


def test_a_changed_file_is_vetted_again(session, tmp_path, monkeypatch):
    monkeypatch.setenv("CCS_VIZ_CACHE_DIR", str(tmp_path))
    copy = tmp_path / "c.rrd"
    copy.write_bytes(session.read_bytes())
    rrd_vet.vet(copy)
    copy.write_bytes(session.read_bytes()[:-100])  # other bytes: the verdict is not theirs
    calls = []
    real = rrd_vet._child
    monkeypatch.setattr(rrd_vet, "_child", lambda path: calls.append(path) or real(path))
    rrd_vet.vet(copy)
    assert calls


def test_prefetch_keeps_order_raises_where_the_generator_did_and_stops_when_closed():
    def gen():
        yield from range(5)
        raise ValueError("damaged")

    it = prefetched(gen(), ahead=2)
    assert [next(it) for _ in range(5)] == list(range(5))
    with pytest.raises(ValueError, match="damaged"):
        next(it)
    closed = threading.Event()

    def endless():
        try:
            k = 0
            while True:
                yield k
                k += 1
        finally:
            closed.set()

    it = prefetched(endless(), ahead=2)
    assert next(it) == 0
    it.close()
    assert closed.is_set()


def test_replay_no_log_compares_and_writes_nothing(session, tmp_path, monkeypatch):
    from click.testing import CliRunner

    from ccs_viz.cli import cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    res = CliRunner().invoke(cli, ["replay", str(session), "--compare", "--no-log"])
    assert res.exit_code == 0 and "8 agree" in res.output, res.output
    assert not list(tmp_path.rglob("*.rrd"))  # no viewer, no file in recordings/
    from ccs_viz.errors import UserError

    res = CliRunner().invoke(cli, ["replay", str(session), "--no-log"])
    assert isinstance(res.exception, UserError) and "is for --compare" in str(res.exception)
    res = CliRunner().invoke(cli, ["replay", str(session), "--compare", "--no-log", "-o", str(tmp_path / "x.rrd")])
    assert isinstance(res.exception, UserError) and "sink options" in str(res.exception)
    assert not (tmp_path / "x.rrd").exists()


def test_a_remembered_verdict_whose_spans_are_not_messages_reads_the_whole_file(session, monkeypatch, tmp_path):
    import json

    monkeypatch.setenv("CCS_VIZ_CACHE_DIR", str(tmp_path))
    first = _read(session, small=True)
    (verdict,) = (tmp_path / "vetted").iterdir()
    known = json.loads(verdict.read_text())
    known["rows"] = [[off + 1, n] for off, n in known["rows"]]  # not where the file's messages start
    verdict.write_text(json.dumps(known))
    again = _read(session, small=False)
    _same_frames(first[0], again[0])
    assert first[1:] == again[1:]
