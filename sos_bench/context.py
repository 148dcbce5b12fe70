"""The resources one scene's episodes share, built in one place: scene -> grid (through the
derived-data cache when asked) -> free-space test -> ray caster -> depth cameras.

    context = SceneContext.load("procedural:3", spec, cache=CacheSettings.from_env())
    context = SceneContext.from_scene(scene, spec)          # a Scene already loaded

The grid is ``compute_grid(scene, spec)`` whether or not it comes from the cache (the cache
never changes a result); its derived arrays (islands, the blocked mask of the free-space test)
are cached on the grid itself. A scene without a single navigable cell is refused with
``NoFreeSpaceError``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .cache import CacheSettings, cached_grid
from .camera import DepthCamera
from .errors import NoFreeSpaceError
from .grid import Grid, compute_grid
from .raycast import RayCaster
from .scenes import Scene, load_scene
from .spec import DEFAULT_SPEC, Spec

__all__ = ["SceneContext", "scene_grid"]


def scene_grid(
    scene: Scene, spec: Spec = DEFAULT_SPEC, *, cache: CacheSettings | None = None
) -> Grid:
    """``compute_grid(scene, spec)``, read from or stored in the cache when ``cache`` is given
    (``CacheSettings``; None: no cache). Raises NoFreeSpaceError when no cell is navigable."""
    grid = compute_grid(scene, spec) if cache is None else cached_grid(scene, spec, settings=cache)
    if not grid.free.any():
        hint = (
            "check the floor height and the up axis (sos-bench scenes info SCENE "
            "--floor-height Z --up y|z)"
        )
        if scene.kind == "mesh":
            from .scenes.meshes import inverted_normals_reason

            inverted = inverted_normals_reason(scene.vertices, scene.faces)
            hint = inverted.hint(hint) if inverted is not None else hint
        raise NoFreeSpaceError(
            scene.source, f"no navigable cell after eroding free space by the agent radius; {hint}"
        )
    return grid


@dataclass(frozen=True, eq=False)
class SceneContext:
    """What every episode of one scene shares: the scene, its grid, one Embree ray caster, the
    spec; and one DepthCamera per resolution (``camera``), all sharing the caster."""

    scene: Scene
    grid: Grid
    caster: RayCaster
    spec: Spec = DEFAULT_SPEC
    _cameras: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def load(
        cls,
        source: str,
        spec: Spec = DEFAULT_SPEC,
        *,
        cache: CacheSettings | None = None,
        up: str | None = None,
        floor_height: float | None = None,
    ) -> SceneContext:
        """The context of the SCENE argument ``source`` (``scenes.load_scene``: a mesh file, a
        ROS map YAML or procedural:SEED; ``up`` and ``floor_height`` apply to mesh files).
        cache: the grid cache to read and fill (None: compute the grid)."""
        scene = load_scene(source, up=up, floor_height=floor_height, spec=spec)
        return cls.from_scene(scene, spec, cache=cache)

    @classmethod
    def from_scene(
        cls, scene: Scene, spec: Spec = DEFAULT_SPEC, *, cache: CacheSettings | None = None
    ) -> SceneContext:
        """The context of a Scene already loaded (cache as in ``load``)."""
        return cls(
            scene=scene,
            grid=scene_grid(scene, spec, cache=cache),
            caster=RayCaster.from_scene(scene),
            spec=spec,
        )

    def camera(self, height: int = 128, width: int = 128) -> DepthCamera:
        """The cached DepthCamera rendering height x width images."""
        key = (int(height), int(width))
        cam = self._cameras.get(key)
        if cam is None:
            cam = DepthCamera(
                self.scene, self.spec, width=key[1], height=key[0], caster=self.caster
            )
            self._cameras[key] = cam
        return cam
