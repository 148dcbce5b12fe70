"""The results file: its schema, how it is built, validated and loaded, and its trajectories.

A results file (docs/spec.md) is one JSON object written by ``evaluate``::

    {"results_schema_version": "1", "sos_bench_version", "git_hash", "episodes_file",
     "episodes_sha256", "episodes_requested", "episodes_evaluated", "dataset" | null, "spec",
     "policy": {"id", "args", "name", ...}, "privileged", "seed", "max_steps",
     "max_episodes_per_scene", "conditions"?, "modes": {mode: block},
     "per_scene": {mode: {scene: block}},
     "episodes": [row, ...], "trajectories_file"?}

a ``block`` as ``metrics.aggregate`` makes it and a row with exactly the keys ``ROW_KEYS``. With
``--trajectories`` the poses live beside it in ``<out stem>.trajectories.parquet``.

The results of a tour episode set (episode schema v3) have ``results_schema_version`` "2"
(``TOUR_RESULTS_SCHEMA_VERSION``), rows with ``ROW_KEYS`` and then ``TOUR_ROW_KEYS``, and mode
blocks of ``metrics.TOUR_BLOCK_METRICS``; files of single-target sets are as they always were
(version "1"), and both are read.
``build_results`` makes the dict (its key order is the file's), ``validate_results`` checks what a
reader needs (the leaderboard, ``show --results``) and ``Results.load`` reads a file.
"""

from __future__ import annotations

import json
import math
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__
from .errors import SchemaError, SosBenchError
from .io_utils import OutputKind, atomic_path
from .metrics import METRICS, TOUR_METRICS, aggregate, per_scene
from .modes import Outcome

if TYPE_CHECKING:  # the schema module imports pyarrow, which results imports only when needed
    from .episodes.schema import EpisodeSetMetadata

__all__ = [
    "REQUIRED_KEYS",
    "RESULTS_SCHEMA_VERSION",
    "ROW_KEYS",
    "TOUR_RESULTS_SCHEMA_VERSION",
    "TOUR_ROW_KEYS",
    "Results",
    "ResultsError",
    "TrajectoryOverlay",
    "build_results",
    "git_hash",
    "load_results",
    "load_verified_results",
    "method_name",
    "read_trajectories",
    "recomputed_results",
    "trajectories_path",
    "trajectory_overlays",
    "validate_results",
    "verify_results",
    "write_trajectories",
]

RESULTS_SCHEMA_VERSION = "1"
TOUR_RESULTS_SCHEMA_VERSION = "2"
"""The version of the results of tour episode sets (their rows add ``TOUR_ROW_KEYS``)."""

#: The keys of one per-episode row, in the order they are written.
ROW_KEYS = (
    "episode_id",
    "scene_id",
    "mode",
    "success",
    "spl",
    "soft_spl",
    "path_length",
    "steps",
    "collisions",
    "outcome",
)

#: The keys a row of a tour episode adds after ``ROW_KEYS``, in the order they are written:
#: K, the targets seen (count), their indices in the order seen, each target's first-seen step
#: (-1: never), the tour metrics (``metrics``; order_regret null unless the episode succeeded)
#: and the episode's step budget. A tour row's ``spl`` is its tour SPL; its ``soft_spl`` null.
TOUR_ROW_KEYS = (
    "target_count",
    "targets_seen",
    "seen_order",
    "first_seen_steps",
    "progress",
    "tour_spl",
    "ppl",
    "order_regret",
    "max_steps",
)


def is_tour_row(row: Mapping[str, Any]) -> bool:
    """A row of a tour episode (it holds ``target_count``)."""
    return "target_count" in row


def row_keys(row: Mapping[str, Any]) -> tuple[str, ...]:
    """The keys of a results row: ``ROW_KEYS``, and ``TOUR_ROW_KEYS`` for a tour episode's."""
    return (*ROW_KEYS, *TOUR_ROW_KEYS) if is_tour_row(row) else ROW_KEYS


#: The keys a results file needs to be read (the leaderboard's table and header).
REQUIRED_KEYS = (
    "sos_bench_version",
    "episodes_sha256",
    "episodes_evaluated",
    "policy",
    "privileged",
    "modes",
)

