"""Grid search (thesis §4.7): axes, split, the selection rule by hand, and the CLI end to end."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from ccs_pose.batch import load_frames, run_all
from ccs_pose.dataset import write_calibration, write_frame
from ccs_pose.frame import Truth
from ccs_pose.geometry import rotation_from_euler_deg
from ccs_pose.model import CIRCLES
from ccs_pose.params import Params
from ccs_pose.tuning import Axis, CellScore, grid_cells, parse_axis, score_results, select, split_names

from drawing import INTR, draw_socket, project_mm


def test_tune_axis_parsing_inclusive_and_validated():
    assert parse_axis("gamma", "0.1:1.0:0.1").values == (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    assert parse_axis("block-size", "5:21:2").values == (5, 7, 9, 11, 13, 15, 17, 19, 21)
    assert parse_axis("canny_low", "100,150").values == (100.0, 150.0)
    with pytest.raises(ValueError, match="block_size must be odd"):
        parse_axis("block_size", "4:8:2")
    with pytest.raises(ValueError, match="unknown parameter"):
        parse_axis("gama", "0.1:1:0.1")
    with pytest.raises(ValueError, match="start:stop:step"):
        parse_axis("gamma", "0.1:1")


def test_tune_grid_order_and_split_deterministic():
    cells = grid_cells([Axis("gamma", (0.5, 0.7)), Axis("block_size", (11, 13, 15))])
    assert len(cells) == 6 and cells[1] == {"gamma": 0.5, "block_size": 13}
    names = [f"{i:04d}" for i in range(240)]
    tr, va = split_names(names, 0.5, seed=7)
    assert (len(tr), len(va)) == (120, 120) and not set(tr) & set(va) and sorted(tr + va) == names
    assert split_names(names, 0.5, seed=7) == (tr, va)
    assert split_names(names, 0.5, seed=8) != (tr, va)


def _cell(values, counts):
    return CellScore(values, tuple(counts), 0, (0,) * 10)


def test_tune_selection_rule_on_a_hand_made_table():
    """10 frames per cell; 0.93 × 10 = 9.3, so a cell needs all 10 frames at >= 4 to be eligible."""
    cells = [
        _cell({"gamma": 0.5, "block_size": 11}, [8] * 6 + [6] * 3 + [3]),   # >=4: 9/10  (not eligible), >=6 9
        _cell({"gamma": 0.7, "block_size": 11}, [8] * 2 + [6] * 3 + [4] * 5),  # >=4 10, >=6 5
        _cell({"gamma": 0.5, "block_size": 13}, [6] * 7 + [4] * 3),          # >=4 10, >=6 7  <- best eligible
        _cell({"gamma": 1.0, "block_size": 13}, [6] * 7 + [5] * 3),          # >=4 10, >=6 7, farther from 0.7/13
        _cell({"gamma": 0.9, "block_size": 15}, [4] * 10),                   # >=4 10, >=6 0
    ]
    sel = select(cells, 0.93, {"gamma": 0.7, "block_size": 13})
    assert sel.threshold_met and sel.eligible == (1, 2, 3, 4)
    # cells 2 and 3 tie on >= 6 (7) and >= 4 (10); gamma 0.5 is nearer the default 0.7 than 1.0 -> cell 2
    assert sel.index == 2
    # lower the bar to 0.9: cell 0 (9/10 at >= 4, 9 at >= 6) becomes eligible and wins on >= 6
    assert select(cells, 0.9, {"gamma": 0.7, "block_size": 13}).index == 0
    # eligibility beats >= 6: cell 4 (0 frames at >= 6) is chosen over the ineligible cell 0
    only = select([cells[0], cells[4]], 0.93, {"gamma": 0.7, "block_size": 13})
    assert only.index == 1 and only.threshold_met
    # no cell eligible: the best >= 4 share is taken, and the fallback is reported
    fall = select([cells[0], _cell({"gamma": 0.1, "block_size": 5}, [8] * 5 + [0] * 5)], 0.93)
    assert not fall.threshold_met and fall.index == 0


def test_tune_selection_tie_goes_to_nearest_default():
    a = _cell({"gamma": 0.3, "block_size": 13}, [6] * 10)
    b = _cell({"gamma": 0.6, "block_size": 13}, [6] * 10)
    c = _cell({"gamma": 1.0, "block_size": 13}, [6] * 10)
    assert select([a, b, c], 0.93, {"gamma": 0.7, "block_size": 13}).index == 1


def test_tune_score_counts_distinct_centres():
    res = [{"status": "ok", "circles": {"1": {}, "3": {}, "5": {}, "6": {}, "7": {}}},  # 1 and 3 share centre 0
           {"status": "no_pose", "circles": {"2": {}, "4": {}}},
           {"status": "ok", "circles": {str(c): {} for c in CIRCLES}}]
    c = score_results({"gamma": 0.7}, res)
    assert c.centres == (4, 1, 8) and c.n_pose == 2
    assert c.hist == (0, 1, 0, 0, 1, 0, 0, 0, 1)
    assert (c.n_at_least(4), c.n_at_least(6), c.n_at_least(8)) == (2, 1, 1)
    assert c.circle_detected[0] == 2 and c.circle_detected[9] == 1


@pytest.fixture(scope="module")
def drawn_dataset(tmp_path_factory):
    """Six frames drawn at known poses (tests/drawing.py), with truth and circles_px."""
    out = tmp_path_factory.mktemp("drawn")
    write_calibration(out, INTR)
    poses = [(0, 0, 0, (0, -10, 320)), (5, -8, 2, (10, 0, 300)), (-6, 10, -3, (-15, -5, 360)),
             (10, 5, 0, (0, 10, 280)), (0, -12, 5, (5, -20, 400)), (-8, 0, 8, (20, 0, 330))]
    for i, (rx, ry, rz, t) in enumerate(poses):
        f = draw_socket(rx, ry, rz, t, noise=2.0 + 2 * i, seed=i, name=f"{i:04d}")
        R, t = rotation_from_euler_deg(rx, ry, rz), np.asarray(t, float)
        px = {str(c): project_mm(np.array([[*CIRCLES[c].center_mm, 0.0]]), R, t)[0].tolist() for c in CIRCLES}
        write_frame(out, dataclasses.replace(
            f, truth=Truth(R, t, "led" if i % 2 == 0 else "dark", None, {"circles_px": px})))
    return out


def _run_tune(ds, out, jobs):
    from ccs_viz.cli import cli

    return CliRunner().invoke(cli, ["tune", str(ds), "--gamma", "0.5:0.7:0.2", "--block-size", "11:13:2",
                                    "--seed", "3", "--jobs", str(jobs), "--out", str(out), "--quiet"])


def test_tune_cli_jobs_1_and_2_agree_with_direct_runs(drawn_dataset, tmp_path):
    r1, r2 = _run_tune(drawn_dataset, tmp_path / "j1", 1), _run_tune(drawn_dataset, tmp_path / "j2", 2)
    assert r1.exit_code == 0, r1.output
    assert r2.exit_code == 0, r2.output
    rows1, rows2 = (list(csv.DictReader((tmp_path / d / "tune_grid.csv").read_text().splitlines()))
                    for d in ("j1", "j2"))
    assert rows1 == rows2 and len(rows1) == 4
    assert sum(int(r["chosen"]) for r in rows1) == 1
    # each CSV row equals a direct, single-process count on the training half
    train, _ = split_names([f"{i:04d}" for i in range(6)], 0.5, 3)
    loaded = load_frames(drawn_dataset, train)
    for row in rows1:
        p = Params().replace(gamma=row["gamma"], block_size=row["block_size"])
        direct = score_results({}, run_all(loaded, p))
        assert int(row["n_ge4"]) == direct.n_at_least(4)
        assert int(row["n_ge6"]) == direct.n_at_least(6)
        assert [int(row[f"frames_{k}_centres"]) for k in range(9)] == list(direct.hist)
    for name in ("heatmap_ge4.png", "heatmap_ge6.png", "curves_ge6.png", "tune.rrd"):
        assert (tmp_path / "j1" / name).stat().st_size > 1000
    from rerun.chunk import RrdReader

    entities = {c.entity_path for c in RrdReader(str(tmp_path / "j1" / "tune.rrd")).stream()}
    assert {"/tune/ge4", "/tune/ge6", "/tune/table", "/tune/curves/ge6/11", "/plots/heatmap_ge4"} <= entities
    assert "Validation: 3 frames" in r1.output and ">= 4 centres" in r1.output
    train_txt = (tmp_path / "j1" / "training.txt").read_text().split()
    val_txt = (tmp_path / "j1" / "validation.txt").read_text().split()
    assert train_txt == train and sorted(train_txt + val_txt) == [f"{i:04d}" for i in range(6)]


def test_eval_cli_names_file_scores_only_those_frames(drawn_dataset, tmp_path):
    from ccs_viz.cli import cli

    (tmp_path / "v.txt").write_text("0001\n0004\n# a comment\n\n0005\n")
    r = CliRunner().invoke(cli, ["eval", str(drawn_dataset), "--names", str(tmp_path / "v.txt"), "--quiet",
                                 "--json", str(tmp_path / "s.json")])
    assert r.exit_code == 0, r.output
    ev = json.loads((tmp_path / "s.json").read_text())["evaluations"][0]
    assert [f["frame"] for f in ev["frames"]] == ["0001", "0004", "0005"]
    (tmp_path / "bad.txt").write_text("0001\nnope\n")
    r = CliRunner().invoke(cli, ["eval", str(drawn_dataset), "--names", str(tmp_path / "bad.txt")])
    assert r.exit_code != 0 and "no ground truth" in str(r.exception)


def test_tune_cli_rejects_bad_axis(drawn_dataset):
    from ccs_viz.cli import cli

    r = CliRunner().invoke(cli, ["tune", str(drawn_dataset), "--axis", "nonsense=1:2:1"])
    assert r.exit_code != 0 and "unknown parameter" in str(r.exception)


def test_eval_cli_runs_pipeline_and_matches_results_file(drawn_dataset, tmp_path):
    """Running the pipeline in eval and scoring a saved result file give the same JSON."""
    from ccs_viz.cli import cli

    res = run_all(load_frames(drawn_dataset), Params())
    (tmp_path / "r.jsonl").write_text("".join(json.dumps(r) + "\n" for r in res))
    a = CliRunner().invoke(cli, ["eval", str(drawn_dataset), "--json", str(tmp_path / "a.json"), "--quiet"])
    b = CliRunner().invoke(cli, ["eval", str(drawn_dataset), "--results", str(tmp_path / "r.jsonl"),
                                 "--json", str(tmp_path / "b.json")])
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    ja, jb = (json.loads((tmp_path / n).read_text())["evaluations"][0] for n in ("a.json", "b.json"))
    assert ja["all"] == jb["all"]
    assert ja["all"]["n_frames"] == 6


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs Linux's /dev/full (a disk that is always full)")
def test_a_full_disk_is_one_line_not_a_traceback(drawn_dataset):
    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "run", str(drawn_dataset),
                        "--out", "/dev/full"], capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 2
    assert p.stderr.splitlines()[-1] == "ccs-viz: error: No space left on device" and "Traceback" not in p.stderr


@pytest.mark.parametrize("bench", ["pipeline", "tune"])
def test_bench_on_a_folder_without_frames_is_one_line(tmp_path, bench):
    from ccs_viz.cli import cli
    from ccs_viz.errors import UserError

    r = CliRunner().invoke(cli, ["bench", bench, "--dataset", str(tmp_path), "--frames", "2"])
    assert isinstance(r.exception, UserError) and str(tmp_path) in str(r.exception)  # main() prints it, exit 2


def _result(n_centres):
    """A result dict whose circles give exactly n distinct PnP centres (ids 1, 2, 5..10)."""
    ids = (1, 2, 5, 6, 7, 8, 9, 10)[:n_centres]
    return {"circles": {str(i): {} for i in ids}, "status": "no_pose"}


def test_leave_one_family_out_chooses_each_fold_without_its_family():
    """Cell A wins only because of family 'a'; every other fold must pick B, and a's fold picks B too."""
    from ccs_pose.tuning import leave_one_family_out

    families = ["a", "a", "b", "b", "c", "c"]
    values = [{"gamma": 0.5}, {"gamma": 0.7}]
    a_cell = [_result(8), _result(8), _result(6), _result(5), _result(6), _result(5)]  # >= 6: 4 of 6
    b_cell = [_result(4), _result(4), _result(6), _result(6), _result(6), _result(6)]  # >= 6: 4 of 6, closer to 0.7
    folds = leave_one_family_out(values, [a_cell, b_cell], families, min_share4=0.0)
    assert [f.family for f in folds] == ["a", "b", "c"]
    assert [f.held for f in folds] == [(0, 1), (2, 3), (4, 5)]
    # without 'a' B is better (4 of 4 at >= 6 against 2 of 4); without 'b' or 'c', A is (4 of 4 against 2 of 4)
    assert [f.selection.index for f in folds] == [1, 0, 0]
    assert folds[0].selection.cell.n_frames == 4
    with pytest.raises(ValueError, match="at least 2 families"):
        leave_one_family_out(values, [a_cell, b_cell], ["a"] * 6)
    with pytest.raises(ValueError, match="one result per frame"):
        leave_one_family_out(values, [a_cell[:5], b_cell], families)


