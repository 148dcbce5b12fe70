"""Episode metrics and their confidence intervals (plain functions on arrays, rliable style).

Per-episode metrics
-------------------
- ``spl``: success weighted by path length, ``s * l / max(p, l)`` (paper eq. 2 with habitat's
  ``max`` guard, so an episode's SPL never exceeds 1).
- ``soft_spl``: habitat's SoftSPL, ``max(0, 1 - d_T / d_0) * d_0 / max(d_0, p)``, no success needed.

Here ``l`` is the episode's shortest *inspection* path: the geodesic length from the start to the
nearest cell of the success region G (any cell from which the target is visible), and ``d`` the
geodesic distance to the nearest cell of G. The caller computes both; this module only combines
them.

Aggregates
----------
``bootstrap_ci`` is a percentile bootstrap stratified by scene; ``aggregate`` and ``per_scene``
turn per-episode rows into the JSON blocks stored in results files::

    {"sr": {"mean", "ci_low", "ci_high"}, "spl": {...}, "soft_spl": {...},
     "collisions": {...}, "episodes": N}

SR is a fraction in [0, 1] (the leaderboard prints it as a percentage). Values are plain Python
floats; a statistic of zero episodes is ``None`` (JSON ``null``), never NaN, so every block is
strict JSON.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "LEADERBOARD_METRICS",
    "METRICS",
    "METRIC_BY_KEY",
    "METRIC_KEYS",
    "Metric",
    "aggregate",
    "bootstrap_ci",
    "per_scene",
    "soft_spl",
    "spl",
]


@dataclass(frozen=True)
class Metric:
    """One statistic of a results file's mode blocks, and how a table prints it."""

    key: str
    """Its key in a mode block (``aggregate``'s output)."""
    row_field: str
    """The per-episode row field it is the mean of."""
    label: str
    """Column label, e.g. ``SR``."""
    decimals: int
    """Decimals printed."""
    percent: bool = False
    """Printed as a percentage (the value is a fraction in [0, 1])."""
    higher_is_better: bool = True
    leaderboard: bool = False
    """A column of the leaderboard (in each mode, in the order of METRICS)."""
    description: str = ""
    """The leaderboard footnote's definition (after ``label: ``)."""


#: The statistics ``aggregate`` reports, in order; adding a metric is one line here.
METRICS = (
    Metric(
        "sr",
        "success",
        "SR",
        1,
        percent=True,
        leaderboard=True,
        description="success rate, the percentage of episodes in which the target became visible.",
    ),
    Metric(
        "spl",
        "spl",
        "SPL",
        3,
        leaderboard=True,
        description="success weighted by path length, the mean of `s * l / max(p, l)`, l "
        "the shortest inspection path.",
    ),
    Metric("soft_spl", "soft_spl", "SoftSPL", 3),
    Metric("collisions", "collisions", "Collisions", 2, higher_is_better=False),
)
LEADERBOARD_METRICS = tuple(m for m in METRICS if m.leaderboard)
METRIC_BY_KEY = {m.key: m for m in METRICS}
#: metric key -> the row field it comes from.
METRIC_KEYS = {m.key: m.row_field for m in METRICS}

# Resamples are drawn in chunks of at most this many indices (memory bound for large N).
_MAX_CHUNK_ELEMENTS = 4_000_000


# --------------------------------------------------------------------------------------------
# validation helpers


def _float_array(x: npt.ArrayLike, name: str, *, nonnegative: bool = True) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not numeric ({e})") from None
    if a.ndim > 1:
        raise ValueError(f"{name}: expected a 1-D array [N], got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(
            f"{name}: non-finite value {a.ravel()[i]!r} at index {i} ({int(bad.sum())} in all)"
        )
    if nonnegative and (a < 0).any():
        i = int(np.flatnonzero((a < 0).ravel())[0])
        raise ValueError(f"{name}: negative length {a.ravel()[i]!r} at index {i}")
    return a


