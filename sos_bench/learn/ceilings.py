"""Ceiling randomisation for training: no policy may depend on the ceiling a scene happens to have.

Procedural scenes always have a ceiling just above their walls (2.51 m); scanned meshes and
2D-map extrusions have none, a partial one, or one with holes; real buildings have ceilings at
2.3-3.5 m and above. A policy trained on one ceiling learns to read it (the shipped v1 `sos` lost
half its success on real buildings without one: docs/training.md). So each training scene is
seen in several ceiling variants, chosen afresh at every reset:

* ``none`` (probability ``p_none``): the scene's own top ceiling removed (``without_ceiling``),
  the camera sees max_depth above the walls;
* a flat ceiling at a height uniform in [``height_min``, ``height_max``] m above the floor;
* with probability ``p_holes`` that ceiling is tiled (tile side uniform in ``tile_range``) and a
  share uniform in ``hole_share`` of the tiles is missing, as in scanned meshes.

Variant 0 is always the scene as it is; the others are drawn once per scene from a seed (so a
run's variants are the same on every machine), and ``variants`` of them are built per scene
(each its own Embree scene). A ceiling at height_min >= 2 m lies above agent_height (1.5 m) and
above every target (target_height_max, 1.5 m), so neither the grid, nor the visibility ground
truth, nor any line of sight between the camera (1.25 m) and a target changes: only what the
depth camera sees. The variant shares the scene's grid.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

import numpy as np

from ..context import SceneContext
from ..raycast import RayCaster
from ..scenes import Scene

__all__ = [
    "CEILING_RANDOMISATION",
    "CeilingRandomisation",
    "ceiling_variant_contexts",
    "tiled_ceiling",
    "without_ceiling",
]

TOP_TOLERANCE = 1e-6  # m: a face within this of the scene's top counts as at the top


def without_ceiling(scene: Scene) -> Scene:
    """``scene`` without its ceiling: the downward-facing faces (normal -z) all of whose corners
    lie at the scene's top, when that top is a ceiling (at least 2 m above the floor). A scene
    whose top is not such a ceiling is returned as it is."""
    top = float(scene.bounds[1, 2])
    if top - scene.floor_height < 2.0:
        return scene
    tri = scene.triangles
    normal_z = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    at_top = np.all(tri[:, :, 2] >= top - TOP_TOLERANCE, axis=1)
    ceiling = at_top & (normal_z < 0)
    if not ceiling.any():
        return scene
    return replace(
        scene,
        faces=scene.faces[~ceiling],
        sha256=hashlib.sha256(f"{scene.sha256}-ceiling".encode()).hexdigest(),
    )


def tiled_ceiling(
    scene: Scene, height: float, tile: float | None = None, keep: np.ndarray | None = None
) -> Scene:
    """``scene`` with a downward-facing ceiling ``height`` m above its floor over its x-y bounds:
    one quad, or (``tile`` m given) a lattice of tiles of which only those where ``keep`` (bool
    [rows, cols], row = y index) is True are present."""
    (x0, y0), (x1, y1) = scene.bounds[0, :2], scene.bounds[1, :2]
    z = scene.floor_height + height
    if tile is None:
        xs, ys = np.array([x0, x1]), np.array([y0, y1])
        keep = np.ones((1, 1), bool)
    else:
        xs = np.append(np.arange(x0, x1, tile), x1)
        ys = np.append(np.arange(y0, y1, tile), y1)
        if keep is None or keep.shape != (len(ys) - 1, len(xs) - 1):
            raise ValueError(f"keep must be bool [{len(ys) - 1}, {len(xs) - 1}]")
    rows, cols = np.nonzero(keep)
    corners = np.stack(
        [
            np.column_stack([xs[cols], ys[rows]]),
            np.column_stack([xs[cols + 1], ys[rows]]),
            np.column_stack([xs[cols + 1], ys[rows + 1]]),
            np.column_stack([xs[cols], ys[rows + 1]]),
        ],
        axis=1,
    )  # [T, 4, 2]
    quads = np.concatenate([corners, np.full((*corners.shape[:2], 1), z)], axis=2).reshape(-1, 3)
    base = len(scene.vertices) + 4 * np.arange(len(rows), dtype=np.int32)[:, None]
    faces = np.concatenate([base + np.array([0, 2, 1]), base + np.array([0, 3, 2])])  # -z
    digest = hashlib.sha256(
        f"{scene.sha256}+ceiling:{height:.3f}:{tile}:{np.packbits(keep).tobytes().hex()}".encode()
    ).hexdigest()
    return replace(
        scene,
        vertices=np.concatenate([scene.vertices, quads]),
        faces=np.concatenate([scene.faces, faces.astype(np.int32)]),
        sha256=digest,
    )


@dataclass(frozen=True)
class CeilingRandomisation:
    """The distribution of ceiling variants (module docstring); heights and sizes in metres."""

    variants: int = 6
    p_none: float = 0.3
    height_min: float = 2.2
    height_max: float = 3.6
    p_holes: float = 0.4
    tile_range: tuple[float, float] = (0.6, 2.0)
    hole_share: tuple[float, float] = (0.05, 0.35)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.variants < 1:
            raise ValueError("variants must be >= 1 (variant 0 is the scene as it is)")
        if not 2.0 <= self.height_min <= self.height_max:
            raise ValueError("need 2.0 <= height_min <= height_max (above agent and targets)")

    def draw(self, scene: Scene, rng: np.random.Generator) -> Scene:
        """One variant of ``scene`` (never the scene as it is)."""
        bare = without_ceiling(scene)
        if rng.random() < self.p_none:
            return bare
        height = round(float(rng.uniform(self.height_min, self.height_max)), 3)
        if rng.random() >= self.p_holes:
            return tiled_ceiling(bare, height)
        tile = round(float(rng.uniform(*self.tile_range)), 2)
        (x0, y0), (x1, y1) = scene.bounds[0, :2], scene.bounds[1, :2]
        shape = (len(np.arange(y0, y1, tile)), len(np.arange(x0, x1, tile)))
        keep = rng.random(shape) >= rng.uniform(*self.hole_share)
        return tiled_ceiling(bare, height, tile, keep)

    def scenes(self, scene: Scene) -> list[Scene]:
        """The ``variants`` scenes of ``scene``: itself, then variants drawn from a generator
        seeded by (``seed``, the scene's sha256), so the same on every machine."""
        key = int(hashlib.sha256(scene.sha256.encode()).hexdigest()[:16], 16)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, key]))
        return [scene] + [self.draw(scene, rng) for _ in range(self.variants - 1)]


CEILING_RANDOMISATION = CeilingRandomisation()
"""The distribution `sos-bench train` uses (``--ceilings random``)."""


def ceiling_variant_contexts(
    context: SceneContext, randomisation: CeilingRandomisation
) -> list[SceneContext]:
    """One SceneContext per variant of ``context.scene``; each shares ``context``'s grid and
    spec and has its own ray caster (variant 0 is ``context`` itself)."""
    variants = randomisation.scenes(context.scene)
    return [context] + [
        SceneContext(scene=s, grid=context.grid, caster=RayCaster.from_scene(s), spec=context.spec)
        for s in variants[1:]
    ]
