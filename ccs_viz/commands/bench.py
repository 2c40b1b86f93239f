"""``ccs-viz bench``: the benchmark commands quoted in issue notes.

Each subcommand lives next to what it measures and is imported only when invoked.
"""

from __future__ import annotations

import click

from ..lazy import LazyGroup

SUBCOMMANDS: dict[str, tuple[str, str, str]] = {
    "pipeline": ("ccs_viz.bench.pipeline", "bench_pipeline", "Pipeline time per 1280×720 frame, per stage."),
    "sim": ("ccs_viz.bench.sim", "bench_sim", "Simulator rendering speed at 1280×720 on one core."),
    "live": ("ccs_viz.bench.live", "bench_live",
             "Live sim → pipeline → .rrd throughput, bytes per frame, replay speed."),
    "handeye": ("ccs_viz.bench.handeye", "bench_handeye",
                "Hand-eye calibration and the socket in the base frame on simulated robot approaches."),
    "rrd": ("ccs_viz.bench.rrd", "bench_rrd",
            "Recording bytes per frame, replay frames/s, a 60-frame clip, JPEG vs H.264."),
    "crash": ("ccs_viz.bench.crash", "bench_crash", "kill -9 recording sessions at random moments; replay the files."),
    "overhead": ("ccs_viz.bench.overhead", "bench_overhead",
                 "CPU per frame of live folder --save against run, on the same frames."),
    "soak": ("ccs_viz.bench.soak", "bench_soak", "A long live session: resident memory and fps over time."),
    "tune": ("ccs_viz.bench.tune", "bench_tune", "Grid-search wall time (10 × 9 grid on 120 frames)."),
    "stack": ("ccs_viz.bench.stack", "bench_stack",
              "Temporal averaging of the crop on a still, dark socket: each frame alone against stacked."),
    "pose-budget": ("ccs_viz.bench.pose_budget", "bench_pose_budget",
                    "The robust method's orientation error taken apart on a simulated dataset's truth."),
    "depth-smear": ("ccs_viz.bench.depth_smear", "bench_depth_smear",
                    "The depth camera's smoothing σ the face's flat tops show (depth_smoothing_px)."),
    "plane-bound": ("ccs_viz.bench.plane_bound", "bench_plane_bound",
                    "The face plane's tilt error against its Cramér–Rao bound under the stereo noise."),
    "trust": ("ccs_viz.bench.trust", "bench_trust",
              "Trusted and untrusted poses against good, bad and gross ones, by condition."),
    "fuzz": ("ccs_viz.bench.fuzz", "bench_fuzz", "Coverage-guided fuzzing (Atheris) of one input parser, or all."),
}


@click.group(cls=LazyGroup, lazy=SUBCOMMANDS, section="Benchmarks")
def bench() -> None:
    """Benchmarks. Medians over repeated runs; the machine is shared and noisy."""