#: The fields of one statistic of a mode block.
STAT_FIELDS = ("mean", "ci_low", "ci_high")


class ResultsError(SchemaError, ValueError):
    """Results that cannot be read or cannot share one table (names the file or method)."""


def is_results_file(path: Path) -> bool:
    """True when ``path`` holds a JSON object with a results schema version (a results file of
    any version, valid or not: what an evaluation may replace)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(data, dict) and "results_schema_version" in data


RESULTS_OUTPUT = OutputKind("a results file", is_results_file)
"""What ``evaluate`` writes: it replaces an earlier results file, never another file."""


def git_hash() -> str | None:
    """The commit of the sos-bench checkout that runs, or None outside a git checkout."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "pyproject.toml").is_file():  # an installed package: its folder is no checkout
        return None
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


# --------------------------------------------------------------------------------------------
# building


def results_row(row: Mapping[str, Any]) -> dict:
    """The row with exactly ``row_keys(row)``, in schema order (ValueError when one is
    missing)."""
    keys = row_keys(row)
    missing = [k for k in keys if k not in row]
    if missing:
        raise ValueError(f"results row {row.get('episode_id')!r}: missing {', '.join(missing)}")
    return {k: row[k] for k in keys}


def build_results(
    *,
    episodes_file: str | Path,
    episodes_sha256: str,
    episodes_requested: int,
    meta: EpisodeSetMetadata,
    policy: dict,
    privileged: bool,
    seed: int,
    max_steps: int,
    max_episodes_per_scene: int | None,
    modes: Sequence[str],
    rows: Iterable[Mapping[str, Any]],
    trajectories_file: str | None = None,
    conditions: Mapping[str, str] | None = None,
) -> dict:
    """The results dict of one evaluation (``json.dumps(..., indent=1)`` of it is the file).

    meta: the episode set's ``EpisodeSetMetadata``; policy: ``LoadedPolicy.describe()``; rows:
    the per-episode rows, mode by mode in file order (``row_keys``); the version is
    ``TOUR_RESULTS_SCHEMA_VERSION`` for a tour episode set (schema v3); the aggregates and their
    bootstrap CIs are computed here, seeded by ``seed``. conditions:
    ``Conditions.record()``, stored after ``max_episodes_per_scene`` when not None (default
    runs store nothing, so their files keep their bytes).
    """
    from .episodes.tour_schema import TOUR_SCHEMA_VERSION

    episode_rows = [results_row(r) for r in rows]
    tours = meta.schema_version == TOUR_SCHEMA_VERSION
    results: dict[str, Any] = {
        "results_schema_version": TOUR_RESULTS_SCHEMA_VERSION if tours else RESULTS_SCHEMA_VERSION,
        "sos_bench_version": __version__,
        "git_hash": git_hash(),
        "episodes_file": str(episodes_file),
        "episodes_sha256": episodes_sha256,
        "episodes_requested": episodes_requested,
        "episodes_evaluated": len({r["episode_id"] for r in episode_rows}),
        "dataset": (
            {
                "name": meta.generator.get("dataset"),
                "split": meta.generator.get("split"),
                "schema_version": meta.schema_version,
            }
            if meta.generator.get("dataset")
            else None
        ),
        "spec": meta.spec.to_dict(),
        "policy": policy,
        "privileged": privileged,
        "seed": seed,
        "max_steps": max_steps,
        "max_episodes_per_scene": max_episodes_per_scene,
        **({"conditions": dict(conditions)} if conditions is not None else {}),
        "modes": {},
        "per_scene": {},
        "episodes": episode_rows,
    }
    for mode in modes:
        mode_rows = [r for r in episode_rows if r["mode"] == mode]
        results["modes"][mode] = aggregate(mode_rows, seed=seed)
        results["per_scene"][mode] = per_scene(mode_rows, seed=seed)
    if trajectories_file is not None:
        results["trajectories_file"] = trajectories_file
    return results


def results_json(results: Mapping[str, Any]) -> str:
    """The text of a results file."""
    return json.dumps(results, indent=1, sort_keys=False) + "\n"


# --------------------------------------------------------------------------------------------
# validation


