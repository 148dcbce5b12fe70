"""Results files -> the leaderboard table (the paper's Table I layout), as markdown.

``leaderboard_table`` builds the table as cells (the HTML report prints the same cells) and
``leaderboard_markdown`` renders it; both are pure functions: the same results give the same
bytes (no timestamps, no dependence on the order of the inputs), so a committed table can be
checked against its results files (``check_leaderboard``).

Results are read and validated by ``sos_bench.results``; the table uses their
``sos_bench_version``, ``episodes_sha256``, ``episodes_evaluated``, ``dataset``, ``policy``,
``privileged``, ``seed`` and, in ``modes``, the statistics of ``metrics.LEADERBOARD_METRICS``
(one column per mode and metric).

Layout: a title, one line naming the episode set, the table of comparable methods, the
privileged methods (oracles that use the map) in a second table, and a footnote. SR is printed
as a percentage with one decimal, SPL with three, each followed by its 95 % CI in brackets; a
mode a result lacks is an en dash (``DASH``). In each column of the first table the best value,
compared at the printed precision, is bold (ties all bold). Rows are sorted by SPL (NC&NS), best
first, then by name.

Tours (results of tour episode sets, ``is_tour_result``: their mode blocks hold ``tour_spl``):
the same header, then three tables, each with the privileged rows (the tour oracles) apart: SR and
tour SPL in every mode; progress, PPL and order regret in every mode; SR and tour SPL of the
episodes of each number of targets K (NC&NS; ``per_k_blocks`` aggregates the rows of that K with
the result's seed), rows in the order of the first table; then ``TOUR_FOOTNOTE``.

``per_scene_markdown`` prints the same results per scene: one table per mode and metric
(NC&NS first), a row per scene and a column per method (the leaderboard's order, privileged
methods last), from the results' ``per_scene`` blocks; its last row is the leaderboard's cell.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .conditions import Conditions
from .io_utils import OutputKind, atomic_write_text, check_output_path
from .metrics import LEADERBOARD_METRICS, METRIC_BY_KEY, Metric
from .modes import Mode
from .results import (
    ResultsError,
    is_results_file,
    load_results,
    load_verified_results,
    method_name,
    validate_results,
)

__all__ = [
    "FOOTNOTE",
    "MODE_COLUMNS",
    "PRIVILEGED_TITLE",
    "TOUR_FOOTNOTE",
    "Cell",
    "Column",
    "LeaderboardTable",
    "ResultsError",
    "TableRow",
    "block_cell",
    "check_leaderboard",
    "display_names",
    "format_value",
    "is_tour_result",
    "leaderboard_markdown",
    "leaderboard_of_files",
    "leaderboard_table",
    "load_results",
    "per_k_blocks",
    "per_scene_markdown",
    "tour_main_metrics",
    "tour_markdown_body",
    "write_leaderboard",
]

#: (results key, column label) of the three evaluation modes, in table order.
MODE_COLUMNS = tuple((mode.value, mode.label) for mode in Mode)

#: Rows are sorted by this (mode, metric key), best first.
SORT_BY = ("ncns", "spl")

DASH = "\u2013"  # en dash: a mode the result lacks
SHA_PREFIX = 12
PRIVILEGED_TITLE = "Privileged (use the map; not comparable)"


# --------------------------------------------------------------------------------------------
# formatting


_Stat = tuple[float, float | None, float | None]
"""(mean, ci_low, ci_high) of one statistic."""


def _stat(result: Mapping[str, Any], mode: str, metric: Metric) -> _Stat | None:
    """(mean, low, high) of one cell, or None when the result lacks it."""
    return _block_stat(result["modes"].get(mode), metric)


def _block_stat(block: Mapping[str, Any] | None, metric: Metric) -> _Stat | None:
    stat = (block or {}).get(metric.key)
    if not isinstance(stat, dict) or stat.get("mean") is None:
        return None
    return stat["mean"], stat.get("ci_low"), stat.get("ci_high")


def _rounded(metric: Metric, x: float) -> float:
    """The value as printed (a percentage or a fraction, at the metric's decimals)."""
    return round(100.0 * x if metric.percent else x, metric.decimals)


def _fmt(metric: Metric, x: float) -> str:
    # "+ 0.0" turns a printed "-0.0" into "0.0"
    value = _rounded(metric, x) + 0.0
    return f"{value:.{metric.decimals}f}"


def format_value(metric: Metric, x: float) -> str:
    """A statistic as every table prints it: a percentage or a fraction, at the metric's
    decimals, never "-0.0" (no unit)."""
    return _fmt(metric, x)


@dataclass(frozen=True)
class Column:
    """One column of the table: a metric in a mode."""

    mode: str
    mode_label: str
    metric: Metric

    @property
    def label(self) -> str:
        return f"{self.metric.label} ({self.mode_label})"


@dataclass(frozen=True)
class Cell:
    """One cell as printed: ``value`` (e.g. ``93.1 %``) and ``ci`` (e.g. ``[90.7, 95.2]``),
    None when the result lacks the statistic (printed as a dash); ``bold``: the best value of
    its column at the printed precision."""

    mean: float | None
    ci_low: float | None
    ci_high: float | None
    value: str | None
    ci: str | None
    bold: bool

    @property
    def markdown(self) -> str:
        if self.value is None:
            return DASH
        text = f"**{self.value}**" if self.bold else self.value
        return text + (f" {self.ci}" if self.ci else "")


@dataclass(frozen=True)
class TableRow:
    name: str
    """The display name (``display_names``)."""
    result: Mapping[str, Any]
    cells: tuple[Cell, ...]


@dataclass(frozen=True)
class LeaderboardTable:
    """The leaderboard of one episode set: ``header`` (the line naming the set), the columns,
    the comparable rows and the privileged ones, each sorted (module docstring)."""

    header: str
    columns: tuple[Column, ...]
    plain: tuple[TableRow, ...]
    privileged: tuple[TableRow, ...]


def block_cell(block: Mapping[str, Any] | None, metric: Metric) -> Cell:
    """The cell (not bold) of ``metric`` in an aggregate block (a mode's or a scene's, as
    ``metrics.aggregate`` makes it), printed as in the table."""
    return _make_cell(_block_stat(block, metric), metric, False)


def _make_cell(stat: _Stat | None, metric: Metric, bold: bool) -> Cell:
    if stat is None:
        return Cell(None, None, None, None, None, False)
    mean, low, high = stat
    value = _fmt(metric, mean) + (" %" if metric.percent else "")
    ci = (
        f"[{_fmt(metric, low)}, {_fmt(metric, high)}]"
        if low is not None and high is not None
        else None
    )
    return Cell(mean, low, high, value, ci, bold)


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def display_names(results: list[dict]) -> list[str]:
    """Method names; results sharing a name get whichever of policy id, args and seed differ
    among them appended, e.g. ``Random (seed 1)``."""

    def parts(r: Mapping[str, Any]) -> dict[str, str]:
        pol = r["policy"]
        args = pol.get("args")
        args = (
            ", ".join(f"{k}={json.dumps(v, sort_keys=True)}" for k, v in sorted(args.items()))
            if isinstance(args, dict)
            else json.dumps(args, sort_keys=True)
        )
        return {"id": str(pol.get("id")), "args": args, "seed": f"seed {r.get('seed')}"}

    base = [method_name(r) for r in results]
    names = []
    for r, b in zip(results, base, strict=True):
        group = [parts(o) for o, ob in zip(results, base, strict=True) if ob == b]
        if len(group) > 1:
            mine = parts(r)
            extra = [
                mine[k]
                for k in ("id", "args", "seed")
                if len({g[k] for g in group}) > 1 and mine[k]
            ]
            if extra:
                b = f"{b} ({'; '.join(extra)})"
        names.append(b)
    return names


def _columns(modes: Iterable[tuple[str, str]], metrics: Sequence[Metric]) -> tuple[Column, ...]:
    return tuple(Column(mode, label, metric) for mode, label in modes for metric in metrics)


def _rows(
    named: list[tuple[str, dict]], columns: tuple[Column, ...], *, bold_best: bool
) -> tuple[TableRow, ...]:
    best: dict[Column, float | None] = {}
    if bold_best:
        for col in columns:
            vals = [
                _rounded(col.metric, s[0])
                for _n, r in named
                if (s := _stat(r, col.mode, col.metric)) is not None
            ]
            best_of = max if col.metric.higher_is_better else min
            best[col] = best_of(vals) if vals else None
    rows = []
    for name, r in named:
        cells = []
        for col in columns:
            s = _stat(r, col.mode, col.metric)
            b = (
                s is not None
                and best.get(col) is not None
                and _rounded(col.metric, s[0]) == best[col]
            )
            cells.append(_make_cell(s, col.metric, b))
        rows.append(TableRow(name, r, tuple(cells)))
    return tuple(rows)


def _table(rows: tuple[TableRow, ...], columns: tuple[Column, ...]) -> list[str]:
    header = "| Method | " + " | ".join(col.label for col in columns) + " |"
    rule = "|:---|" + "---:|" * len(columns)
    lines = [header, rule]
    for row in rows:
        lines.append(f"| {_escape(row.name)} | " + " | ".join(c.markdown for c in row.cells) + " |")
    return lines


def _sort_key(item: tuple[str, dict]) -> tuple[bool, float, str, str]:
    name, r = item
    mode, metric = SORT_BY[0], METRIC_BY_KEY[SORT_BY[1]]
    s = _stat(r, mode, metric)
    value = s[0] if s is not None else 0.0
    # last key: the modes themselves, so that even identical names sort deterministically
    return (
        s is None,
        -value if metric.higher_is_better else value,
        name,
        json.dumps(r["modes"], sort_keys=True, default=str),
    )


def _header(results: list[dict]) -> str:
    names = [method_name(r) for r in results]
    datasets: dict[tuple[str | None, str | None], list[str]] = {}
    for r, n in zip(results, names, strict=True):
        ds = r.get("dataset")
        if ds:
            key = (ds.get("name"), ds.get("split"))
            datasets.setdefault(key, []).append(n)
    if len(datasets) > 1:
        raise ResultsError(
            "results name different datasets for the same episodes: "
            + "; ".join(
                f"{k[0]}/{k[1]}: {', '.join(v)}" for k, v in sorted(datasets.items(), key=str)
            )
        )
    counts: dict[int, list[str]] = {}
    for r, n in zip(results, names, strict=True):
        counts.setdefault(r["episodes_evaluated"], []).append(n)
    if len(counts) > 1:
        raise ResultsError(
            "results evaluated different numbers of episodes (partial runs cannot "
            "share a table): "
            + "; ".join(f"{k}: {', '.join(v)}" for k, v in sorted(counts.items(), key=str))
        )
    if datasets:
        ((dname, split),) = datasets
        what = f"dataset **{dname}**" + (f", split **{split}**" if split else "")
    else:
        what = "a plain episode file (no named dataset)"
    versions = sorted({str(r["sos_bench_version"]) for r in results})
    count = next(iter(counts))
    sha = results[0]["episodes_sha256"][:SHA_PREFIX]
    return (
        f"Episodes: {what}; {count} episodes; sos-bench {', '.join(versions)}; "
        f"episodes sha256 `{sha}`."
    )


def _footnote() -> str:
    mode, metric = SORT_BY[0], METRIC_BY_KEY[SORT_BY[1]]
    return (
        " ".join(f"{m.label}: {m.description}" for m in LEADERBOARD_METRICS)
        + " Brackets: 95 % percentile bootstrap confidence interval, stratified by scene. "
        "Modes: C&S = collisions with sliding, C&NS = collisions without sliding, "
        "NC&NS = a collision ends the episode. Bold: the best comparable value of each column "
        f"(ties all bold). Rows sorted by {metric.label} ({dict(MODE_COLUMNS)[mode]})."
    )


FOOTNOTE = _footnote()


#: Settings that change what a row means: results that differ in one never share a table.
SETTINGS = ("results_schema_version", "max_steps", "spec", "dataset_schema_version", "conditions")


def _setting(result: dict, name: str) -> Any:
    if name == "dataset_schema_version":
        return (result.get("dataset") or {}).get("schema_version")
    if name == "conditions":  # a file without them ran under the defaults
        return Conditions.from_record(result.get("conditions")).to_dict()
    return result.get(name)


def _settings_key(result: dict) -> str:
    return json.dumps(
        {
            "episodes_sha256": result["episodes_sha256"],
            "episodes_evaluated": result["episodes_evaluated"],
            **{name: _setting(result, name) for name in SETTINGS},
        },
        sort_keys=True,
        default=str,
    )


def _check_settings(results: list[dict]) -> None:
    for name in SETTINGS:
        values: dict[str, list[str]] = {}
        for r in results:
            values.setdefault(
                json.dumps(_setting(r, name), sort_keys=True, default=str), []
            ).append(method_name(r))
        if len(values) > 1:
            raise ResultsError(
                f"results differ in {name} (rows of other settings cannot share "
                "a table): "
                + "; ".join(f"{k}: {', '.join(v)}" for k, v in sorted(values.items()))
                + "; use --separate-tables for one table per setting"
            )


def leaderboard_table(
    results: list[dict],
    *,
    modes: Iterable[tuple[str, str]] = MODE_COLUMNS,
    metrics: Sequence[Metric] | None = None,
) -> LeaderboardTable:
    """The leaderboard of ``results`` (parsed results files) as cells, with the columns of
    ``metrics`` (default: ``LEADERBOARD_METRICS``, read at call time) in each of ``modes``
    ((key, label) pairs); the markdown table is the default.

    Raises:
        ResultsError (a ValueError): no results, a result lacking a needed key, or results that
            disagree on ``episodes_sha256`` (different episode sets cannot share a table), on
            the number of episodes evaluated, on the dataset name/split, or on a ``SETTINGS``
            entry (max_steps, spec, schema versions).
    """
    results = list(results)
    if not results:
        raise ResultsError("no results to tabulate")
    for i, r in enumerate(results):
        validate_results(r, f"results[{i}] ({method_name(r)})")
    shas: dict[str, list[str]] = {}
    for r in results:
        shas.setdefault(r["episodes_sha256"], []).append(method_name(r))
    if len(shas) > 1:
        raise ResultsError(
            "results disagree on episodes_sha256 (different episode sets cannot "
            "share a table): "
            + "; ".join(
                f"{sha[:SHA_PREFIX]}: {', '.join(names)}" for sha, names in sorted(shas.items())
            )
        )
    header = _header(results)
    _check_settings(results)
    named = sorted(zip(display_names(results), results, strict=True), key=_sort_key)
    columns = _columns(modes, LEADERBOARD_METRICS if metrics is None else metrics)
    return LeaderboardTable(
        header=header,
        columns=columns,
        plain=_rows([(n, r) for n, r in named if not r["privileged"]], columns, bold_best=True),
        privileged=_rows([(n, r) for n, r in named if r["privileged"]], columns, bold_best=False),
    )


def leaderboard_markdown(results: list[dict], *, separate_tables: bool = False) -> str:
    """The leaderboard for ``results`` (parsed results files) as markdown, ending in a newline.

    separate_tables: results whose settings (episode set, number of episodes, ``SETTINGS``)
    differ get one section each, instead of being refused.

    Raises:
        ResultsError: see ``leaderboard_table``.
    """
    results = list(results)
    groups: dict[str, list[dict]] = {}
    for r in results:
        groups.setdefault(_settings_key(r), []).append(r)
    lines = ["# sos-bench leaderboard", ""]
    if separate_tables and len(groups) > 1:
        for k, key in enumerate(sorted(groups), 1):
            settings = json.loads(key)
            spec = settings["spec"]
            spec_text = (
                ", ".join(f"{n} {v}" for n, v in sorted(spec.items()))
                if isinstance(spec, dict)
                else str(spec)
            )
            conditions = Conditions.from_record(settings["conditions"])
            lines += [
                f"## Settings {k}: max_steps {settings['max_steps']}; results schema "
                f"{settings['results_schema_version']}"
                + ("" if conditions.is_default else f"; {conditions.label()}"),
                "",
                f"Spec: {spec_text}.",
                "",
            ]
            lines += _body(groups[key])
    else:
        lines += _body(results)
    lines.append(TOUR_FOOTNOTE if any(map(is_tour_result, results)) else FOOTNOTE)
    return "\n".join(lines) + "\n"


def _body(results: list[dict]) -> list[str]:
    """The lines of one leaderboard (a tour leaderboard for the results of tour episodes)."""
    if any(map(is_tour_result, results)):
        return tour_markdown_body(results)
    return _markdown_body(leaderboard_table(results))


def training_notes(table: LeaderboardTable) -> list[str]:
    """One line per row whose results record how its policy was trained (``policy.training``,
    learned policies), in the table's order: ``(name): (training)``."""
    return [
        f"{row.name}: {row.result['policy']['training']}"
        for row in (*table.plain, *table.privileged)
        if isinstance(row.result.get("policy", {}).get("training"), str)
    ]


def _markdown_body(table: LeaderboardTable) -> list[str]:
    """The header line, the tables of one leaderboard and the training of its learned rows."""
    lines = [table.header, ""]
    if table.plain:
        lines += [*_table(table.plain, table.columns), ""]
    if table.privileged:
        lines += [f"### {PRIVILEGED_TITLE}", "", *_table(table.privileged, table.columns), ""]
    notes = training_notes(table)
    if notes:
        lines += ["Training of the learned rows:", "", *(f"- {_escape(n)}" for n in notes), ""]
        if _surface_targets(table):
            lines += [SURFACE_NOTE, ""]
    return lines


SURFACE_NOTE = (
    "Surface targets (docs/spec.md section 16): the learned rows were trained on point targets "
    "only and do not see the target's normal (their network's observation has no "
    "`target_normal`); they are the point-target policies run as they are."
)


def _surface_targets(table: LeaderboardTable) -> bool:
    """The results were made on an episode file of schema v2 (surface targets)."""
    from .episodes.schema import SURFACE_SCHEMA_VERSION

    return any(
        (row.result.get("dataset") or {}).get("schema_version") == SURFACE_SCHEMA_VERSION
        for row in (*table.plain, *table.privileged)
    )


# --------------------------------------------------------------------------------------------
# tours

#: The metrics of a tour leaderboard's two tables of all episodes, in each mode (tour_spl is
#: the rows' spl; the sort key, ``SORT_BY``, is the same statistic).
TOUR_MAIN_METRICS = ("sr", "tour_spl")
TOUR_DETAIL_METRICS = ("progress", "ppl", "order_regret")
#: The per-K table: these metrics of the episodes with K targets, in this mode.
TOUR_PER_K_METRICS = ("sr", "tour_spl")
TOUR_PER_K_MODE = "ncns"


def is_tour_result(result: Mapping[str, Any]) -> bool:
    """The result of a tour episode set (its mode blocks hold tour SPL)."""
    return any(
        isinstance(block, Mapping) and "tour_spl" in block
        for block in (result.get("modes") or {}).values()
    )


def _tour_metric(key: str) -> Metric:
    from .metrics import TOUR_METRICS

    found = {m.key: m for m in (*LEADERBOARD_METRICS, *TOUR_METRICS)}[key]
    if key == "sr":  # the same statistic, said of a tour
        from dataclasses import replace

        found = replace(
            found,
            description="success rate, the percentage of episodes in which every target was seen.",
        )
    return found


def tour_main_metrics() -> list[Metric]:
    """The metrics of a tour leaderboard's first table (``TOUR_MAIN_METRICS``)."""
    return [_tour_metric(k) for k in TOUR_MAIN_METRICS]


def per_k_blocks(result: Mapping[str, Any], mode: str = TOUR_PER_K_MODE) -> dict[int, dict]:
    """{K: the aggregate block (``metrics.aggregate``, the result's seed) of the rows of
    ``mode`` with K targets}, K ascending, from the result's per-episode rows."""
    from .metrics import aggregate

    by_k: dict[int, list[dict]] = {}
    for row in result.get("episodes") or []:
        if row.get("mode") == mode and "target_count" in row:
            by_k.setdefault(int(row["target_count"]), []).append(row)
    return {k: aggregate(by_k[k], seed=result.get("seed", 0)) for k in sorted(by_k)}


def tour_markdown_body(results: list[dict]) -> list[str]:
    """The lines of the leaderboard of tour results (``leaderboard_table``'s checks and row
    order): SR and tour SPL in every mode; progress, PPL and order regret in every mode; SR and
    tour SPL per number of targets K (NC&NS, from the rows); each with the privileged rows
    (the oracles) in a table of their own, and the training notes of the learned rows."""
    main = leaderboard_table(results, metrics=tour_main_metrics())
    detail = leaderboard_table(results, metrics=[_tour_metric(k) for k in TOUR_DETAIL_METRICS])
    per_k = [(r, {f"k{k}": block for k, block in per_k_blocks(r).items()}) for r in results]
    counts = sorted({int(key[1:]) for _r, blocks in per_k for key in blocks})
    k_columns = _columns(
        [(f"k{k}", f"K = {k}") for k in counts], [_tour_metric(k) for k in TOUR_PER_K_METRICS]
    )
    by_id = {id(r): blocks for r, blocks in per_k}
    mode_label = dict(MODE_COLUMNS)[TOUR_PER_K_MODE]

    def k_rows(rows: tuple[TableRow, ...], bold: bool) -> tuple[TableRow, ...]:
        named = [(row.name, {**row.result, "modes": by_id[id(row.result)]}) for row in rows]
        return _rows(named, k_columns, bold_best=bold)

    lines = [main.header, ""]
    for title, table in (
        ("All episodes: SR and tour SPL", main),
        ("All episodes: progress, PPL and order regret", detail),
    ):
        lines += [f"## {title}", ""]
        lines += _plain_and_privileged(table.plain, table.privileged, table.columns)
    lines += [f"## By number of targets K ({mode_label})", ""]
    lines += _plain_and_privileged(
        k_rows(main.plain, True), k_rows(main.privileged, False), k_columns
    )
    notes = training_notes(main)
    if notes:
        lines += ["Training of the learned rows:", "", *(f"- {_escape(n)}" for n in notes), ""]
    return lines


def _plain_and_privileged(
    plain: tuple[TableRow, ...], privileged: tuple[TableRow, ...], columns: tuple[Column, ...]
) -> list[str]:
    lines = []
    if plain:
        lines += [*_table(plain, columns), ""]
    if privileged:
        lines += [f"### {PRIVILEGED_TITLE}", "", *_table(privileged, columns), ""]
    return lines


def _tour_footnote() -> str:
    keys = dict.fromkeys((*TOUR_MAIN_METRICS, *TOUR_DETAIL_METRICS))
    return (
        " ".join(f"{m.label}: {m.description}" for m in map(_tour_metric, keys))
        + " A target counts once it has been seen; an episode ends when every target has been "
        "seen, at its step budget, or (NC&NS) at a collision. Brackets: 95 % percentile "
        "bootstrap confidence interval, stratified by scene (order regret: over the successful "
        "episodes). Modes: C&S = collisions with sliding, C&NS = collisions without sliding, "
        "NC&NS = a collision ends the episode. Bold: the best comparable value of each column "
        "(ties all bold). Rows sorted by tour SPL (NC&NS)."
    )


TOUR_FOOTNOTE = _tour_footnote()


# --------------------------------------------------------------------------------------------
# per scene

PER_SCENE_TITLE = "# sos-bench results per scene"
ALL_SCENES = "All scenes"
PRIVILEGED_MARK = "\u2020"  # dagger: a privileged method's column


def per_scene_markdown(results: list[dict]) -> str:
    """SR and SPL of every scene for ``results`` (parsed results files) as markdown, ending in
    a newline (module docstring). A result without a mode's ``per_scene`` block prints dashes.

    Raises:
        ResultsError: see ``leaderboard_table`` (the same results share a per-scene table).
    """
    table = leaderboard_table(results)
    rows = table.plain + table.privileged
    names = [
        _escape(row.name) + (f" {PRIVILEGED_MARK}" if row.result["privileged"] else "")
        for row in rows
    ]
    lines = [PER_SCENE_TITLE, "", table.header, ""]
    for mode, mode_label in sorted(MODE_COLUMNS, key=lambda m: m[0] != SORT_BY[0]):
        blocks = [(row.result.get("per_scene") or {}).get(mode) or {} for row in rows]
        scenes = sorted({sid for block in blocks for sid in block}, key=str)
        if not scenes:
            continue
        for metric in LEADERBOARD_METRICS:
            lines += [
                f"## {metric.label} ({mode_label})",
                "",
                "| Scene | Episodes | " + " | ".join(names) + " |",
                "|:---|---:|" + "---:|" * len(rows),
            ]
            for sid in scenes:
                counts = {b[sid].get("episodes") for b in blocks if sid in b}
                count = str(counts.pop()) if len(counts) == 1 else DASH
                cells = [block_cell(b.get(sid), metric).markdown for b in blocks]
                lines.append(f"| {_escape(str(sid))} | {count} | " + " | ".join(cells) + " |")
            totals = [block_cell(row.result["modes"].get(mode), metric).markdown for row in rows]
            episodes = str(rows[0].result["episodes_evaluated"])
            lines += [f"| {ALL_SCENES} | {episodes} | " + " | ".join(totals) + " |", ""]
    lines.append(
        "Brackets: 95 % percentile bootstrap confidence interval over the scene's episodes "
        f"(in the last row, over all episodes, stratified by scene, as in the leaderboard). "
        f"{PRIVILEGED_MARK}: {PRIVILEGED_TITLE.lower()}. Columns sorted as the leaderboard's "
        "rows. Modes: C&S = collisions with sliding, C&NS = collisions without sliding, "
        "NC&NS = a collision ends the episode."
    )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# files


def leaderboard_of_files(
    results_paths: Iterable[str | Path], *, separate_tables: bool = False, per_scene: bool = False
) -> str:
    """The leaderboard of results files, every number recomputed from their per-episode rows
    (``results.load_verified_results``: a file whose stored numbers differ is refused);
    per_scene: their ``per_scene_markdown`` instead (one table, so not with separate_tables).
    """
    results = load_verified_results(results_paths)
    if per_scene:
        if separate_tables:
            raise ValueError("a per-scene table has no separate tables")
        return per_scene_markdown(results)
    return leaderboard_markdown(results, separate_tables=separate_tables)


def _is_table_file(path: Path) -> bool:
    try:
        Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    return not is_results_file(path)


TABLE_OUTPUT = OutputKind("a markdown table", _is_table_file)
"""What ``leaderboard --out`` may replace: an earlier table (markdown), never results or data."""


def write_leaderboard(
    markdown_path: str | Path,
    results_paths: Iterable[str | Path],
    *,
    separate_tables: bool = False,
    per_scene: bool = False,
) -> str:
    """Render the leaderboard of ``results_paths`` and write it atomically; returns the text.
    An existing file at ``markdown_path`` is replaced only if it is a text file other than a
    results file (a slip such as ``--out results.json`` loses nothing)."""
    check_output_path(markdown_path, replaces=TABLE_OUTPUT)
    text = leaderboard_of_files(results_paths, separate_tables=separate_tables, per_scene=per_scene)
    atomic_write_text(markdown_path, text)
    return text


def check_leaderboard(
    markdown_path: str | Path,
    results_paths: Iterable[str | Path],
    *,
    separate_tables: bool = False,
    per_scene: bool = False,
) -> bool:
    """True when the file at ``markdown_path`` equals the markdown regenerated from the results
    (numbers recomputed from their rows, as ``leaderboard_of_files``).

    A missing markdown file is False; unusable or tampered results raise ResultsError.
    """
    expected = leaderboard_of_files(
        results_paths, separate_tables=separate_tables, per_scene=per_scene
    )
    try:
        current = Path(markdown_path).read_bytes().decode("utf-8")
    except (FileNotFoundError, UnicodeDecodeError):
        return False
    return current == expected
