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

Tour metrics (episodes with K targets, docs/spec.md section 12)
- ``progress``: the fraction of the targets seen, ``seen / K``;
- ``tour_spl``: ``s * l_tour / max(p, l_tour)``, ``spl`` with the shortest tour's length;
- ``ppl``: MultiON's progress-weighted path length, ``progress * L_seen / max(p, L_seen)`` with
  ``L_seen`` the shortest tour serving exactly the targets seen (``seen_tour_length``);
- ``order_regret``: of a successful episode, ``l(order) / l_tour - 1``, l(order) the shortest
  tour serving the targets in the order the policy saw them (``tours.ordered_tour``: computed
  where the scene's grid is, in evaluation).

Aggregates
----------
``bootstrap_ci`` is a percentile bootstrap stratified by scene; ``aggregate`` and ``per_scene``
turn per-episode rows into the JSON blocks stored in results files::

    {"sr": {"mean", "ci_low", "ci_high"}, "spl": {...}, "soft_spl": {...},
     "collisions": {...}, "episodes": N}

and, for the rows of tour episodes (they hold ``target_count``), ``TOUR_BLOCK_METRICS``::

    {"sr", "spl", "collisions", "progress", "tour_spl", "ppl", "order_regret", "episodes"}

(no ``soft_spl``: a tour has no single region to measure a distance to; ``order_regret`` over
the successful episodes only, None when there are none).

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
    "TOUR_BLOCK_METRICS",
    "TOUR_METRICS",
    "Metric",
    "aggregate",
    "bootstrap_ci",
    "order_regret",
    "per_scene",
    "ppl",
    "progress",
    "seen_tour_length",
    "soft_spl",
    "spl",
    "tour_spl",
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

#: The statistics of tour episodes beyond METRICS (their rows' fields of the same names).
TOUR_METRICS = (
    Metric(
        "progress",
        "progress",
        "Progress",
        3,
        leaderboard=True,
        description="the mean fraction of the targets seen.",
    ),
    Metric(
        "tour_spl",
        "tour_spl",
        "Tour SPL",
        3,
        leaderboard=True,
        description="the mean of `s * l / max(p, l)`, l the shortest tour through every "
        "target's candidate set.",
    ),
    Metric(
        "ppl",
        "ppl",
        "PPL",
        3,
        leaderboard=True,
        description="progress weighted by path length, the mean of `progress * L / max(p, L)`, "
        "L the shortest tour serving exactly the targets seen.",
    ),
    Metric(
        "order_regret",
        "order_regret",
        "Order regret",
        3,
        higher_is_better=False,
        leaderboard=True,
        description="over the successful episodes, the mean of `l(order) / l - 1`, l(order) the "
        "shortest tour in the order the targets were seen.",
    ),
)
#: The statistics of a tour results file's mode blocks, in order (``aggregate``).
TOUR_BLOCK_METRICS = (
    *(m for m in METRICS if m.key != "soft_spl"),
    *TOUR_METRICS,
)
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


def _count_array(x: npt.ArrayLike, name: str) -> np.ndarray:
    a = _float_array(x, name)
    if (a != np.round(a)).any():
        i = int(np.flatnonzero(a != np.round(a))[0])
        raise ValueError(f"{name}: expected whole numbers, got {a[i]!r} at index {i}")
    return a


def progress(seen: npt.ArrayLike, target_count: npt.ArrayLike) -> np.ndarray:
    """The fraction of a tour's targets seen, per episode.

    Args:
        seen: [N] int >= 0: targets seen in the episode.
        target_count: [N] int >= 1: K, the episode's targets.

    Returns:
        [N] float64 in [0, 1]: ``seen / K``.

    Raises:
        ValueError: non-integers, K < 1, seen > K or mismatched shapes (naming the argument).
    """
    n = _count_array(seen, "seen")
    k = _count_array(target_count, "target_count")
    _same_shape(seen=n, target_count=k)
    if (k < 1).any():
        raise ValueError(f"target_count: must be >= 1, got {k[k < 1][0]!r}")
    if (n > k).any():
        i = int(np.flatnonzero(n > k)[0])
        raise ValueError(f"seen: {n[i]!r} targets seen of {k[i]!r} at index {i}")
    return (n / k).astype(np.float64)


def tour_spl(
    success: npt.ArrayLike, tour_length: npt.ArrayLike, path_length: npt.ArrayLike
) -> np.ndarray:
    """Tour SPL, per episode: ``spl`` with l the length of the shortest tour.

    Args:
        success: [N] bool: every target was seen.
        tour_length: [N] float >= 0: l_tour, the shortest tour through every G_k, metres.
        path_length: [N] float >= 0: p, metres.

    Returns:
        [N] float64 in [0, 1]: ``s * l_tour / max(p, l_tour)`` (s when l_tour = 0), the rules
        of ``spl``.
    """
    return spl(success, tour_length, path_length)


def seen_tour_length(subset_tour_lengths: npt.ArrayLike, seen: npt.ArrayLike) -> float:
    """L_seen: the length of the shortest tour serving exactly the targets seen.

    Args:
        subset_tour_lengths: [2^K - 1] float >= 0: entry mask - 1 is the shortest tour serving
            exactly the targets of mask (bit k: target k), as ``TourEpisode`` stores it.
        seen: [K] bool: which targets were seen.

    Returns:
        ``subset_tour_lengths[mask - 1]`` for the mask of the seen targets; 0.0 when none is.
    """
    lengths = _float_array(subset_tour_lengths, "subset_tour_lengths")
    flags = _bool_array(seen, "seen")
    if lengths.shape != ((1 << flags.size) - 1,):
        raise ValueError(
            f"subset_tour_lengths: {flags.size} targets need {(1 << flags.size) - 1} entries, "
            f"got {lengths.size}"
        )
    mask = sum(1 << k for k in np.flatnonzero(flags))
    return float(lengths[mask - 1]) if mask else 0.0


def ppl(
    progress: npt.ArrayLike, seen_length: npt.ArrayLike, path_length: npt.ArrayLike
) -> np.ndarray:
    """Progress weighted by path length (MultiON's PPL), per episode.

    Args:
        progress: [N] float in [0, 1]: the fraction of the targets seen (``progress``).
        seen_length: [N] float >= 0: L_seen, the shortest tour serving exactly the targets seen
            (``seen_tour_length``; 0 when none is), metres.
        path_length: [N] float >= 0: p, metres.

    Returns:
        [N] float64 in [0, 1]: ``progress * L_seen / max(p, L_seen)``; where L_seen = 0 (what was
        seen is seen from the start by turning) the weight is 1, as ``spl``'s for l = 0, so PPL
        is the progress (0 when nothing was seen).
    """
    f = _float_array(progress, "progress")
    if (f > 1).any():
        raise ValueError(f"progress: {f[f > 1][0]!r} is above 1")
    weight = spl(np.ones(f.shape, dtype=bool), seen_length, path_length)
    _same_shape(progress=f, seen_length=weight)
    return (f * weight).astype(np.float64)


ZERO_TOUR = 1e-9
"""m: a shortest tour this short is no tour (``order_regret`` is 0 there)."""


def order_regret(ordered_length: npt.ArrayLike, tour_length: npt.ArrayLike) -> np.ndarray:
    """How much longer the best tour in the policy's order is than the shortest tour.

    Args:
        ordered_length: [N] float >= 0: l(order), the shortest tour serving the targets in the
            order the policy saw them (``tours.ordered_tour(...).length``), metres.
        tour_length: [N] float >= 0: l_tour, the shortest tour in any order, metres.

    Returns:
        [N] float64: ``l(order) / l_tour - 1``; 0 where l_tour <= ZERO_TOUR (1e-9 m: every
        target seen from the start by turning, every order optimal; a start a rounding error
        off its cell centre gives such a length). 0 for the optimal order. Both lengths are traced
        polylines, so another order's may come out shorter by the tour's tolerance (docs/spec.md
        section 17, under 1 %): the value is then slightly negative, as measured.
    """
    ordered = _float_array(ordered_length, "ordered_length")
    best = _float_array(tour_length, "tour_length")
    _same_shape(ordered_length=ordered, tour_length=best)
    real = best > ZERO_TOUR
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(real, ordered / np.where(real, best, 1.0) - 1.0, 0.0)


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

    stats = np.empty(int(n_resamples), dtype=np.float64)
    start = 0
    for idx in _resample_indices(members, n, seed, int(n_resamples)):
        stats[start : start + idx.shape[0]] = _apply_statistic(statistic, v[idx])
        start += idx.shape[0]
    if not np.isfinite(stats).all():
        raise ValueError("statistic: returned a non-finite value on a resample")
    alpha = (1.0 - float(confidence)) / 2.0
    low, high = np.percentile(stats, [100.0 * alpha, 100.0 * (1.0 - alpha)])
    low, high = float(low), float(high)
    return (estimate, min(low, estimate), max(high, estimate))


def _draw_indices(members: list[np.ndarray], n: int, seed: int, n_resamples: int) -> list:
    """The resamples' [r, N] index chunks into the values: for each stratum (``members``, in
    order), r x n_s draws among its own members, from ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    chunk = max(1, min(n_resamples, _MAX_CHUNK_ELEMENTS // n))
    chunks = []
    for start in range(0, n_resamples, chunk):
        r = min(chunk, n_resamples - start)
        idx = np.concatenate(
            [m[rng.integers(0, m.size, size=(r, m.size))] for m in members], axis=1
        )
        idx.setflags(write=False)
        chunks.append(idx)
    return chunks


class _IndexCache:
    """The resample indices of the latest (seed, strata, R), up to ``budget`` bytes: a function
    of its key alone, so a cached draw is the draw. ``aggregate`` bootstraps every metric of
    every mode of a results file with the same seed over the same episodes (and ``per_scene``
    each scene's likewise): one draw serves them all (``recomputed_results`` of the committed
    leaderboards: 12 bootstraps per draw)."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self._entries: dict[tuple, list[np.ndarray]] = {}  # oldest first

    def get(self, members: list[np.ndarray], n: int, seed: int, n_resamples: int) -> list:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            return _draw_indices(members, n, seed, n_resamples)  # e.g. a SeedSequence
        key = (int(seed), n_resamples, tuple(m.tobytes() for m in members))
        chunks = self._entries.pop(key, None)
        if chunks is None:
            chunks = _draw_indices(members, n, seed, n_resamples)
        self._entries[key] = chunks
        size = sum(c.nbytes for chunk in self._entries.values() for c in chunk)
        while size > self.budget and len(self._entries) > 1:
            oldest = next(iter(self._entries))
            size -= sum(c.nbytes for c in self._entries.pop(oldest))
        return chunks


_INDICES = _IndexCache(budget=64 * 2**20)


def _resample_indices(members: list[np.ndarray], n: int, seed: int, n_resamples: int) -> list:
    return _INDICES.get(members, n, seed, n_resamples)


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


def _tour_columns(rows: Sequence[dict]) -> dict:
    """The tour metrics' columns of tour rows (order_regret only of the successful ones, with
    its own scene labels under ``order_regret_scene_id``)."""
    out: dict[str, np.ndarray | list] = {}
    for metric in TOUR_METRICS:
        values, scenes = [], []
        for i, row in enumerate(rows):
            if metric.row_field not in row:
                raise ValueError(f"{_row_name(row, i)}: missing key {metric.row_field}")
            value = row[metric.row_field]
            if metric.key == "order_regret":
                if not row["success"]:
                    continue
                if value is None:
                    raise ValueError(f"{_row_name(row, i)}: order_regret is None on success")
            values.append(value)
            scenes.append(row["scene_id"])
        try:
            out[metric.row_field] = _float_array(
                np.asarray(values, dtype=object).astype(float) if values else np.zeros(0),
                metric.row_field,
                nonnegative=metric.key != "order_regret",
            )
        except (TypeError, ValueError) as e:
            raise ValueError(f"rows: field {e}") from None
        out[f"{metric.row_field}_scene_id"] = scenes
    return out


def is_tour_rows(rows: Sequence[dict]) -> bool:
    """Whether the rows are those of tour episodes (they hold ``target_count``)."""
    return bool(rows) and isinstance(rows[0], dict) and "target_count" in rows[0]


def aggregate(
    rows: Iterable[dict], *, seed: int, n_resamples: int = 2000, confidence: float = 0.95
) -> dict:
    """Mean and stratified-bootstrap CI of SR, SPL, SoftSPL and collisions over episodes; of
    tour rows, ``TOUR_BLOCK_METRICS`` (module docstring).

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
    if is_tour_rows(rows):
        return _tour_aggregate(rows, seed=seed, n_resamples=n_resamples, confidence=confidence)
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


def _tour_checked_columns(rows: list[dict]) -> dict:
    """The columns of tour rows, every row checked (their soft_spl is null: not read)."""
    for i, row in enumerate(rows):
        if not isinstance(row, dict) or "target_count" not in row:
            raise ValueError(f"{_row_name(row, i)}: expected a tour row (target_count)")
    return {**_columns([{**row, "soft_spl": 0.0} for row in rows]), **_tour_columns(rows)}


def _tour_aggregate(rows: list[dict], *, seed: int, n_resamples: int, confidence: float) -> dict:
    """``aggregate`` of tour rows: every statistic of TOUR_BLOCK_METRICS, each bootstrapped with
    the same seed, stratified by scene (order regret over the successful episodes)."""
    cols = _tour_checked_columns(rows)
    out: dict[str, dict | int] = {}
    for metric in TOUR_BLOCK_METRICS:
        strata = cols.get(f"{metric.row_field}_scene_id", cols["scene_id"])
        out[metric.key] = _block(
            *bootstrap_ci(
                cols[metric.row_field],
                strata,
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
    _tour_checked_columns(rows) if is_tour_rows(rows) else _columns(rows)  # validate once
    by_scene: dict = {}
    for row in rows:
        by_scene.setdefault(row["scene_id"], []).append(row)
    return {
        sid: aggregate(by_scene[sid], seed=seed, n_resamples=n_resamples, confidence=confidence)
        for sid in sorted(by_scene, key=str)
    }
