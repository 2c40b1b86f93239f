"""The replay read path: a child reads the file once and streams the rows (``reading.rows_child``,
``rows_stream``), frames are rebuilt ahead on a thread (``reading.prefetch``); what the replay
gets must be what the file holds, and a reader that dies mid-file must cost only the rest."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from sessions import record_to

from ccs_pose import Params
from ccs_pose.sim import SimSource
from ccs_viz.reading import rows_stream
from ccs_viz.reading.prefetch import prefetched
from ccs_viz.reading.rrd import open_recording


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, list]:
    """Eight frames of the simulated approach, tracked, everything logged; and the frames."""
    path = tmp_path_factory.mktemp("reading") / "s.rrd"
    with SimSource("approach", frames=8, seed=3) as src:
        frames = list(src)
    record_to(path, frames, Params())
    return path, frames


def _read(path: Path) -> tuple[list, dict, dict, int | None, str | None]:
    with open_recording(path) as rec:
        rec.require_frames()
        frames = list(rec.frames())
        return frames, rec.results(), rec.properties, rec.truncated_at, rec.damage


def _same_frames(a: list, b: list) -> None:
    assert [r.seq for r in a] == [r.seq for r in b] and a
    for x, y in zip(a, b):
        assert x.frame.name == y.frame.name and x.capture_ns == y.capture_ns
        assert np.array_equal(x.frame.image, y.frame.image)
        assert np.array_equal(x.frame.depth_mm, y.frame.depth_mm, equal_nan=True)
        assert x.frame.intrinsics == y.frame.intrinsics and x.frame.rects == y.frame.rects


def test_the_streamed_frames_hold_the_recorded_pixels_and_depth(recorded):
    path, source = recorded
    frames, results, props, truncated, damage = _read(path)
    assert len(frames) == len(source) == len(results) == 8 and truncated is None and damage is None
    assert props["format"] == 3 and props.get("closed")
    for got, want in zip(frames, source):
        st = got.frame.stored
        r = st.image
        assert got.frame.name == want.name
        assert np.array_equal(got.frame.image[r.y1:r.y2, r.x1:r.x2], want.image[r.y1:r.y2, r.x1:r.x2])
        d = st.depth
        assert np.allclose(got.frame.depth_mm[d.y1:d.y2, d.x1:d.x2], want.depth_mm[d.y1:d.y2, d.x1:d.x2],
                           atol=got.frame.depth_step_mm, equal_nan=True)


def test_the_child_and_an_in_process_reading_give_the_same_rows(recorded, monkeypatch):
    path, _ = recorded
    child = _read(path)
    monkeypatch.setenv("CCS_VIZ_RRD_VET", "0")  # the same reading code in this process (the fuzz bench's way)
    here = _read(path)
    _same_frames(child[0], here[0])
    assert child[1:] == here[1:]


def test_results_before_frames_and_frames_twice_read_again(recorded):
    path, _ = recorded
    with open_recording(path) as rec:
        results = rec.results()  # the opening reading is drained here: the frames need a new one
        a = list(rec.frames())
        b = list(rec.frames())
        assert len(results) == 8 and rec.dropped() == set()
    _same_frames(a, b)


def test_a_reader_that_dies_mid_file_keeps_the_frames_before_and_says_so(recorded, monkeypatch):
    path, _ = recorded
    full = _read(path)
    # the real child, aborting (as Rerun's reader does on a crafted chunk) after its 12th message
    dying = ("import os, sys\nfrom pathlib import Path\nfrom ccs_viz.reading.rows_child import Layout, messages\n"
             "for k, m in enumerate(messages(Path(sys.argv[1]), Layout.of_paths(), alone=True)):\n"
             "    if k == 12:\n        sys.stdout.buffer.flush(); os.abort()\n    sys.stdout.buffer.write(m)\n")
    monkeypatch.setattr(rows_stream, "_child_command", lambda p, layout: [sys.executable, "-c", dying, str(p)])
    frames, results, _, _, damage = _read(path)
    assert 0 < len(frames) < 8 and "crashed" in damage and "\n" not in damage
    _same_frames(frames, full[0][: len(frames)])
    assert all(full[1][s] == r for s, r in results.items())


def test_the_replay_imports_nothing_of_rerun_when_it_logs_nowhere(recorded):
    path, _ = recorded
    code = ("import sys\nfrom ccs_viz.cli import main\nsys.argv = ['ccs-viz', 'replay', sys.argv[1], '--compare', "
            "'--no-log']\ntry:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            "print('rerun' in sys.modules, 'pyarrow' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "False False" and "8 agree" in proc.stdout


def test_reader_internals_hold(recorded):
    """``rerun_internals.Reader`` reads with Rerun's bindings alone (the stand-in warning module) and
    gives the chunks the public ``rerun.chunk.RrdReader`` gives; fails when Rerun moves either."""
    path, _ = recorded
    code = ("import sys\nfrom ccs_viz.rerun_internals import Reader\nr = Reader(sys.argv[1], alone=True)\n"
            "chunks, _ = r.chunks(['/raw/frame', '/results/frame'])\n"
            "print(r.internal, sorted(m for m in sys.modules if m.split('.')[0] == 'rerun'), r.recordings(),\n"
            "      [(c.entity_path, c.num_rows) for c in chunks])\n")
    proc = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        public = RrdReader(str(path))
        want = [(c.entity_path, c.num_rows) for c in public.stream().filter(content=["/raw/frame", "/results/frame"])]
        apps = [s.application_id for s in public.recordings()]
    assert proc.stdout.strip() == f"True ['rerun', 'rerun.error_utils'] {apps} {want}"
    import rerun as rr

    from ccs_viz.rerun_internals import CHANNEL_U8, COLOR_MODEL_BGR

    assert (COLOR_MODEL_BGR, CHANNEL_U8) == (rr.ColorModel.BGR.value, rr.ChannelDatatype.U8.value)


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


def test_replay_no_log_compares_and_writes_nothing(recorded, tmp_path, monkeypatch):
    from click.testing import CliRunner

    from ccs_viz.cli import cli

    session, _ = recorded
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
