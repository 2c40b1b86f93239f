"""``ccs-viz bench fuzz PARSER --runs N``: coverage-guided fuzzing (Atheris) of one input parser.

Every parser of a file a stranger may hand over is a target: rectangle text, calibration,
depth as txt/npy/png, ``--params`` JSON, ``--set``, a dataset folder (read and run), an ONNX
model, an ``.rrd`` recording. Each input must end in a result or the parser's one-line
error (``DatasetError``, ``UserError``, ``DetectorError``); anything else — another
exception, a message of several lines — is a failure, counted and kept (the first few,
with the input, under ``--crashes``), and fuzzing goes on. A hang (``--timeout`` s per
input) or an input-driven allocation (``--rss-mb``) stops libFuzzer: reported as a failure too.

Fuzzing runs in a child process (``python -m ccs_viz.bench.fuzz PARSER ...``) because
libFuzzer ends its process when done; the child writes its counts to a JSON file the
command reads and prints. Seeds are valid inputs built at start (the ``.rrd`` seed is a
two-frame recording made by ``ccs-viz live folder ... --save``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import click

PARSERS = ("rect", "calib", "depth-txt", "depth-npy", "depth-png", "params", "set", "dataset", "onnx", "rrd")
KEEP_FAILURES = 5


@click.command("fuzz")
@click.argument("parser", type=click.Choice(PARSERS + ("all",)))
@click.option("--runs", type=click.IntRange(min=1), default=10_000, show_default=True, help="Inputs to try.")
@click.option("--seed", type=int, default=1, show_default=True, help="libFuzzer's random seed.")
@click.option("--timeout", "timeout_s", type=click.IntRange(min=1), default=10, show_default=True,
              help="Seconds one input may take before it counts as a hang.")
@click.option("--rss-mb", type=click.IntRange(min=256), default=2048, show_default=True,
              help="Resident memory (MB) beyond which an input counts as an input-driven allocation.")
@click.option("--crashes", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder for the inputs that failed (default: a temporary folder, printed).")
def bench_fuzz(parser: str, runs: int, seed: int, timeout_s: int, rss_mb: int, crashes: Path | None) -> None:
    """Fuzz PARSER (or all) with Atheris for --runs inputs; print cases tried and failures."""
    from ..errors import UserError

    try:
        import atheris  # noqa: F401
    except ImportError:
        raise UserError("bench fuzz needs atheris (Linux): pip install atheris, or pip install -e '.[fuzz]'") from None
    crashes = crashes or Path(tempfile.mkdtemp(prefix="ccs-viz-fuzz-"))
    total_fail = 0
    click.echo(f"{'parser':<10} {'cases':>8} {'failures':>8} {'seconds':>8}  first failure")
    for name in PARSERS if parser == "all" else (parser,):
        stats = _run_child(name, runs, seed, timeout_s, rss_mb, crashes / name)
        total_fail += stats["failures"]
        first = stats["examples"][0] if stats["examples"] else ""
        if stats["reader_aborts"]:
            first = (f"{stats['reader_aborts']} inputs abort Rerun's reader in-process; opened as ccs-viz opens "
                     f"them (its reading child) each ends in a result or one line. " + first)
        click.echo(f"{name:<10} {stats['cases']:>8} {stats['failures']:>8} {stats['seconds']:>8.1f}  {first}")
    click.echo(f"failing inputs kept in {crashes}" if total_fail else "no failures")
    if total_fail:
        sys.exit(1)


def _run_child(name: str, runs: int, seed: int, timeout_s: int, rss_mb: int, crashes: Path) -> dict:
    """Fuzz in child processes until ``runs`` inputs were tried; a child libFuzzer stopped is restarted.

    For ``rrd`` the child reads recordings in-process without the safety of the reading child
    (``reading.rows_stream``, a process per file): an input on which Rerun's reader aborts stops
    that child; it is then opened the way ccs-viz opens it (in its reading child) in a fresh process, which must end in
    a result or a one-line error; only when it does not is it a failure of ccs-viz.
    """
    crashes.mkdir(parents=True, exist_ok=True)
    total = {"cases": 0, "failures": 0, "examples": [], "reader_aborts": 0}
    t0 = time.monotonic()
    for attempt in range(MAX_RESTARTS):
        left = runs - total["cases"]
        if left <= 0:
            break
        stats_path = crashes / f"stats-{attempt}.json"
        artifacts = crashes / f"run{attempt}-"
        env = {**os.environ, "CCS_VIZ_RRD_VET": "0"}
        cmd = [sys.executable, "-m", "ccs_viz.bench.fuzz", name, str(left), str(stats_path), str(crashes),
               f"-seed={seed + attempt}", f"-runs={left}", f"-timeout={timeout_s}", f"-rss_limit_mb={rss_mb}",
               f"-artifact_prefix={artifacts}"]
        proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace",
                              env=env)
        stats = json.loads(stats_path.read_text()) if stats_path.is_file() else {"cases": 0, "failures": 0,
                                                                                "examples": []}
        total["cases"] += stats["cases"]
        total["failures"] += stats["failures"]
        total["examples"] += stats["examples"][: KEEP_FAILURES - len(total["examples"])]
        if proc.returncode == 0:
            continue
        # libFuzzer stopped: a hang, memory, or a native crash (Rerun's reader aborting)
        found = sorted(crashes.glob(f"run{attempt}-*"))
        why = _libfuzzer_reason(proc.stderr)
        if name == "rrd" and found and "deadly signal" in why and _vetted_ok(found[0]):
            total["reader_aborts"] += 1
            continue
        total["failures"] += 1
        total["examples"].insert(0, f"libFuzzer stopped after {stats['cases']} cases: {why}")
        if stats["cases"] == 0:
            break  # it cannot even start: restarting will not help
    total["seconds"] = time.monotonic() - t0
    return total


MAX_RESTARTS = 60


def _libfuzzer_reason(stderr: str) -> str:
    lines = [ln.strip() for ln in stderr.splitlines() if "ERROR: libFuzzer" in ln or "panicked" in ln
             or "Timeout" in ln or "out-of-memory" in ln]
    return " / ".join(lines[:2])[:200] if lines else (stderr.strip().splitlines() or ["no message"])[-1][:200]


def _vetted_ok(path: Path) -> bool:
    """Whether ccs-viz, opening the file as it does (its reading child), ends with a result or one line."""
    code = ("import sys\nfrom ccs_viz.reading.rrd import open_recording\nfrom ccs_viz.errors import UserError\n"
            "try:\n    with open_recording(sys.argv[1]) as r:\n        n = sum(1 for _ in r.frames())\n"
            "    print('frames', n)\nexcept UserError as e:\n    assert '\\n' not in str(e)\n    print('error', e)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=300)
    return proc.returncode == 0 and proc.stdout.startswith(("frames", "error"))


# ----------------------------------------------------------------------------- targets (child process)
def targets(work: Path) -> dict[str, Callable[[bytes], None]]:
    """PARSER → a function of the input's bytes that parses it the way ccs-viz does."""
    from ccs_pose import dataset
    from ccs_pose.batch import PIPELINE_ERROR, run_one
    from ccs_pose.params import Params

    from ..options import build_params

    folder = work / "ds"
    folder.mkdir(parents=True, exist_ok=True)
    counts: dict[str, int] = {}

    def write(name: str, data: bytes) -> Path:
        path = work / name
        path.write_bytes(data)
        return path

    def calib(data: bytes) -> None:
        write("calibration.json", data)
        dataset.read_calibration(work)

    def depth(suffix: str) -> Callable[[bytes], None]:
        def run(data: bytes) -> None:
            write(f"f_depth.{suffix}", data)
            try:
                dataset.read_depth(work, "f", (48, 64))
            finally:
                (work / f"f_depth.{suffix}").unlink()
        return run

    def params_file(data: bytes) -> None:
        build_params(None, write("params.json", data), ())

    def set_value(data: bytes) -> None:
        build_params(None, None, data.decode("utf-8", errors="replace").split("\x00"))

    def dataset_folder(data: bytes) -> None:
        shutil.rmtree(folder)
        folder.mkdir()
        # the input is the folder: files separated by NUL bytes, in this order
        parts = data.split(b"\x00\x00") + [b""] * 5
        suffix = (".png", ".jpg", ".bmp")[len(parts[1]) % 3]
        dsuffix = ("_depth.txt", "_depth.npy", "_depth.png")[len(parts[3]) % 3]
        for fname, content in (("calibration.json", parts[0]), (f"f{suffix}", parts[1]), ("f.txt", parts[2]),
                               (f"f{dsuffix}", parts[3])):
            (folder / fname).write_bytes(content)
        if parts[4]:
            (folder / "gt").mkdir(exist_ok=True)
            (folder / "gt" / "f.json").write_bytes(parts[4])
        for name, item in dataset.iter_frames(folder):
            res = run_one(name, item, Params())
            if res.get("failure") == PIPELINE_ERROR:
                raise AssertionError(res["reason"])

    def onnx_model(data: bytes) -> None:
        """In this process, capped (``_child``), without the vetting child: a model that hits the cap
        is then checked to be refused by the vetting child, as ccs-viz loads models."""
        from ccs_pose.detector import DetectorError, YoloDetector
        from ccs_pose.detector_vet import vet

        path = write("model.onnx", data)
        try:
            YoloDetector(path, backend="onnxruntime", vetted=True)
        except (MemoryError, DetectorError) as e:
            if isinstance(e, DetectorError) and "alloc" not in str(e).lower():
                raise
            counts["memory_capped"] = counts.get("memory_capped", 0) + 1
            if counts["memory_capped"] <= 3 and vet(path, "onnxruntime") is None:
                raise AssertionError("a model over the memory cap passed the vetting child") from None
            raise DetectorError("over the memory cap (refused by the vetting child)") from None

    def rrd(data: bytes) -> None:
        from ..reading.rrd import open_recording

        with open_recording(write("r.rrd", data)) as recording:
            recording.require_frames()
            for _ in recording.frames():
                pass
            recording.results()
            recording.runtime  # noqa: B018

    return {"rect": lambda data: dataset.read_rectangles(write("f.txt", data)), "calib": calib,
            "depth-txt": depth("txt"), "depth-npy": depth("npy"), "depth-png": depth("png"),
            "params": params_file, "set": set_value, "dataset": dataset_folder, "onnx": onnx_model, "rrd": rrd}