def method_name(result: Mapping[str, Any]) -> str:
    """The policy's name (else its id) in a results dict; "?" when it has neither."""
    pol = result.get("policy") if isinstance(result, Mapping) else None
    if isinstance(pol, Mapping):
        name = pol.get("name") or pol.get("id")
        if name:
            return str(name)
    return "?"


def validate_results(result: Any, where: str) -> None:
    """Raise ResultsError (prefixed by ``where``) when ``result`` lacks what a reader needs."""
    if not isinstance(result, dict):
        raise ResultsError(f"{where}: expected a JSON object, got {type(result).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in result]
    if missing:
        raise ResultsError(f"{where}: missing key(s) {', '.join(missing)}")
    pol = result["policy"]
    if not isinstance(pol, dict) or not (pol.get("name") or pol.get("id")):
        raise ResultsError(f"{where}: policy must be an object with a name or an id")
    if not isinstance(result["episodes_sha256"], str) or not result["episodes_sha256"]:
        raise ResultsError(f"{where}: episodes_sha256 must be a non-empty string")
    if not isinstance(result["privileged"], bool):
        raise ResultsError(f"{where}: privileged must be true or false")
    ds = result.get("dataset")
    if ds is not None and not isinstance(ds, dict):
        raise ResultsError(f"{where}: dataset must be an object or null")
    modes = result["modes"]
    if not isinstance(modes, dict):
        raise ResultsError(f"{where}: modes must be an object")
    for key, block in modes.items():
        if block is None:
            continue
        if not isinstance(block, dict):
            raise ResultsError(f"{where}: modes.{key} must be an object")
        for metric in (*METRICS, *TOUR_METRICS):
            stat = block.get(metric.key)
            if stat is None:
                continue
            if not isinstance(stat, dict):
                raise ResultsError(f"{where}: modes.{key}.{metric.key} must be an object")
            for field in STAT_FIELDS:
                x = stat.get(field)
                if x is None:
                    continue
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ResultsError(
                        f"{where}: modes.{key}.{metric.key}.{field} must be a "
                        f"finite number or null, got {x!r}"
                    )
    rows = result.get("episodes")
    if rows is None:
        return
    if not isinstance(rows, list):
        raise ResultsError(f"{where}: episodes must be a list of rows")
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ResultsError(f"{where}: episodes[{i}] must be an object")
        missing = [k for k in row_keys(row) if k not in row]
        if missing:
            raise ResultsError(
                f"{where}: episodes[{i}] (episode {row.get('episode_id')!r}) "
                f"lacks {', '.join(missing)}"
            )


# --------------------------------------------------------------------------------------------
# verification: every number a reader prints comes from the per-episode rows


_OUTCOMES = tuple(o.value for o in Outcome)
_SUCCESS = Outcome.SUCCESS.value


def _row_problem(row: Mapping[str, Any], max_steps: Any) -> str | None:
    """What is inconsistent inside one results row (field and value), or None."""

    def number(field: str, lo: float = 0.0, hi: float = math.inf) -> str | None:
        x = row[field]
        if (
            isinstance(x, bool)
            or not isinstance(x, (int, float))
            or not math.isfinite(x)
            or not lo <= x <= hi
        ):
            return f"{field} is {x!r}, expected a finite number in [{lo}, {hi}]"
        return None

    if not isinstance(row["success"], bool):
        return f"success is {row['success']!r}, expected true or false"
    if row["outcome"] not in _OUTCOMES:
        return f"outcome is {row['outcome']!r}, expected one of {', '.join(_OUTCOMES)}"
    if row["success"] != (row["outcome"] == _SUCCESS):
        return f"success is {row['success']!r} but outcome is {row['outcome']!r}"
    tour = is_tour_row(row)
    for field, hi in (("spl", 1.0), ("soft_spl", 1.0), ("path_length", math.inf)):
        if tour and field == "soft_spl" and row[field] is None:
            continue
        problem = number(field, 0.0, hi)
        if problem:
            return problem
    if not row["success"] and row["spl"] != 0.0:
        return f"spl is {row['spl']!r} for an episode that did not succeed"
    for field in ("steps", "collisions", *(("max_steps",) if tour else ())):
        x = row[field]
        if isinstance(x, bool) or not isinstance(x, int) or x < 0:
            return f"{field} is {x!r}, expected an integer >= 0"
    limit = row["max_steps"] if tour else max_steps
    if isinstance(limit, int) and row["steps"] > limit:
        return f"steps is {row['steps']} > max_steps {limit}"
    if row["collisions"] > row["steps"]:
        return f"collisions is {row['collisions']} > steps {row['steps']}"
    return _tour_row_problem(row, number) if tour else None


def _tour_row_problem(row: Mapping[str, Any], number: Any) -> str | None:
    """What is inconsistent among a tour row's own fields (``TOUR_ROW_KEYS``), or None."""

    def count(x: Any, lo: int, hi: int) -> bool:
        return not isinstance(x, bool) and isinstance(x, int) and lo <= x <= hi

    k, n = row["target_count"], row["targets_seen"]
    if not count(k, 1, 1 << 30):
        return f"target_count is {k!r}, expected an integer >= 1"
    if not count(n, 0, k):
        return f"targets_seen is {n!r}, expected an integer in [0, {k}]"
    if row["success"] != (n == k):
        return f"success is {row['success']!r} with {n} of {k} targets seen"
    order, first = row["seen_order"], row["first_seen_steps"]
    if (
        not isinstance(order, list)
        or len(order) != n
        or len(set(map(str, order))) != n
        or not all(count(t, 0, k - 1) for t in order)
    ):
        return f"seen_order is {order!r}, expected {n} distinct target indices in [0, {k - 1}]"
    if not isinstance(first, list) or len(first) != k:
        return f"first_seen_steps is {first!r}, expected {k} steps"
    if not all(count(s, -1, row["steps"]) for s in first):
        return f"first_seen_steps is {first!r}, expected steps in [-1, {row['steps']}]"
    if sorted(t for t in range(k) if first[t] >= 0) != sorted(order) or [
        first[t] for t in order
    ] != sorted(first[t] for t in order):
        return f"first_seen_steps {first!r} do not match seen_order {order!r}"
    for field in ("progress", "tour_spl", "ppl"):
        problem = number(field, 0.0, 1.0)
        if problem:
            return problem
    if row["progress"] != n / k:
        return f"progress is {row['progress']!r}, but {n} of {k} targets were seen"
    if row["tour_spl"] != row["spl"]:
        return f"tour_spl is {row['tour_spl']!r} but spl is {row['spl']!r} (the same, for a tour)"
    if row["ppl"] > row["progress"]:
        return f"ppl is {row['ppl']!r} > progress {row['progress']!r}"
    regret = row["order_regret"]
    if row["success"] != (regret is not None):
        return f"order_regret is {regret!r}, expected a number exactly when the episode succeeded"
    if regret is not None:
        return number("order_regret", -1.0, math.inf)
    return None


def _first_difference(stored: Any, computed: Any, field: str) -> str | None:
    """The dotted name of the first field where ``stored`` differs from ``computed``."""
    if isinstance(computed, dict):
        if not isinstance(stored, dict):
            return field
        for key in computed:
            diff = _first_difference(stored.get(key), computed[key], f"{field}.{key}")
            if diff:
                return diff
        extra = sorted(set(stored) - set(computed), key=str)
        return f"{field}.{extra[0]}" if extra else None
    return None if stored == computed else field


def _lookup(data: Mapping[str, Any], dotted: str) -> Any:
    value: Any = data
    for key in dotted.split("."):
        value = value.get(key) if isinstance(value, Mapping) else None
    return value


def recomputed_results(result: Mapping[str, Any], where: str) -> dict:
    """A copy of a (validated) results dict whose aggregates (``modes``, ``per_scene``,
    ``episodes_evaluated``) are recomputed from its per-episode rows, after checking each row.

    Raises:
        ResultsError: no rows, a row inconsistent in itself (names the episode, mode and
            field), rows of a mode the file does not list, modes with different episodes.
    """
    rows = result.get("episodes")
    if not rows:
        raise ResultsError(
            f"{where}: has no per-episode rows (episodes); its numbers cannot be "
            "checked; evaluate again"
        )
    modes = list(result["modes"])
    seen: dict[str, list] = {m: [] for m in modes}
    for i, row in enumerate(rows):
        label = (
            f"{where}: episodes[{i}] (episode {row.get('episode_id')!r}, mode {row.get('mode')!r})"
        )
        if row["mode"] not in seen:
            raise ResultsError(f"{label}: mode is not one of the file's modes ({', '.join(modes)})")
        problem = _row_problem(row, result.get("max_steps"))
        if problem:
            raise ResultsError(f"{label}: {problem}")
        seen[row["mode"]].append(row)
    ids = {m: [r["episode_id"] for r in seen[m]] for m in modes}
    for m in modes:
        if len(set(ids[m])) != len(ids[m]):
            dup = next(e for e in ids[m] if ids[m].count(e) > 1)
            raise ResultsError(f"{where}: episode {dup!r} appears twice in mode {m}")
        if set(ids[m]) != set(ids[modes[0]]):
            odd = min(set(ids[m]) ^ set(ids[modes[0]]))
            raise ResultsError(
                f"{where}: modes {modes[0]} and {m} differ in their episodes (e.g. {odd!r})"
            )
    seed = result.get("seed", 0)
    out = dict(result)
    try:
        out["modes"] = {m: aggregate(seen[m], seed=seed) for m in modes}
        out["per_scene"] = {m: per_scene(seen[m], seed=seed) for m in modes}
    except ValueError as err:
        raise ResultsError(f"{where}: {err}") from None
    out["episodes_evaluated"] = len(set(ids[modes[0]])) if modes else 0
    return out


def check_builtin_identity(result: Mapping[str, Any], where: str) -> None:
    """Refuse results of a built-in policy (an alias of ``policies.ALIASES``) whose recorded
    ``privileged`` is not the policy's own: an oracle's file edited to ``privileged: false``
    would otherwise move into the comparable table."""
    from .policies import ALIASES, resolve_class

    policy = result.get("policy")
    alias = policy.get("id") if isinstance(policy, Mapping) else None
    if alias not in ALIASES:
        return
    try:
        cls = resolve_class(alias)
    except SosBenchError:  # e.g. a renamed class: nothing to compare with
        return
    expected = bool(getattr(cls, "privileged", False))
    if bool(result.get("privileged")) != expected:
        raise ResultsError(
            f"{where}: privileged is {result.get('privileged')!r}, but the built-in policy "
            f"{alias!r} is {'privileged' if expected else 'not privileged'}: the file was "
            "edited; evaluate again"
        )


def verify_results(result: Mapping[str, Any], where: str) -> dict:
    """``recomputed_results``, and refuse a file whose stored numbers differ from those its
    rows give (ResultsError naming the field and the stored and recomputed values)."""
    check_builtin_identity(result, where)
    computed = recomputed_results(result, where)
    for field in ("episodes_evaluated", "modes", "per_scene"):
        if field == "per_scene" and "per_scene" not in result:
            continue
        diff = _first_difference(result.get(field), computed[field], field)
        if diff:
            raise ResultsError(
                f"{where}: {diff} is {_lookup(result, diff)!r} but its "
                f"per-episode rows give {_lookup(computed, diff)!r}; the file "
                "was edited or is damaged: evaluate again"
            )
    return computed


# --------------------------------------------------------------------------------------------
# loading


@dataclass(frozen=True)
class Results:
    """One results file as read: ``data`` is the parsed JSON, unchanged (validated)."""

    path: Path
    data: Mapping[str, Any]

    @classmethod
    def load(cls, path: str | Path) -> Results:
        """Read and validate a results file.

        Raises:
            ResultsError: the file is missing, unreadable, not JSON, or lacks a key a reader
                needs (the message names the file).
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ResultsError(f"{path}: results file not found") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ResultsError(f"{path}: cannot read results file ({e})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ResultsError(
                f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})"
            ) from None
        validate_results(data, str(path))
        return cls(path, data)

    @property
    def method_name(self) -> str:
        return method_name(self.data)

    @property
    def rows(self) -> list:
        return list(self.data.get("episodes") or [])

    def row(self, episode_id: str, mode: str) -> dict | None:
        """The row of one episode in one mode, or None when the file has none."""
        return next(
            (r for r in self.rows if r["episode_id"] == episode_id and r["mode"] == mode), None
        )

    @property
    def trajectories_path(self) -> Path | None:
        """The trajectories Parquet beside the file, or None when it was evaluated without."""
        name = self.data.get("trajectories_file")
        return self.path.parent / name if name else None

    def trajectories(self) -> dict:
        """``read_trajectories`` of its trajectories file (ResultsError when it has none)."""
        if self.trajectories_path is None:
            raise ResultsError(f"{self.path}: has no trajectories; evaluate with --trajectories")
        if not self.trajectories_path.is_file():
            raise ResultsError(
                f"{self.path}: its trajectories file {self.trajectories_path} is missing; copy "
                f"it beside {self.path.name}, or evaluate again with --trajectories"
            )
        return read_trajectories(self.trajectories_path)


def load_results(paths: str | Path | Iterable[str | Path]) -> list[dict]:
    """Parse and validate results files (one path or several), in the order given.

    Raises:
        ResultsError: see ``Results.load``.
    """
    return [
        dict(Results.load(path).data)
        for path in ([paths] if isinstance(paths, (str, Path)) else paths)
    ]


@dataclass(frozen=True)
class TrajectoryOverlay:
    """One evaluated method's trajectory of an episode in a mode, labelled for a legend
    (``"METHOD (OUTCOME, LENGTH m)"``)."""

    label: str
    method: str
    row: dict
    poses: np.ndarray
    """float64 [K, 3]: x, y, yaw from the start on."""


def trajectory_overlays(
    results_files: Iterable[str | Path], episode_id: str, mode: str
) -> list[TrajectoryOverlay]:
    """The given results files' trajectories of one episode and mode, in the order given.

    Raises:
        SosBenchError: a file has no trajectory (or row) of that episode in that mode.
    """
    overlays = []
    for path in results_files:
        res = Results.load(path)
        trajs = res.trajectories()
        row = res.row(episode_id, mode)
        if (episode_id, mode) not in trajs or row is None:
            raise SosBenchError(f"{path}: no trajectory for episode {episode_id!r} in mode {mode}")
        label = f"{res.method_name} ({row['outcome']}, {row['path_length']:.2f} m)"
        overlays.append(TrajectoryOverlay(label, res.method_name, row, trajs[(episode_id, mode)]))
    return overlays


def load_verified_results(paths: str | Path | Iterable[str | Path]) -> list[dict]:
    """``load_results``, each file checked by ``verify_results``; its aggregates are the ones
    recomputed from its rows (what the leaderboard prints)."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    return [verify_results(Results.load(path).data, str(path)) for path in paths]


# --------------------------------------------------------------------------------------------
# trajectories


def trajectories_path(out: Path) -> Path:
    """Where the trajectories of the results file ``out`` go:
    ``<out stem>.trajectories.parquet``."""
    out = Path(out)
    return out.with_name(out.stem + ".trajectories.parquet")


def write_trajectories(out: Path, trajectories: Sequence[tuple[str, str, np.ndarray]]) -> Path:
    """Write ``(episode_id, mode, poses [K, 3])`` triples beside the results file ``out``
    (episode_id, mode, poses columns; atomically); returns the path."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = trajectories_path(out)
    table = pa.table(
        {
            "episode_id": pa.array([t[0] for t in trajectories], pa.string()),
            "mode": pa.array([t[1] for t in trajectories], pa.string()),
            "poses": pa.array([t[2] for t in trajectories], pa.list_(pa.list_(pa.float64(), 3))),
        }
    )
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd", write_page_checksum=True)
    return path


def read_trajectories(path: str | Path) -> dict:
    """{(episode_id, mode): float64 [K, 3] poses} from a trajectories Parquet file (its page
    checksums verified: a corrupted page is a ResultsError naming the file)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path, page_checksum_verification=True).to_pylist()
    except (pa.ArrowException, OSError) as error:
        raise ResultsError(f"{path}: not a readable trajectories file ({error})") from None
    return {(r["episode_id"], r["mode"]): np.asarray(r["poses"], dtype=float) for r in table}
