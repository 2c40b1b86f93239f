"""bench stack --trajectory drift: a hold, then a slow sideways drift at ``DRIFT_MM`` a frame, then a
jump to a new pose (what the stack must end on, or lag behind)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from ccs_pose.batch import load_truths
from ccs_pose.dataset import list_names
from ccs_viz.bench.stack import DRIFT_MM, drift_dataset


def test_drift_holds_then_creeps_sideways_then_jumps(tmp_path):
    drift_dataset(tmp_path, 5, 7, "dark", hold=2)
    names = list_names(tmp_path)
    t = [np.asarray(load_truths(tmp_path, names)[n]["t_mm"]) for n in names]
    assert len(names) == 5
    assert np.array_equal(t[0], t[1])  # the hold
    for a, b in ((t[1], t[2]), (t[2], t[3])):  # the drift: DRIFT_MM a frame, sideways, one heading
        assert abs(np.linalg.norm(b - a) - DRIFT_MM) < 1e-9 and abs(b[2] - a[2]) < 1e-9
    assert np.allclose(t[3] - t[2], t[2] - t[1])
    assert np.linalg.norm(t[4] - t[3]) > 5.0  # the next hold's random pose


def test_bench_stack_takes_parameter_overrides_and_refuses_a_bad_one_in_one_line(tmp_path):
    from click.testing import CliRunner

    from ccs_viz.cli import cli

    drift_dataset(tmp_path, 4, 7, "dark", hold=2)
    bad = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "bench", "stack", "--dataset",
                          str(tmp_path), "--set", "no_such_field=1"], capture_output=True, text=True, timeout=120,
                         check=False)
    assert bad.returncode == 2 and bad.stderr.startswith("ccs-viz: error: unknown parameter 'no_such_field'")
    assert bad.stderr.count("\n") == 1, bad.stderr
    ok = CliRunner().invoke(cli, ["bench", "stack", "--dataset", str(tmp_path), "--stack-frames", "2",
                                  "--set", "stack_still_image_px=0"], catch_exceptions=False)
    assert ok.exit_code == 0 and "stacked 2:" in ok.output and "reproduced exactly by a second run: yes" in ok.output
    # issue 19's targets, for each frame alone, stacked and at a full stack
    assert "issue 19's targets" in ok.output and "orientation RMS ≤ 0.3°" in ok.output
    assert ok.output.count("all 8 ≥ 85 %") == 1 and "stacked, place 2+" in ok.output


def test_bench_stack_refuses_an_unknown_family_and_several_scenes_on_a_moving_trajectory():
    from click.testing import CliRunner

    from ccs_viz.cli import cli

    bad = CliRunner().invoke(cli, ["bench", "stack", "--family", "default,no_such"])
    assert bad.exit_code == 2 and "--family: unknown no_such" in bad.output
    moving = CliRunner().invoke(cli, ["bench", "stack", "--trajectory", "approach", "--condition", "led,dark"])
    assert moving.exit_code == 2 and "only with --trajectory still" in moving.output
