"""A cache of derived data (occupancy grids) that is expensive to recompute and never changes.

``cached_grid(scene, spec)`` returns exactly what ``grid.compute_grid(scene, spec)`` returns, read
from ``<cache>/grids/v<CACHE_FORMAT_VERSION>/<key>.npz`` when that file holds it, else computed
and stored there. The key is the sha256 of everything the grid depends on:

- the scene: the sha256 of its source file(s), the sha256 of the mesh as loaded (so the up axis
  chosen for a mesh file counts) and the floor height (``--floor-height``);
- the Spec (``Spec.to_dict()``, version included);
- the cache format version, the source code of the modules that compute a grid (``grid.py``,
  ``raycast.py``) and the versions of numpy, scipy and embreex.

So the cache cannot change a result: a stale entry is simply never looked up again.
A file that cannot be read, whose arrays do not match the key, scene and spec, or whose content
is not that of the sha256 it was stored with (an edited or damaged entry), is ignored and
rewritten: what the cache returns is what was computed. Writes go to a temporary file beside
the target and are renamed into place (``os.replace``), so concurrent writers (workers, Ray
tasks, several runs) are safe: a reader sees a whole file or none. A cache folder that cannot
be written is not an error (the grid is computed every time; one warning).

Location: ``$SOS_BENCH_CACHE``, else ``~/.cache/sos-bench``. Disable it with ``--no-cache`` or
``SOS_BENCH_NO_CACHE=1``. ``sos-bench cache info`` and ``sos-bench cache clear`` inspect and
empty it. Visibility fields are not cached: one candidate set G costs about 5 ms.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__, raycast
from . import grid as grid_module  # called as grid_module.compute_grid: tests patch it there
from .io_utils import atomic_write_bytes
from .scenes.scene import Scene
from .spec import DEFAULT_SPEC, Spec

CACHE_FORMAT_VERSION = "3"  # 2: islands derived from free, not stored; 3: a content digest
ENV_DIR = "SOS_BENCH_CACHE"
ENV_DISABLE = "SOS_BENCH_NO_CACHE"
_GRID_ARRAYS = {"free": np.bool_, "occupied": np.bool_, "floor": np.bool_}


def default_cache_dir() -> Path:
    """``$SOS_BENCH_CACHE`` if set, else ``~/.cache/sos-bench``."""
    root = os.environ.get(ENV_DIR)
    return Path(root).expanduser() if root else Path.home() / ".cache" / "sos-bench"


def _env_disabled() -> bool:
    return os.environ.get(ENV_DISABLE, "").strip().lower() not in ("", "0", "false", "no")


@dataclass(frozen=True)
class CacheSettings:
    """Whether to use the cache and where. root None: ``default_cache_dir()`` of the process
    that does the work (on a Ray cluster, each node's own cache unless SOS_BENCH_CACHE is set
    where the command runs: then that path is used everywhere, e.g. on a shared filesystem)."""

    enabled: bool = True
    root: str | None = None

    @classmethod
    def from_env(cls, *, disable: bool = False) -> CacheSettings:
        """The settings of this process: ``disable`` (``--no-cache``), SOS_BENCH_NO_CACHE and
        SOS_BENCH_CACHE."""
        return cls(
            enabled=not disable and not _env_disabled(), root=os.environ.get(ENV_DIR) or None
        )

    @property
    def directory(self) -> Path:
        return Path(self.root).expanduser() if self.root else default_cache_dir()


# --------------------------------------------------------------------------------------------
# Keys
# --------------------------------------------------------------------------------------------


def spec_digest(spec: Spec) -> str:
    return hashlib.sha256(json.dumps(spec.to_dict(), sort_keys=True).encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def _code_and_libraries() -> dict:
    from importlib import metadata  # slow to import; needed once per process

    code = hashlib.sha256()
    for module in (grid_module, raycast):
        try:
            if module.__file__ is None:  # no source file (frozen or zipped): name and version
                raise OSError
            code.update(Path(module.__file__).read_bytes())
        except OSError:
            code.update(f"{module.__name__}@{__version__}".encode())
    libraries = {}
    for name in ("numpy", "scipy", "embreex"):
        try:
            libraries[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            libraries[name] = "unknown"
    return {"code": code.hexdigest(), "libraries": libraries}


def grid_key(scene: Scene, spec: Spec | None = None) -> str:
    """The cache key of ``compute_grid(scene, spec)`` (hex sha256; see the module docstring)."""
    data = {
        "kind": "grid",
        "format": CACHE_FORMAT_VERSION,
        "scene_sha256": scene.sha256,
        "mesh_sha256": scene.mesh_sha256(),
        "floor_height": float(scene.floor_height).hex(),
        "spec": spec_digest(spec or DEFAULT_SPEC),
        **_code_and_libraries(),
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def grid_path(settings: CacheSettings, key: str) -> Path:
    return settings.directory / "grids" / f"v{CACHE_FORMAT_VERSION}" / f"{key}.npz"


# --------------------------------------------------------------------------------------------
# Grids
# --------------------------------------------------------------------------------------------


def cached_grid(
    scene: Scene, spec: Spec | None = None, *, settings: CacheSettings | None = None
) -> grid_module.Grid:
    """``compute_grid(scene, spec)``, through the cache (settings default: ``from_env()``)."""
    spec = spec or DEFAULT_SPEC
    settings = settings if settings is not None else CacheSettings.from_env()
    if not settings.enabled:
        return grid_module.compute_grid(scene, spec)
    key = grid_key(scene, spec)
    path = grid_path(settings, key)
    grid = _load_grid(path, key, scene, spec)
    if grid is None:
        grid = grid_module.compute_grid(scene, spec)
        _store_grid(path, key, grid)
    return grid


def _load_grid(path: Path, key: str, scene: Scene, spec: Spec) -> grid_module.Grid | None:
    """The grid stored at path, or None when it is missing, unreadable or not this grid's."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"][()]) != key:
                return None
            arrays = {name: data[name] for name in _GRID_ARRAYS}
            resolution = float(data["resolution"][()])
            origin = np.asarray(data["origin"])
            floor_height = float(data["floor_height"][()])
            stored_digest = str(data["digest"][()])
    except Exception:  # corrupt, truncated, not a zip, missing arrays: recompute and rewrite
        return None
    if stored_digest != _content_digest(key, arrays, resolution, origin, floor_height):
        return None  # an edited or damaged entry: never returned, recomputed and rewritten
    shape = arrays["free"].shape
    if (
        len(shape) != 2
        or any(
            a.shape != shape or a.dtype != dtype
            for (name, dtype), a in zip(_GRID_ARRAYS.items(), arrays.values(), strict=True)
        )
        or origin.shape != (2,)
        or origin.dtype != np.float64
        or resolution != float(spec.grid_resolution)
        or floor_height != float(scene.floor_height)
    ):
        return None
    return grid_module.Grid(
        free=arrays["free"],
        occupied=arrays["occupied"],
        floor=arrays["floor"],
        resolution=resolution,
        origin=origin,
        floor_height=floor_height,
    )


