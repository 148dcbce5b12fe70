"""Ceilings: the rule that gives a scene without one a ceiling (``ceiling: auto | none | HEIGHT``).

Real buildings have ceilings; ROS-map extrusions and collision meshes often do not, and a depth
camera then sees 10 m (its maximum) in the upper part of every frame, which no procedural
training scene shows. So the loader may add one ceiling: a downward-facing quad (two triangles,
normal -z) over the scene's x-y bounding box, appended after the scene's own faces.

Options (``parse_ceiling``):

* ``none``: add nothing; the scene is exactly what the source gives (its sha256 is unchanged).
* ``HEIGHT`` (a number, metres above the floor, > ``spec.agent_height``): add a ceiling there,
  whatever the scene already has.
* ``auto`` (the default), by scene kind:

  - ROS maps (2D extrusions): always, at ``map_ceiling_height(spec)`` = ``spec.map_wall_height``
    + ``CEILING_GAP`` (2.51 m with the defaults: the procedural apartments' height, 1 cm above
    the wall tops so no face of the ceiling coincides with a wall top).
  - procedural scenes: never; their generators build their own ceiling.
  - mesh files: when the upward rays of ``ceiling_cover`` find geometry over less than
    ``AUTO_MIN_COVER`` (half) of the scene's open floor; the ceiling is then ``CEILING_GAP``
    above the top of the mesh (its highest vertex), so it never cuts through a wall. A mesh
    whose grid would exceed the cell limit (``grid.grid_frame``, ``--max-cells``) is refused
    before those rays, whose number grows with the area as the grid's does.
  - other kinds (the analytic test scenes): never.

A ceiling above ``agent_height`` changes neither the occupancy grid nor the visibility ground
truth (line-of-sight segments run between the camera and targets, all below agent_height), only
what a depth camera sees. It does change the scene's identity: a scene with an added ceiling of
height h (above the floor) has ``sha256 = ceiling_digest(source_sha256, h)``, so an episode file
or a result made with one ceiling never matches a scene loaded with another.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import SceneError
from ..spec import Spec
from .scene import Scene

__all__ = [
    "AUTO_MIN_COVER",
    "CEILING_GAP",
    "CEILING_MODES",
    "COVER_SPACING",
    "DEFAULT_CEILING",
    "CeilingOption",
    "apply_ceiling",
    "ceiling_cover",
    "ceiling_digest",
    "map_ceiling_height",
    "parse_ceiling",
    "with_ceiling",
]

CEILING_MODES = ("auto", "none")
"""The named options; any other option is a HEIGHT in metres."""
DEFAULT_CEILING = "auto"
CEILING_GAP = 0.01  # m between the top of the walls (or mesh) and an added ceiling
AUTO_MIN_COVER = 0.5  # auto adds a ceiling to a mesh covered over less than this share
COVER_SPACING = 0.25  # m between the sample points of ceiling_cover


@dataclass(frozen=True)
class CeilingOption:
    """A parsed ``ceiling`` option: mode 'auto' | 'none' | 'height'; height in m for 'height'."""

    mode: str
    height: float | None = None

    @property
    def text(self) -> str:
        """The option as a user writes it: 'auto', 'none' or the height ('2.51')."""
        return f"{self.height:g}" if self.mode == "height" else self.mode


def parse_ceiling(
    option: str | float | CeilingOption | None, source: str = "--ceiling"
) -> CeilingOption:
    """'auto', 'none', a height (str or number, metres above the floor) or a CeilingOption."""
    if isinstance(option, CeilingOption):
        return option
    if option is None:
        return CeilingOption(DEFAULT_CEILING)
    text = str(option).strip().lower()
    if text in CEILING_MODES:
        return CeilingOption(text)
    try:
        height = float(text)
    except ValueError:
        raise SceneError(
            source,
            f"invalid ceiling {option!r}: use auto, none or a height in "
            "metres above the floor (e.g. 2.51)",
        ) from None
    if not math.isfinite(height) or height <= 0:
        raise SceneError(
            source,
            f"invalid ceiling height {option!r}: it must be a positive "
            "number of metres above the floor",
        )
    return CeilingOption("height", round(height, 3))


def map_ceiling_height(spec: Spec) -> float:
    """Height above the floor of the ceiling that ``auto`` gives a 2D-map extrusion (m)."""
    return round(spec.map_wall_height + CEILING_GAP, 3)


def ceiling_cover(scene: Scene, spec: Spec) -> tuple[float, int]:
    """(share of the open floor with geometry above it, number of open floor points).

    Sample points lie on a ``COVER_SPACING`` lattice over the scene's x-y bounding box, at
    floor + max_climb. A point is open floor when a downward ray meets, within 2 max_climb, a
    face whose normal is within max_slope_deg of up (as the grid's floor test), and an upward
    ray meets nothing, or first meets a downward-facing face above floor + agent_height (so
    points under tables and inside solids do not count). It is covered when that upward ray
    meets something. A scene with no open floor point has cover 1.0 (nothing to add a ceiling to).
    """
    from ..raycast import RayCaster

    lo, hi = scene.bounds[0, :2], scene.bounds[1, :2]
    xs = np.arange(lo[0] + COVER_SPACING / 2, hi[0], COVER_SPACING)
    ys = np.arange(lo[1] + COVER_SPACING / 2, hi[1], COVER_SPACING)
    gx, gy = np.meshgrid(xs, ys)
    start_z = scene.floor_height + spec.max_climb
    origins = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, start_z)])
    if len(origins) == 0:
        return 1.0, 0
    caster = RayCaster.from_scene(scene)
    t_dn, n_dn = caster.first_hit(
        origins, np.tile([0.0, 0.0, -1.0], (len(origins), 1)), tfar=2.0 * spec.max_climb
    )
    n_len = np.maximum(np.linalg.norm(n_dn, axis=1), 1e-30)
    floor = np.isfinite(t_dn) & (n_dn[:, 2] >= math.cos(math.radians(spec.max_slope_deg)) * n_len)
    t_up, n_up = caster.first_hit(origins, np.tile([0.0, 0.0, 1.0], (len(origins), 1)))
    hit = np.isfinite(t_up)
    headroom = ~hit | ((n_up[:, 2] < 0) & (t_up > spec.agent_height - spec.max_climb))
    open_floor = floor & headroom
    count = int(open_floor.sum())
    if count == 0:
        return 1.0, 0
    return float((open_floor & hit).sum() / count), count


def ceiling_digest(source_sha256: str, height: float) -> str:
    """The sha256 of a scene whose loader added a ceiling ``height`` m above its floor."""
    return hashlib.sha256(f"{source_sha256}+ceiling:{height:.3f}".encode()).hexdigest()


def with_ceiling(scene: Scene, height: float) -> Scene:
    """``scene`` with a downward quad ``height`` m above its floor over its x-y bounding box."""
    (x0, y0), (x1, y1) = scene.bounds[0, :2], scene.bounds[1, :2]
    z = scene.floor_height + height
    quad = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float64)
    n = len(scene.vertices)
    faces = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.int32) + n  # clockwise from above: -z
    return replace(
        scene,
        vertices=np.concatenate([scene.vertices, quad]),
        faces=np.concatenate([scene.faces, faces]),
        sha256=ceiling_digest(scene.source_sha256, height),
        ceiling=float(height),
        source_sha256=scene.source_sha256,
    )


def apply_ceiling(scene: Scene, option: str | float | CeilingOption | None, spec: Spec) -> Scene:
    """The scene as the ``ceiling`` option makes it (see the module docstring)."""
    choice = parse_ceiling(option, scene.source)
    if choice.mode == "none":
        return scene
    if choice.mode == "height":
        if choice.height is None:
            raise SceneError(scene.source, "ceiling mode 'height' needs a height in metres")
        if choice.height <= spec.agent_height:
            raise SceneError(
                scene.source,
                f"ceiling height {choice.height:g} m must be above "
                f"agent_height ({spec.agent_height:g} m), or it would block the "
                "robot",
            )
        return with_ceiling(scene, choice.height)
    if scene.kind == "rosmap":
        return with_ceiling(scene, map_ceiling_height(spec))
    if scene.kind == "mesh":
        from ..grid import grid_frame

        grid_frame(scene, spec)  # the cell limit before the cover's rays, which scale alike
        cover, _ = ceiling_cover(scene, spec)
        if cover < AUTO_MIN_COVER:
            top = float(scene.bounds[1, 2])
            height = round(max(top - scene.floor_height, spec.agent_height) + CEILING_GAP, 3)
            return with_ceiling(scene, height)
    return scene