def _bool_array(x: npt.ArrayLike, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim > 1:
        raise ValueError(f"{name}: expected a 1-D array [N], got shape {a.shape}")
    if a.dtype == bool:
        return a
    try:
        f = a.astype(np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected booleans (or 0/1), got dtype {a.dtype}") from None
    ok = (f == 0) | (f == 1)
    if not ok.all():
        i = int(np.flatnonzero(~ok.ravel())[0])
        raise ValueError(f"{name}: expected booleans (or 0/1), got {a.ravel()[i]!r} at index {i}")
    return f.astype(bool)


def _same_shape(**arrays: np.ndarray) -> None:
    shapes = {k: v.shape for k, v in arrays.items()}
    if len(set(shapes.values())) > 1:
        raise ValueError(
            "arrays differ in shape: " + ", ".join(f"{k} {s}" for k, s in shapes.items())
        )


# --------------------------------------------------------------------------------------------
# per-episode metrics


def spl(success: npt.ArrayLike, shortest: npt.ArrayLike, path_length: npt.ArrayLike) -> np.ndarray:
    """Success weighted by (normalised inverse) path length, per episode.

    Args:
        success: [N] bool (or 0/1): whether the episode succeeded (the target became visible).
        shortest: [N] float >= 0: l, the shortest inspection path length (start to nearest
            cell of G), metres.
        path_length: [N] float >= 0: p, the path the agent actually travelled, metres.

    Returns:
        [N] float64 in [0, 1]: ``s * l / max(p, l)``.

    Rules:
        - ``p < l`` (e.g. the agent cut a corner the grid could not) cannot push SPL above 1:
          the denominator is ``max(p, l)``.
        - ``l == 0`` (the target is already visible from the start): SPL = s, whatever p is;
          such an episode succeeds at step 0, so any later path is not the agent's choice.
        - NaN/inf in any argument, a negative length, a non-boolean success or mismatched
          shapes raise ValueError naming the argument.
    """
    s = _bool_array(success, "success")
    ell = _float_array(shortest, "shortest")  # l in the formula
    p = _float_array(path_length, "path_length")
    _same_shape(success=s, shortest=ell, path_length=p)
    denom = np.maximum(p, ell)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(ell > 0, ell / np.where(denom > 0, denom, 1.0), 1.0)
    return np.where(s, ratio, 0.0).astype(np.float64)


def soft_spl(
    d_final: npt.ArrayLike, d_start: npt.ArrayLike, path_length: npt.ArrayLike
) -> np.ndarray:
    """habitat's SoftSPL, per episode (no success needed).

    Args:
        d_final: [N] float >= 0: geodesic distance from the final position to the nearest
            cell of G, metres.
        d_start: [N] float >= 0: the same from the start position (= the shortest inspection
            path length l).
        path_length: [N] float >= 0: p, the path the agent travelled, metres.

    Returns:
        [N] float64 in [0, 1]: ``max(0, 1 - d_final / d_start) * d_start / max(d_start, p)``.

    Rules:
        - ``d_start == 0`` (target visible from the start): SoftSPL = 1.0.
        - Ending farther from G than the start gives 0 progress, hence 0.
        - NaN/inf, negative distances or mismatched shapes raise ValueError naming the argument.
    """
    df = _float_array(d_final, "d_final")
    d0 = _float_array(d_start, "d_start")
    p = _float_array(path_length, "path_length")
    _same_shape(d_final=df, d_start=d0, path_length=p)
    pos = d0 > 0
    safe = np.where(pos, d0, 1.0)
    progress = np.maximum(0.0, 1.0 - df / safe)
    eff = safe / np.maximum(safe, p)
    return np.where(pos, progress * eff, 1.0).astype(np.float64)


# --------------------------------------------------------------------------------------------
# bootstrap


def _apply_statistic(statistic: Callable, samples: np.ndarray) -> np.ndarray:
    """statistic over each row of [R, N] samples -> [R]; vectorised when it takes ``axis``."""
    try:
        out = np.asarray(statistic(samples, axis=1), dtype=np.float64)
        if out.shape == (samples.shape[0],):
            return out
    except TypeError:
        pass
    return np.array([float(statistic(row)) for row in samples], dtype=np.float64)


def bootstrap_ci(
    values: npt.ArrayLike,
    strata: Iterable[Hashable] | None = None,
    *,
    seed: int,
    n_resamples: int = 2000,
    confidence: float = 0.95,
    statistic: Callable = np.mean,
) -> tuple[float, float, float]:
    """Percentile bootstrap confidence interval, stratified by scene.

    Each resample draws, within every stratum, as many episodes as that stratum has (with
    replacement), pools them and takes ``statistic`` of the pool; the interval is the
    ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` percentiles (numpy's linear
    interpolation) of the ``n_resamples`` statistics. Stratum sizes are thus kept fixed, as
    in the benchmark (a fixed number of episodes per scene). When any stratum has a single
    episode (e.g. ``--max-episodes-per-scene 1``), the bootstrap is not stratified: all N
    episodes are resampled together, since a stratum of one carries no variance.

    Args:
        values: [N] float, finite (bool is accepted and read as 0/1).
        strata: [N] hashable stratum labels (scene ids), or None for a single stratum.
        seed: seeds ``numpy.random.default_rng``; the same seed and inputs give the same
            interval. Strata are resampled in order of first appearance.
        n_resamples: R >= 1.
        confidence: in (0, 1).
        statistic: a reduction; called as ``statistic(samples [R, N], axis=1) -> [R]`` when it
            accepts ``axis`` (numpy reductions do), otherwise once per resample on [N].

    Returns:
        (estimate, low, high) as Python floats: the statistic of the sample itself and the
        interval. N == 0 gives (nan, nan, nan); a constant sample gives low == high ==
        estimate exactly. The interval is widened, if needed, to contain the estimate (for the
        mean this only absorbs floating-point rounding).

    Raises:
        ValueError: non-finite values, shapes that differ, bad n_resamples/confidence.
    """
    v = _float_array(values, "values", nonnegative=False)
    if v.ndim != 1:
        raise ValueError(f"values: expected a 1-D array [N], got shape {v.shape}")
    n = v.shape[0]
    labels: list[Hashable] | None
    if strata is None:
        labels = [0] * n
    else:
        labels = list(strata) if not isinstance(strata, (str, bytes)) else None
        if labels is None or len(labels) != n:
            raise ValueError(
                f"strata: expected {n} labels (one per value), got "
                f"{'a string' if labels is None else len(labels)}"
            )
    if (
        isinstance(n_resamples, bool)
        or not isinstance(n_resamples, (int, np.integer))
        or n_resamples < 1
    ):
        raise ValueError(f"n_resamples: expected an integer >= 1, got {n_resamples!r}")
    if not (0.0 < float(confidence) < 1.0):
        raise ValueError(f"confidence: expected a value in (0, 1), got {confidence!r}")
    if n == 0:
        return (math.nan, math.nan, math.nan)

    estimate = float(statistic(v))
    if np.all(v == v[0]):
        c = float(v[0]) if statistic is np.mean else estimate
        return (c, c, c)

    groups: dict[Hashable, list[int]] = {}
    for i, key in enumerate(labels):
        groups.setdefault(key, []).append(i)
    if any(len(ix) < 2 for ix in groups.values()):
        # a stratum of one is redrawn as itself, so it would carry none of the variance (one
        # episode per scene would give a zero-width interval): resample all episodes together
        groups = {0: list(range(n))}
    members = [np.asarray(ix, dtype=np.intp) for ix in groups.values()]

    rng = np.random.default_rng(seed)
    chunk = max(1, min(int(n_resamples), _MAX_CHUNK_ELEMENTS // n))
    stats = np.empty(int(n_resamples), dtype=np.float64)
    for start in range(0, int(n_resamples), chunk):
        r = min(chunk, int(n_resamples) - start)
        # [r, N] indices into v: for each stratum, r x n_s draws among its own members
        idx = np.concatenate(
            [m[rng.integers(0, m.size, size=(r, m.size))] for m in members], axis=1
        )
        stats[start : start + r] = _apply_statistic(statistic, v[idx])
    if not np.isfinite(stats).all():
        raise ValueError("statistic: returned a non-finite value on a resample")
    alpha = (1.0 - float(confidence)) / 2.0
    low, high = np.percentile(stats, [100.0 * alpha, 100.0 * (1.0 - alpha)])
    low, high = float(low), float(high)
    return (estimate, min(low, estimate), max(high, estimate))


# --------------------------------------------------------------------------------------------
# aggregates of per-episode rows

_ROW_KEYS = (*dict.fromkeys(METRIC_KEYS.values()), "scene_id")


def _row_name(row: object, i: int) -> str:
    eid = row.get("episode_id") if isinstance(row, dict) else None
    return f"row {i}" + (f" (episode {eid!r})" if eid is not None else "")


def _columns(rows: Sequence[dict]) -> dict:
    cols: dict[str, list] = {k: [] for k in _ROW_KEYS}
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise ValueError(f"{_row_name(row, i)}: expected a dict, got {type(row).__name__}")
        missing = [k for k in _ROW_KEYS if k not in row]
        if missing:
            raise ValueError(f"{_row_name(row, i)}: missing key(s) {', '.join(missing)}")
        for k in _ROW_KEYS:
            cols[k].append(row[k])
    try:
        success = _bool_array(
            np.asarray(cols["success"], dtype=object).astype(float)
            if cols["success"]
            else np.zeros(0, bool),
            "success",
        )
    except (TypeError, ValueError) as e:
        raise ValueError(f"rows: field success: {e}") from None
    out: dict[str, np.ndarray | list] = {"success": success.astype(np.float64)}
    for k in _ROW_KEYS:
        if k in ("success", "scene_id"):
            continue
        try:
            out[k] = _float_array(
                np.asarray(cols[k], dtype=object).astype(float) if cols[k] else np.zeros(0),
                k,
                nonnegative=True,
            )
        except (TypeError, ValueError) as e:
            raise ValueError(f"rows: field {e}") from None
    out["scene_id"] = cols["scene_id"]
    return out


def _block(est: float, low: float, high: float) -> dict:
    def clean(x: float | None) -> float | None:
        return None if x is None or not math.isfinite(x) else float(x)

    return {"mean": clean(est), "ci_low": clean(low), "ci_high": clean(high)}


def aggregate(
    rows: Iterable[dict], *, seed: int, n_resamples: int = 2000, confidence: float = 0.95
) -> dict:
    """Mean and stratified-bootstrap CI of SR, SPL, SoftSPL and collisions over episodes.

    Args:
        rows: per-episode dicts with keys success (bool), spl, soft_spl (float),
            collisions (int) and scene_id (the bootstrap stratum); other keys are ignored.
        seed: bootstrap seed (the same seed is used for every metric, so the resamples are
            paired across metrics); same rows and seed give the same dict.

    Returns:
        ``{"sr": {"mean", "ci_low", "ci_high"}, "spl": {...}, "soft_spl": {...},
        "collisions": {...}, "episodes": N}``; SR as a fraction in [0, 1]; plain floats;
        ``None`` for every statistic when N == 0 (strict JSON has no NaN).

    Raises:
        ValueError: a row lacks a key or holds an invalid value (names the row and field).
    """
    rows = list(rows)
    cols = _columns(rows)
    out: dict[str, dict | int] = {}
    for name, field in METRIC_KEYS.items():
        out[name] = _block(
            *bootstrap_ci(
                cols[field],
                cols["scene_id"],
                seed=seed,
                n_resamples=n_resamples,
                confidence=confidence,
            )
        )
    out["episodes"] = len(rows)
    return out


def per_scene(
    rows: Iterable[dict], *, seed: int, n_resamples: int = 2000, confidence: float = 0.95
) -> dict:
    """``aggregate`` of each scene's episodes: ``{scene_id: block}``, keys sorted as strings."""
    rows = list(rows)
    _columns(rows)  # validate once, with row numbers of the whole list
    by_scene: dict = {}
    for row in rows:
        by_scene.setdefault(row["scene_id"], []).append(row)
    return {
        sid: aggregate(by_scene[sid], seed=seed, n_resamples=n_resamples, confidence=confidence)
        for sid in sorted(by_scene, key=str)
    }