_warned_unwritable: set[Path] = set()  # cache folders already warned about (once each)


def _content_digest(
    key: str, arrays: dict, resolution: float, origin: np.ndarray, floor_height: float
) -> str:
    """sha256 of everything an entry returns: what ``_load_grid`` checks before returning it."""
    digest = hashlib.sha256(key.encode())
    for name in _GRID_ARRAYS:
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}{array.shape}{array.dtype}".encode())
        digest.update(array.tobytes())
    digest.update(np.float64(resolution).tobytes())
    digest.update(np.asarray(origin, dtype=np.float64).tobytes())
    digest.update(np.float64(floor_height).tobytes())
    return digest.hexdigest()


def _store_grid(path: Path, key: str, grid: grid_module.Grid) -> None:
    buf = io.BytesIO()
    arrays = {"free": grid.free, "occupied": grid.occupied, "floor": grid.floor}
    digest = _content_digest(key, arrays, grid.resolution, grid.origin, grid.floor_height)
    np.savez_compressed(
        buf,
        key=np.str_(key),
        digest=np.str_(digest),
        free=grid.free,
        occupied=grid.occupied,
        floor=grid.floor,
        resolution=np.float64(grid.resolution),
        origin=np.asarray(grid.origin, dtype=np.float64),
        floor_height=np.float64(grid.floor_height),
    )
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as err:
        if path.parent not in _warned_unwritable:
            warnings.warn(
                f"sos-bench cache {path.parent} is not writable ({err}); grids are "
                f"recomputed every time (set {ENV_DIR} or use --no-cache)",
                RuntimeWarning,
                stacklevel=3,
            )
            _warned_unwritable.add(path.parent)


# --------------------------------------------------------------------------------------------
# `sos-bench cache info | clear`
# --------------------------------------------------------------------------------------------


def _entries(directory: Path) -> list[Path]:
    grids = directory / "grids"
    if not grids.is_dir():
        return []
    return sorted(p for p in grids.rglob("*") if p.is_file())


def cache_info(directory: str | Path | None = None) -> dict:
    """{path, entries, bytes, enabled} of the cache folder (default: ``default_cache_dir()``)."""
    directory = Path(directory) if directory else default_cache_dir()
    files = [p for p in _entries(directory) if p.suffix == ".npz" and not p.name.startswith(".")]
    return {
        "path": str(directory),
        "entries": len(files),
        "bytes": sum(p.stat().st_size for p in _entries(directory)),
        "enabled": not _env_disabled(),
    }


def clear_cache(directory: str | Path | None = None) -> dict:
    """Delete every cache entry (the ``grids`` folder, nothing else); returns what was there."""
    directory = Path(directory) if directory else default_cache_dir()
    info = cache_info(directory)
    shutil.rmtree(directory / "grids", ignore_errors=True)
    with contextlib.suppress(OSError):
        directory.rmdir()  # only when now empty
    return info
