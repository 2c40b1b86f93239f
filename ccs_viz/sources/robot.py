"""Where the robot is, beside each camera frame: ``--robot xarm:IP`` or ``--robot sim``.

``xarm:IP`` reads the TCP pose and the joint angles of a UFactory xArm through the
manufacturer's SDK (``xarm-python-sdk``, the ``robot`` extra) when each frame arrives. It only
ever reads: nothing here sends a motion, a mode or a state to the arm.

``sim`` is the modelled xArm 5 that flies the simulator's ``approach`` (``ccs_pose.sim``):
the simulator renders the camera where the arm's joints put it, and this replays the same
flight, frame by frame, from the same seed.
"""

from __future__ import annotations

import contextlib
import io
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ccs_pose.frame import Frame
from ccs_pose.robot.files import RobotPose
from ccs_pose.source_protocol import SourceError

XARM_PORT = 502
"""The xArm controller's TCP control port (the SDK's ``TCP_CONTROL_PORT``)."""
CONNECT_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class RobotSample:
    pose: RobotPose
    read_s: float
    """When it was read (``time.monotonic()``), to set beside the frame's capture time."""


class SimRobot:
    """The simulator's arm: sample i is the pose the arm held for the approach's frame i.

    Replays ``ccs_pose.sim.SimSource``'s approach loop (same seed, same random stream, same
    cell), so frame i's camera pose is exactly ``tcp_i · hand_eye`` (a test holds it to that).
    """

    name = "sim"

    def __init__(self, seed: int = 0, config: Any = None, approach_frames: int = 150) -> None:
        from ccs_pose.robot.cell import Cell
        from ccs_pose.sim import SceneConfig

        self.seed = int(seed)
        self.config = config if config is not None else SceneConfig()
        self.approach_frames = int(approach_frames)
        self.cell = Cell.for_seed(self.seed)
        self._flights = self._flown()
        self._poses: list[RobotPose] = []

    def _flown(self) -> Iterator[RobotPose]:
        from ccs_pose.sim.trajectory import robot_approach

        cfg = self.config
        rng = np.random.default_rng([self.seed, 0x7A1])
        kw = {"intrinsics": cfg.intrinsics, "width": cfg.width, "height": cfg.height}
        while True:
            flown = robot_approach(self.approach_frames, rng, cell=self.cell,
                                   max_angle_deg=min(12.0, cfg.max_angle_deg), **kw)
            for T, q in zip(flown.tcp, flown.joints_deg):
                yield RobotPose(T[:3, :3], T[:3, 3], q)

    def read(self, frame: Frame) -> RobotSample:
        while len(self._poses) <= frame.index:
            self._poses.append(next(self._flights))
        return RobotSample(self._poses[frame.index], time.monotonic())

    def close(self) -> None: ...


class XArmRobot:
    """A real xArm, read through its SDK; connecting fails in one line, and it never moves the arm
    (only ``get_position`` and ``get_servo_angle`` are called).

    The pose is the TCP the controller reports, with whatever TCP offset is set on it: a
    hand-eye calibration is relative to that TCP, so calibrate and run with the same setting.
    """

    def __init__(self, ip: str) -> None:
        self.name = f"xarm:{ip}"
        self.cell = None
        api = _import_sdk()
        try:  # the SDK would wait and log on its own: ask the port first, briefly
            with socket.create_connection((ip, XARM_PORT), timeout=CONNECT_TIMEOUT_S):
                pass
        except OSError as e:
            raise SourceError(f"xarm:{ip}: unreachable on port {XARM_PORT} ({e.strerror or e})") from None
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                self._arm = api(ip, do_not_open=True)
                self._arm.connect()
        except Exception as e:  # noqa: BLE001 - the SDK raises bare Exception
            why = str(e).splitlines()[0] if str(e) else repr(e)
            raise SourceError(f"xarm:{ip}: the SDK could not connect ({why})") from None

    def read(self, frame: Frame) -> RobotSample:
        from ccs_pose.geometry import rotation_from_euler_deg

        t = time.monotonic()
        code, pose = self._arm.get_position(is_radian=False)
        code_j, joints = self._arm.get_servo_angle(is_radian=False)
        if code != 0 or code_j != 0:
            raise SourceError(f"{self.name}: the arm answered with error code {code or code_j}")
        x, y, z, roll, pitch, yaw = (float(v) for v in pose[:6])
        R = rotation_from_euler_deg(roll, pitch, yaw)  # the SDK's RPY: R = Rz(yaw) Ry(pitch) Rx(roll)
        return RobotSample(RobotPose(R, np.array([x, y, z]), np.array(joints[:5], dtype=np.float64)), t)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._arm.disconnect()


