"""Dataset recipes: named scene lists per split with episode counts and seeds (datasets/*.json).

A recipe is a JSON file ``datasets/NAME.json``: ``{"name", "description", "scenes_root",
"splits": {SPLIT: {"scenes", "episodes_per_scene", "seed"}}}``; a split may also name its
``"target_kind"`` (``point``, the default, or ``surface``: docs/spec.md section 16) and a list of
``"targets"`` (K per episode, cycled: the split's episodes are tour episodes, docs/spec.md
"Tour episodes").
Scene entries are SCENE arguments; when ``scenes_root`` is set (a folder, relative to the
folder that holds ``datasets/``: the repository root in a clone), file scenes are relative to it.
A committed episode set of a split lies at ``datasets/NAME/SPLIT.parquet``.

The recipes and committed splits are package data: ``sos_bench/data/datasets`` (in a clone, a
link to the top-level ``datasets/`` folder, their one copy; in a wheel or sdist, the files
themselves). ``SOS_BENCH_DATASETS`` overrides the recipes folder. So are the third-party
buildings a recipe uses: ``sos_bench/data/scenes`` (in a clone, a link to the top-level
``scenes/`` folder), beside the recipes folder, so that a recipe's ``"scenes_root": "scenes"``
finds them in a clone and in an installed package alike.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import DatasetError, did_you_mean
from .scenes import is_procedural_source

PACKAGED_DATASETS = Path(__file__).resolve().parent / "data" / "datasets"
"""The recipes and committed splits shipped with the package (package data)."""

PACKAGED_SCENES = Path(__file__).resolve().parent / "data" / "scenes"
"""The buildings shipped with the package (package data; each folder with its license and
SOURCE.txt, scenes/README.md): always a scene root (``episodes.resolve.scene_roots``)."""


def shared_scenes_dir(scenes_root: str = "../shared/scenes") -> Path:
    """Where a recipe's real scenes are: $SOS_BENCH_SCENES_DIR when set (another copy of them),
    else ``scenes_root`` relative to the folder holding the recipes folder (the repository root
    in a clone, ``sos_bench/data`` in an installed package: ``scenes`` is the packaged
    buildings, ``PACKAGED_SCENES``, in both)."""
    env = os.environ.get("SOS_BENCH_SCENES_DIR")
    return Path(env) if env else datasets_dir().resolve().parent / scenes_root


def datasets_dir() -> Path:
    return Path(os.environ.get("SOS_BENCH_DATASETS", PACKAGED_DATASETS))


@dataclass(frozen=True)
class Split:
    dataset: str
    name: str
    scenes: tuple[str, ...]
    episodes_per_scene: int
    seed: int
    sources: tuple[str, ...] = ()
    """The scene entries as the recipe writes them (``procedural:SEED``, paths below the scenes
    root), parallel to ``scenes``: what episode files record, the same on every machine."""
    target_kind: str = "point"
    """The kind of target the split's episodes have (``point`` or ``surface``)."""
    committed_sha256: str | None = None
    """The sha256 the recipe pins for the split's committed episode file (None: none committed)."""
    targets: tuple[int, ...] = ()
    """K per episode, cycled by the episode's index within its scene (a tour split); empty for a
    split of single-target episodes."""

    @property
    def committed_path(self) -> Path:
        return datasets_dir() / self.dataset / f"{self.name}.parquet"

    def committed_file(self) -> Path:
        """The committed episode file of the split, after checking its bytes against the
        recipe's pin (DatasetError when it is missing, not pinned, or edited)."""
        from .io_utils import file_sha256

        path = self.committed_path
        where = f"dataset {self.dataset!r} split {self.name!r}"
        if not path.is_file():
            raise DatasetError(
                f"{where} has no committed episode file ({path}); generate it with: sos-bench "
                f"generate --dataset {self.dataset} --split {self.name} --out FILE.parquet, "
                "then pass --episodes FILE.parquet"
            )
        if self.committed_sha256 is None:
            raise DatasetError(
                f"{path}: the recipe of {self.dataset!r} pins no sha256 for split {self.name!r} "
                "(committed_sha256), so the file cannot be trusted as the dataset; pass it "
                "with --episodes instead"
            )
        digest = file_sha256(path)
        if digest != self.committed_sha256:
            raise DatasetError(
                f"{path}: its sha256 {digest[:12]}... is not the {self.committed_sha256[:12]}... "
                f"that the recipe pins: the file was changed. Restore it (git checkout, or "
                f"reinstall sos-bench), or regenerate it with: sos-bench generate --dataset "
                f"{self.dataset} --split {self.name} --out FILE.parquet"
            )
        return path


@dataclass(frozen=True)
class Recipe:
    name: str
    description: str
    scenes_root: str | None
    splits: dict

    def split(self, name: str, scenes_dir: str | None = None) -> Split:
        if name not in self.splits:
            raise DatasetError(
                f"dataset {self.name!r} has no split {name!r}; its splits are "
                f"{', '.join(self.splits)}." + did_you_mean(name, self.splits)
            )
        entry = self.splits[name]
        root = (
            Path(scenes_dir)
            if scenes_dir
            else (shared_scenes_dir(self.scenes_root) if self.scenes_root else None)
        )
        scenes = tuple(
            s if is_procedural_source(s) or root is None else str(root / s) for s in entry["scenes"]
        )
        return Split(
            self.name,
            name,
            scenes,
            int(entry["episodes_per_scene"]),
            int(entry["seed"]),
            sources=tuple(entry["scenes"]),
            target_kind=str(entry.get("target_kind", "point")),
            committed_sha256=entry.get("committed_sha256"),
            targets=_targets(self.name, name, entry.get("targets", [])),
        )


def _targets(dataset: str, split: str, value: object) -> tuple[int, ...]:
    """A split's ``targets`` list: positive integers (tour_sampling checks the range)."""
    if not isinstance(value, list) or not all(
        isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in value
    ):
        raise DatasetError(
            f"dataset {dataset!r} split {split!r}: 'targets' must be a list of target counts "
            f"(positive integers), got {value!r}"
        )
    return tuple(value)


def dataset_names() -> list[str]:
    return sorted(p.stem for p in datasets_dir().glob("*.json"))


def load_recipe(name: str) -> Recipe:
    path = datasets_dir() / f"{name}.json"
    if not path.exists():
        names = dataset_names()
        raise DatasetError(
            f"unknown dataset {name!r}; known: {', '.join(names) or '(none)'}."
            + did_you_mean(name, names)
        )
    try:
        data = json.loads(path.read_text())
        return Recipe(
            name=data["name"],
            description=data.get("description", ""),
            scenes_root=data.get("scenes_root"),
            splits=dict(data["splits"]),
        )
    except (ValueError, KeyError, TypeError) as err:
        raise DatasetError(f"{path}: not a valid dataset recipe ({err})") from None


def recipe_scenes_root(dataset: str | None) -> Path | None:
    """Where the file scenes of the named recipe are on this machine (``shared_scenes_dir`` of
    its ``scenes_root``), or None when it names no known recipe or the recipe has no root."""
    if not dataset or dataset not in dataset_names():
        return None
    recipe = load_recipe(dataset)
    return shared_scenes_dir(recipe.scenes_root) if recipe.scenes_root else None


def portable_episodes_name(path: str | Path) -> str:
    """How a results file names its episode set: a committed split as ``DATASET/SPLIT.parquet``
    (relative to the recipes folder: the same on every machine, found again through the recipe),
    any other file or folder as it was given (the user's own files)."""
    try:
        return Path(path).resolve().relative_to(datasets_dir().resolve()).as_posix()
    except ValueError:
        return str(path)
