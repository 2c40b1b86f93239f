"""What a simulated scene may vary, in one validated frozen object."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..frame import Intrinsics
from .car import N_CARS
from .lighting import CONDITIONS


@dataclass(frozen=True)
class SceneConfig:
    """Camera, conditions and ranges of the simulator. Units: pixels, mm, degrees."""

    width: int = 1280
    height: int = 720
    intrinsics: Intrinsics = field(default_factory=Intrinsics.zed_mini_hd720)
    """Default: a ZED Mini's rectified left camera at HD720 (fx = fy = 700)."""
    conditions: tuple[str, ...] = CONDITIONS
    """Lighting conditions frames cycle through (datasets, live source)."""
    distance_mm: tuple[float, float] = (200.0, 450.0)
    """Range of the socket's distance along the optical axis for random poses."""
    max_angle_deg: float = 15.0
    """Random poses draw roll, pitch and yaw each uniformly within ± this."""
    rect_jitter_px: float = 2.0
    """Standard deviation of each detector rectangle corner."""
    car: int | None = None
    """Which of the N_CARS car bodies surrounds the socket; None: chosen per frame by its seed."""
    depth: bool = True
    """Render the stereo depth map (False: frames carry no depth)."""
    sigma_disparity_px: float = 0.5
    """Stereo matching error behind the depth noise σ_Z = Z²·σ_d/(f·B)."""

    def __post_init__(self) -> None:
        problems = []
        if self.width < 64 or self.height < 64:
            problems.append(f"image size must be at least 64×64, got {self.width}×{self.height}")
        if not self.conditions:
            problems.append("conditions must not be empty")
        bad = [c for c in self.conditions if c not in CONDITIONS]
        if bad:
            problems.append(f"unknown condition(s) {', '.join(map(repr, bad))}; known: {', '.join(CONDITIONS)}")
        lo, hi = self.distance_mm
        if not 100.0 <= lo <= hi <= 3000.0:
            problems.append(f"distance_mm must satisfy 100 <= min <= max <= 3000, got {lo}:{hi}")
        if not 0.0 <= self.max_angle_deg <= 40.0:
            problems.append(f"max_angle_deg must be in [0, 40], got {self.max_angle_deg}")
        if self.rect_jitter_px < 0:
            problems.append(f"rect_jitter_px must be >= 0, got {self.rect_jitter_px}")
        if self.car is not None and not 0 <= self.car < N_CARS:
            problems.append(f"car must be None or 0..{N_CARS - 1}, got {self.car}")
        if self.sigma_disparity_px < 0:
            problems.append(f"sigma_disparity_px must be >= 0, got {self.sigma_disparity_px}")
        if problems:
            raise ValueError("invalid scene config: " + "; ".join(problems))
        object.__setattr__(self, "conditions", tuple(self.conditions))
        object.__setattr__(self, "distance_mm", (float(lo), float(hi)))