class DatasetRobot:
    """A robot-driven dataset's own record: ``NAME_robot.json`` beside each frame."""

    def __init__(self, folder: str) -> None:
        from pathlib import Path

        self.folder = Path(folder)
        self.name = f"dataset:{folder}"
        self.cell = None
        truth = self.folder / "gt" / "hand_eye.json"
        if truth.is_file():  # a simulated dataset: show its true cell
            self.cell = _cell_from_truth(truth)

    def read(self, frame: Frame) -> RobotSample:
        from ccs_pose.dataset import DatasetError
        from ccs_pose.robot.files import read_robot

        try:
            pose = read_robot(self.folder, frame.name)
        except DatasetError as e:
            raise SourceError(str(e)) from None
        if pose is None:
            raise SourceError(f"{self.folder / frame.name}_robot.json: robot pose missing")
        return RobotSample(pose, time.monotonic())

    def close(self) -> None: ...


def _cell_from_truth(path: Any) -> Any:
    import json

    from ccs_pose.dataset import DatasetError
    from ccs_pose.robot.cell import Cell
    from ccs_pose.robot.files import parse_transform, read_hand_eye
    from ccs_pose.robot.transforms import make

    try:
        he = make(*read_hand_eye(path))
        sb = make(*parse_transform(json.loads(path.read_text()).get("socket_in_base"), "socket_in_base"))
    except (DatasetError, ValueError, OSError):
        return None
    return Cell(socket_in_base=sb, hand_eye=he)


def _import_sdk() -> Any:
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # it prints its version on import
            from xarm.wrapper import XArmAPI
    except ImportError:
        raise SourceError("--robot xarm needs the xArm SDK: pip install -e '.[robot]' (xarm-python-sdk)") from None
    return XArmAPI


def default_robot(kind: str, arg: str | None) -> str | None:
    """``sim`` for the simulator's approach (its arm flies it), ``dataset`` for a folder that has
    robot files, else none."""
    if kind == "sim" and arg in (None, "approach"):
        return "sim"
    if kind == "folder" and arg:
        from pathlib import Path

        if any(Path(arg).glob("*_robot.json")):
            return "dataset"
    return None


def open_robot(spec: str | None, *, seed: int = 0, kind: str = "sim", arg: str | None = None) -> Any:
    """``sim``, ``dataset``, ``xarm:IP`` or None (no robot), for the source ``kind ARG``."""
    if spec is None or spec == "none":
        return None
    if spec == "sim":
        if kind != "sim" or arg not in (None, "approach"):
            raise SourceError("--robot sim flies the simulator's approach: use it with 'live sim [approach]'")
        return SimRobot(seed)
    if spec == "dataset":
        if kind != "folder" or not arg:
            raise SourceError("--robot dataset reads NAME_robot.json beside the frames: "
                              "use it with 'live folder DATASET'")
        return DatasetRobot(arg)
    kind, _, ip = spec.partition(":")
    if kind != "xarm" or not ip.strip():
        raise SourceError(f"--robot expects sim, dataset, xarm:IP or none, got {spec!r}")
    return XArmRobot(ip.strip())


class RobotTap:
    """A frame source that reads the robot as each frame arrives (``samples[seq]``); everything
    else (name, errors, close, end reason) is the source's own."""

    def __init__(self, source: Any, robot: SimRobot | XArmRobot) -> None:
        self._source = source
        self.robot = robot
        self.samples: dict[int, tuple[RobotSample | None, Any, tuple[int, int]]] = {}
        """By position in the stream (the ``frame`` timeline): the robot's sample, the frame's
        intrinsics and size (not the frame: its image is the pipeline's to let go of)."""
        self.errors_robot: list[str] = []

    def __iter__(self) -> Iterator[Frame]:
        for seq, frame in enumerate(self._source):
            try:
                sample = self.robot.read(frame)
            except SourceError as e:  # a robot that stops answering: the frame goes on without it
                sample = None
                self.errors_robot.append(str(e))
            self.samples[seq] = (sample, frame.intrinsics, frame.size)
            yield frame

    def take(self, seq: int) -> tuple[RobotSample | None, Any, tuple[int, int]] | None:
        """The sample of stream position ``seq``, forgotten once taken (a long session stays small)."""
        return self.samples.pop(seq, None)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._source, name)

    def close(self) -> None:
        try:
            self._source.close()
        finally:
            self.robot.close()