def seeds(name: str, work: Path) -> list[bytes]:
    """Valid inputs for ``name``: where the fuzzer starts."""
    import cv2
    import numpy as np

    from ccs_pose.params import Params

    rng = np.random.default_rng(0)
    depth = rng.uniform(300, 900, (48, 64)).astype(np.float32)
    image = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    calib = [b'{"fx": 700.0, "fy": 700.0, "cx": 32.0, "cy": 24.0, "dist": [0, 0, 0, 0, 0]}',
             b"[700, 700, 32, 24, 0.1, -0.2, 0, 0, 0.05]"]
    rect = [b"(10, 5) (50, 30) (12, 30) (48, 45)", b"(10, 5) (50, 30)", b""]
    if name == "rect":
        return rect
    if name == "calib":
        return calib
    if name == "depth-txt":
        return ["\n".join(" ".join(f"{v:.1f}" for v in row) for row in depth).encode(), b"nan inf 1.0\n2 3 4\n"]
    if name == "depth-npy":
        return [_npy(depth), _npy(depth.astype(np.float64)), _npy(np.zeros((2, 2), np.uint16))]
    if name == "depth-png":
        return [cv2.imencode(".png", depth.astype(np.uint16))[1].tobytes()]
    if name == "params":
        return [Params().to_json().encode(), b'{"gamma": 0.5, "method": "thesis"}']
    if name == "set":
        return [b"gamma=0.5", b"block_size=11\x00method=thesis", b"extra={\"a\": 1}"]
    if name == "dataset":
        png = cv2.imencode(".png", image)[1].tobytes()
        return [b"\x00\x00".join([calib[0], png, rect[0], _npy(depth)])]
    if name == "onnx":
        return [_tiny_onnx()]
    if name == "rrd":
        return [_tiny_recording(work, image, depth)]
    raise KeyError(name)