def test_tune_leave_one_family_out_cli_scores_each_family_and_writes_the_table(tmp_path):
    from ccs_viz.cli import cli

    ds = tmp_path / "ds"
    r = CliRunner().invoke(cli, ["simulate", str(ds), "--frames", "6", "--seed", "4", "--conditions", "led,dark",
                                 "--family", "default", "--family", "real", "--family", "dark", "--boxes", "always",
                                 "--quiet"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["tune", str(ds), "--leave-one-family-out", "--method", "robust", "--axis",
                                 "edge_min_contrast=3,6", "--jobs", "1", "--quiet", "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader((tmp_path / "o" / "lofo.csv").read_text().splitlines()))
    assert [x["held_out"] for x in rows] == ["dark", "default", "real", "pooled", "in-sample", "base"]
    assert [int(x["n"]) for x in rows] == [2, 2, 2, 6, 6, 6]
    assert all(x["chosen"] for x in rows) and "Leave one family out, re-tuned per fold" in r.output
    # the pooled row is the three folds' frames together, each scored with its own fold's choice
    for key in ("ge4", "ge6", "ge8", "gross"):
        assert float(rows[3][key]) == pytest.approx(sum(float(x[key]) * int(x["n"]) for x in rows[:3]) / 6)
    # a dataset without families is refused in one line, before any work
    plain = tmp_path / "plain"
    CliRunner().invoke(cli, ["simulate", str(plain), "--frames", "2", "--seed", "1", "--quiet"])
    r = CliRunner().invoke(cli, ["tune", str(plain), "--leave-one-family-out", "--axis", "gamma=0.5,0.7",
                                 "--jobs", "1", "--quiet"])
    from ccs_viz.errors import UserError

    assert isinstance(r.exception, UserError) and "needs each truth's 'family'" in str(r.exception)


def test_bench_pipeline_quotes_the_thesis_method_beside_the_target():
    """The target line says how fast the host ran: the thesis's method on the same frames, timed in
    the same run, and the ratio of the medians (a slow host slows both, a slow method only its own)."""
    import re

    from ccs_viz.cli import cli

    r = CliRunner().invoke(cli, ["bench", "pipeline", "--frames", "1", "--repeat", "1"])
    assert r.exit_code == 0, r.output
    target = [ln for ln in r.output.splitlines() if ln.startswith("target: median total <= 5 ms")]
    m = re.search(r"\(([\d.]+) ms; the thesis's method ([\d.]+) ms in the same run, ratio ([\d.]+)\)$", target[0])
    assert m is not None, target
    robust, thesis, ratio = map(float, m.groups())
    assert thesis > 0 and abs(ratio - robust / thesis) <= 0.01 * ratio + 0.01
    thesis_alone = CliRunner().invoke(cli, ["bench", "pipeline", "--frames", "1", "--repeat", "1",
                                            "--method", "thesis"])
    assert "the thesis's method" not in thesis_alone.output.splitlines()[-1]  # no baseline against itself
