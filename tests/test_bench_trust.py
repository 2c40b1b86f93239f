"""``ccs-viz bench trust``: each pose, trusted or not, counted once against the truth."""

import subprocess
import sys

from click.testing import CliRunner

from ccs_viz.bench.trust import Judged, kind_of, reason_tally, table
from ccs_viz.cli import cli


def test_kinds_follow_the_larger_error():
    assert kind_of(0.5, 0.3, 2.0, 1.0) == "good"
    assert kind_of(2.5, 0.3, 2.0, 1.0) == "bad"
    assert kind_of(0.5, 6.0, 2.0, 1.0) == "gross"
    assert kind_of(11.0, 0.1, 2.0, 1.0) == "gross"


def _row(trusted, kind, reason="", condition="dark"):
    return Judged("0000", condition, "default", 6, trusted, 1.0, 1.0, kind, reason)


def test_the_table_and_the_rules_that_untrusted_good_poses():
    rows = [_row(True, "good"), _row(False, "good", "untrusted pose: dark crop: rotation uncertain by 1.2° > 1°"),
            _row(False, "gross", "untrusted pose: dark crop: rotation uncertain by 3.0° > 1°; reprojection 2 px > 1.5"),
            _row(True, "bad", condition="led")]
    lines = table(rows, "condition")
    dark = next(s for s in lines if s.split()[0] == "dark").split()
    assert dark[1:9] == ["3", "|", "1", "0", "0", "|", "1", "0"] and dark[9] == "1"
    tally = "\n".join(reason_tally(rows))
    # the rotation rule untrusted one good and one gross pose; alone, only the good one
    assert "    1    0     1 |                 1    0     0  dark crop: rotation uncertain by #° > #°" in tally


def test_bench_trust_runs_a_simulated_set(tmp_path):
    from ccs_pose.sim import simulate_dataset

    simulate_dataset(tmp_path / "s", 4, 3, boxes_always=True)
    res = CliRunner().invoke(cli, ["bench", "trust", str(tmp_path / "s"), "--no-depth", "--list", "loose"],
                             catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "4 frames" in res.output and "untrusted because" in res.output and "loose:" in res.output
    total = next(s for s in res.output.splitlines() if s.split()[:1] == ["all"]).split()
    assert int(total[1]) == sum(int(total[i]) for i in (3, 4, 5, 7, 8, 9))


def test_the_sigma_table_scores_each_centre_in_its_sigma():
    """A centre whose error is its σ scores 1.0 (honest); one 4σ off in u counts one axis of two beyond 3.29σ."""
    import numpy as np

    from ccs_viz.bench.trust import Centre, robust_scale, sigma_table

    honest = [Centre(5, "edges", 0.2, 6.0, 96, (1.0, -1.0), (1.0, 1.0)) for _ in range(9)]
    wild = Centre(1, "edges", 0.2, 20.0, 96, (4.0, 0.0), (4.0, 0.0))
    rows = [Judged(f"{i:04d}", "led", "default", 6, True, 0.5, 0.2, "good", "", (c,))
            for i, c in enumerate([*honest, wild])]
    truths = {r.frame: {"t_mm": [0.0, 0.0, 350.0], "rim_cnr": 12.0} for r in rows}
    lines = sigma_table(rows, truths)
    sleeve = next(s for s in lines if s.split()[:2] == ["circle", "5"]).split()
    assert sleeve[2:7] == ["9", "|", "1.00", "0.0%", "|"]
    bore = next(s for s in lines if s.split()[:2] == ["circle", "1"]).split()
    assert bore[5] == "50.0%"  # per image axis: 4σ in u, none in v
    assert robust_scale(np.array([[1.0, 1.0]] * 9 + [[50.0, 50.0]])) == np.sqrt(1 / 0.4549)


def test_bench_trust_sigma_runs_a_simulated_set(tmp_path):
    from ccs_pose.sim import simulate_dataset

    simulate_dataset(tmp_path / "s", 4, 5, boxes_always=True)
    res = CliRunner().invoke(cli, ["bench", "trust", str(tmp_path / "s"), "--sigma"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "z vs truth RMS" in res.output and "source edges" in res.output


def test_a_folder_that_is_no_dataset_is_one_line(tmp_path):
    (tmp_path / "0000.png").write_bytes(b"")  # a frame but no calibration.json
    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "bench", "trust", str(tmp_path)],
                       capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    missing = tmp_path / "calibration.json"
    assert p.stderr.strip().splitlines() == [f"ccs-viz: error: {missing}: calibration file missing"]