def _npy(a) -> bytes:
    import io

    import numpy as np

    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _tiny_onnx() -> bytes:
    """A YOLOv8-layout model (1, 6, N) small enough to fuzz: 64×64 input, 2 classes."""
    import numpy as np
    from onnx import TensorProto, helper, numpy_helper

    n = 8
    boxes = np.tile(np.array([[16], [16], [8], [8]], np.float32), (1, n))[None]
    nodes = [helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0, axes=[1, 2, 3]),
             helper.make_node("Reshape", ["m", "one"], ["m1"]),
             helper.make_node("Expand", ["m1", "sshape"], ["scores"]),
             helper.make_node("Concat", ["boxes", "scores"], ["output0"], axis=1)]
    graph = helper.make_graph(
        nodes, "tiny_yolo", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 6, n])],
        [numpy_helper.from_array(boxes, "boxes"), numpy_helper.from_array(np.array([1, 1, 1], np.int64), "one"),
         numpy_helper.from_array(np.array([1, 2, n], np.int64), "sshape")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    return model.SerializeToString()


def _tiny_recording(work: Path, image, depth) -> bytes:
    """Two 64×48 frames recorded by ``ccs-viz live folder DATASET --save`` (whatever the format is)."""
    from ccs_pose.dataset import write_calibration, write_frame
    from ccs_pose.frame import Frame, Intrinsics, Rectangles

    folder = work / "seed-ds"
    intr = Intrinsics(70.0, 70.0, 32.0, 24.0)
    write_calibration(folder, intr)
    for i in range(2):
        write_frame(folder, Frame(f"f{i}", image, depth, intr, Rectangles.from_numbers([10, 5, 50, 30])))
    out = work / "seed.rrd"
    subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "folder", str(folder),
                    "--save", str(out)],
                   check=True, capture_output=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    return out.read_bytes()


