"""The benchmark specification v1: robot, camera, grid and sensor constants.

Every number that decides a ground-truth value lives here, and every artefact that depends on
one (grids, episode files, results) records the ``Spec`` it was made with. Defaults follow the
paper where it is explicit and Habitat's DD-PPO PointNav settings where it is silent.
See docs/spec.md for the meaning of each field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

SPEC_VERSION = "1"


@dataclass(frozen=True)
class Spec:
    agent_radius: float = 0.1
    """Robot footprint radius (m); free space is eroded by it."""
    agent_height: float = 1.5
    """Geometry above floor + agent_height does not block the robot (m)."""
    max_climb: float = 0.2
    """Geometry below floor + max_climb does not block the robot (m)."""
    max_slope_deg: float = 45.0
    """A surface counts as floor when its normal is within this angle of up."""
    camera_height: float = 1.25
    """Height of the camera centre above the floor (m)."""
    hfov_deg: float = 90.0
    """Horizontal field of view of the pinhole camera (degrees); pixels are square."""
    image_width: int = 128
    """Width of the reference image that defines the visibility rule's field of view (px)."""
    image_height: int = 128
    """Height of the reference image (px); with square pixels it sets the vertical FOV."""
    max_depth: float = 10.0
    """Depth images are z-depth clipped to [0, max_depth]; a ray that hits nothing reads
    max_depth."""
    sensor_range: float = 5.0
    """delta: a target farther than this on the floor plane is not observable (m)."""
    grid_resolution: float = 0.05
    """Side of an occupancy-grid cell (m)."""
    target_height_min: float = 0.5
    """Target heights are uniform in [target_height_min, target_height_max] above the floor (m)."""
    target_height_max: float = 1.5
    los_tolerance: float = 0.02
    """Line of sight is tested up to (distance - los_tolerance) short of the target (m)."""
    map_wall_height: float = 2.5
    """Height of the walls built from occupied/unknown cells of a 2D map (m)."""

    version: str = SPEC_VERSION

    def __post_init__(self) -> None:
        positive = [
            "agent_height",
            "camera_height",
            "hfov_deg",
            "max_depth",
            "sensor_range",
            "grid_resolution",
            "map_wall_height",
        ]
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"Spec.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ["agent_radius", "max_climb", "los_tolerance"]:
            if getattr(self, name) < 0:
                raise ValueError(f"Spec.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 < self.hfov_deg < 180:
            raise ValueError(f"Spec.hfov_deg must be in (0, 180), got {self.hfov_deg!r}")
        if self.image_width < 1 or self.image_height < 1:
            raise ValueError("Spec.image_width and Spec.image_height must be >= 1")
        if not self.max_climb < self.agent_height:
            raise ValueError("Spec.max_climb must be below Spec.agent_height")
        if not self.target_height_min <= self.target_height_max:
            raise ValueError("Spec.target_height_min must be <= Spec.target_height_max")

    @property
    def tan_half_hfov(self) -> float:
        return math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def tan_half_vfov(self) -> float:
        """Square pixels: the vertical half-FOV tangent scales with the image aspect."""
        return self.tan_half_hfov * self.image_height / self.image_width

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Spec:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown Spec field(s): {', '.join(unknown)}")
        return cls(**data)


DEFAULT_SPEC = Spec()