def _child(name: str, runs: int, stats_path: Path, crashes: Path, libfuzzer_args: list[str]) -> None:
    import atheris

    with atheris.instrument_imports(include=["ccs_pose", "ccs_viz"]):  # coverage of our code only: fast
        import ccs_pose.batch
        import ccs_pose.dataset
        import ccs_pose.detector
        import ccs_pose.frame
        import ccs_pose.limits
        import ccs_pose.params
        import ccs_pose.pipeline  # noqa: F401
        import ccs_viz.options
        import ccs_viz.reading.rrd  # noqa: F401
    from ccs_pose.dataset import DatasetError
    from ccs_pose.detector import DetectorError

    from ..errors import UserError

    expected = (DatasetError, UserError, DetectorError)
    if name == "onnx":  # as the vetting child runs a model: in a capped address space
        import resource

        from ccs_pose.limits import MAX_MODEL_MEMORY_BYTES

        resource.setrlimit(resource.RLIMIT_AS, (MAX_MODEL_MEMORY_BYTES, MAX_MODEL_MEMORY_BYTES))
    work = Path(tempfile.mkdtemp(prefix=f"ccs-viz-fuzz-{name}-"))
    target = targets(work)[name]
    corpus = work / "corpus"
    corpus.mkdir()
    seed_inputs = seeds(name, work)
    for i, data in enumerate(seed_inputs):
        (corpus / f"seed{i}").write_bytes(data)
    stats = {"parser": name, "cases": 0, "failures": 0, "examples": []}

    def save() -> None:
        stats_path.write_text(json.dumps(stats))

    def one(data: bytes) -> None:
        stats["cases"] += 1
        try:
            target(data)
        except expected as e:
            if "\n" in str(e).strip():
                _fail(stats, crashes, data, f"a {type(e).__name__} of several lines: {str(e)[:120]!r}")
        except Exception as e:  # noqa: BLE001 - the failure being hunted: counted, kept, fuzzing goes on
            _fail(stats, crashes, data, f"{type(e).__name__}: {' '.join(str(e).split())[:140]} "
                                        f"(at {traceback.extract_tb(e.__traceback__)[-1].name})")
        if stats["cases"] % 10 == 0 or stats["cases"] >= runs:
            save()

    for data in seed_inputs:  # warm up: the first call's lazy imports must not count against --timeout
        try:
            target(data)
        except Exception:  # noqa: BLE001 - a seed that fails is found again by the fuzzer
            pass
    save()
    max_len = max(len(s) for s in seed_inputs) * 2 + 64
    atheris.Setup([sys.argv[0], *libfuzzer_args, f"-max_len={max_len}", str(corpus)], one)
    atheris.Fuzz()


def _fail(stats: dict, crashes: Path, data: bytes, what: str) -> None:
    stats["failures"] += 1
    if len(stats["examples"]) < KEEP_FAILURES:
        stats["examples"].append(what)
        (crashes / f"failure-{stats['failures']}.bin").write_bytes(data)


if __name__ == "__main__":
    _child(sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[4]), sys.argv[5:])
