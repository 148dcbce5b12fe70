"""Results files -> the leaderboard table (the paper's Table I layout), as markdown.

``leaderboard_markdown`` is a pure function: the same results give the same bytes (no
timestamps, no dependence on the order of the inputs), so a committed table can be checked
against its results files (``check_leaderboard``).

Results are read and validated by ``sos_bench.results``; the table uses their
``sos_bench_version``, ``episodes_sha256``, ``episodes_evaluated``, ``dataset``, ``policy``,
``privileged``, ``seed`` and, in ``modes``, the statistics of ``metrics.LEADERBOARD_METRICS``
(one column per mode and metric).

Layout: a title, one line naming the episode set, the table of comparable methods, the
privileged methods (oracles that use the map) in a second table, and a footnote. SR is printed
as a percentage with one decimal, SPL with three, each followed by its 95 % CI in brackets; a
mode a result lacks is "–". In each column of the first table the best value, compared at the
printed precision, is bold (ties all bold). Rows are sorted by SPL (NC&NS), best first, then by
name.
"""

from __future__ import annotations

import json
from pathlib import Path

from .io_utils import atomic_write_text
from .metrics import LEADERBOARD_METRICS, METRIC_BY_KEY, Metric
from .results import (ResultsError, load_results, load_verified_results, method_name,
                      validate_results)
from .modes import Mode

__all__ = ["MODES", "ResultsError", "leaderboard_markdown", "leaderboard_of_files",
           "load_results", "check_leaderboard", "write_leaderboard"]

#: (results key, column label) of the three evaluation modes, in table order.
MODES = tuple((mode.value, mode.label) for mode in Mode)

#: Rows are sorted by this (mode, metric key), best first.
SORT_BY = ("ncns", "spl")

DASH = "\u2013"  # en dash: a mode the result lacks
SHA_PREFIX = 12
PRIVILEGED_TITLE = "Privileged (use the map; not comparable)"


# --------------------------------------------------------------------------------------------
# formatting


def _stat(result: dict, mode: str, metric: Metric):
    """(mean, low, high) of one cell, or None when the result lacks it."""
    block = (result["modes"].get(mode) or {}).get(metric.key)
    if not isinstance(block, dict) or block.get("mean") is None:
        return None
    return block["mean"], block.get("ci_low"), block.get("ci_high")


def _rounded(metric: Metric, x: float) -> float:
    """The value as printed (a percentage or a fraction, at the metric's decimals)."""
    return round(100.0 * x if metric.percent else x, metric.decimals)


def _fmt(metric: Metric, x: float) -> str:
    # "+ 0.0" turns a printed "-0.0" into "0.0"
    value = _rounded(metric, x) + 0.0
    return f"{value:.{metric.decimals}f}"


def _cell(stat, metric: Metric, bold: bool) -> str:
    if stat is None:
        return DASH
    mean, low, high = stat
    value = _fmt(metric, mean) + (" %" if metric.percent else "")
    if bold:
        value = f"**{value}**"
    if low is not None and high is not None:
        value += f" [{_fmt(metric, low)}, {_fmt(metric, high)}]"
    return value


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _display_names(results: list[dict]) -> list[str]:
    """Method names; results sharing a name get whichever of policy id, args and seed differ
    among them appended, e.g. ``Random (seed 1)``."""
    def parts(r):
        pol = r["policy"]
        args = pol.get("args")
        args = (", ".join(f"{k}={json.dumps(v, sort_keys=True)}" for k, v in sorted(args.items()))
                if isinstance(args, dict) else json.dumps(args, sort_keys=True))
        return {"id": str(pol.get("id")), "args": args, "seed": f"seed {r.get('seed')}"}

    base = [method_name(r) for r in results]
    names = []
    for r, b in zip(results, base):
        group = [parts(o) for o, ob in zip(results, base) if ob == b]
        if len(group) > 1:
            mine = parts(r)
            extra = [mine[k] for k in ("id", "args", "seed")
                     if len({g[k] for g in group}) > 1 and mine[k]]
            if extra:
                b = f"{b} ({'; '.join(extra)})"
        names.append(b)
    return names


def _columns() -> list[tuple[str, str, Metric]]:
    return [(mode, label, metric) for mode, label in MODES for metric in LEADERBOARD_METRICS]


def _table(rows: list[tuple[str, dict]], *, bold_best: bool) -> list[str]:
    cols = _columns()
    header = "| Method | " + " | ".join(f"{m.label} ({label})" for _mode, label, m in cols) + " |"
    rule = "|:---|" + "---:|" * len(cols)
    best = {}
    if bold_best:
        for mode, _label, metric in cols:
            vals = [_rounded(metric, s[0]) for _n, r in rows
                    if (s := _stat(r, mode, metric)) is not None]
            best_of = max if metric.higher_is_better else min
            best[(mode, metric.key)] = best_of(vals) if vals else None
    lines = [header, rule]
    for name, r in rows:
        cells = []
        for mode, _label, metric in cols:
            s = _stat(r, mode, metric)
            b = (s is not None and best.get((mode, metric.key)) is not None
                 and _rounded(metric, s[0]) == best[(mode, metric.key)])
            cells.append(_cell(s, metric, b))
        lines.append(f"| {_escape(name)} | " + " | ".join(cells) + " |")
    return lines


def _sort_key(item):
    name, r = item
    mode, metric = SORT_BY[0], METRIC_BY_KEY[SORT_BY[1]]
    s = _stat(r, mode, metric)
    value = s[0] if s is not None else 0.0
    # last key: the modes themselves, so that even identical names sort deterministically
    return (s is None, -value if metric.higher_is_better else value, name,
            json.dumps(r["modes"], sort_keys=True, default=str))


def _header(results: list[dict]) -> str:
    names = [method_name(r) for r in results]
    datasets = {}
    for r, n in zip(results, names):
        ds = r.get("dataset")
        if ds:
            key = (ds.get("name"), ds.get("split"))
            datasets.setdefault(key, []).append(n)
    if len(datasets) > 1:
        raise ResultsError("results name different datasets for the same episodes: "
                           + "; ".join(f"{k[0]}/{k[1]}: {', '.join(v)}"
                                       for k, v in sorted(datasets.items(), key=str)))
    counts = {}
    for r, n in zip(results, names):
        counts.setdefault(r["episodes_evaluated"], []).append(n)
    if len(counts) > 1:
        raise ResultsError("results evaluated different numbers of episodes (partial runs cannot "
                           "share a table): "
                           + "; ".join(f"{k}: {', '.join(v)}"
                                       for k, v in sorted(counts.items(), key=str)))
    if datasets:
        (dname, split), = datasets
        what = f"dataset **{dname}**" + (f", split **{split}**" if split else "")
    else:
        what = "a plain episode file (no named dataset)"
    versions = sorted({str(r["sos_bench_version"]) for r in results})
    count = next(iter(counts))
    sha = results[0]["episodes_sha256"][:SHA_PREFIX]
    return (f"Episodes: {what}; {count} episodes; sos-bench {', '.join(versions)}; "
            f"episodes sha256 `{sha}`.")


def _footnote() -> str:
    mode, metric = SORT_BY[0], METRIC_BY_KEY[SORT_BY[1]]
    return (
        " ".join(f"{m.label}: {m.description}" for m in LEADERBOARD_METRICS)
        + " Brackets: 95 % percentile bootstrap confidence interval, stratified by scene. "
        "Modes: C&S = collisions with sliding, C&NS = collisions without sliding, "
        "NC&NS = a collision ends the episode. Bold: the best comparable value of each column "
        f"(ties all bold). Rows sorted by {metric.label} ({dict(MODES)[mode]})."
    )


FOOTNOTE = _footnote()


#: Settings that change what a row means: results that differ in one never share a table.
SETTINGS = ("results_schema_version", "max_steps", "spec", "dataset_schema_version")


def _setting(result: dict, name: str):
    if name == "dataset_schema_version":
        return (result.get("dataset") or {}).get("schema_version")
    return result.get(name)


def _settings_key(result: dict) -> str:
    return json.dumps({"episodes_sha256": result["episodes_sha256"],
                       "episodes_evaluated": result["episodes_evaluated"],
                       **{name: _setting(result, name) for name in SETTINGS}},
                      sort_keys=True, default=str)


def _check_settings(results: list[dict]) -> None:
    for name in SETTINGS:
        values: dict = {}
        for r in results:
            values.setdefault(json.dumps(_setting(r, name), sort_keys=True, default=str),
                              []).append(method_name(r))
        if len(values) > 1:
            raise ResultsError(f"results differ in {name} (rows of other settings cannot share "
                               "a table): " + "; ".join(f"{k[:60]}: {', '.join(v)}"
                                                        for k, v in sorted(values.items()))
                               + "; use --separate-tables for one table per setting")


def leaderboard_markdown(results: list[dict], *, separate_tables: bool = False) -> str:
    """The leaderboard for ``results`` (parsed results files) as markdown, ending in a newline.

    separate_tables: results whose settings (episode set, number of episodes, ``SETTINGS``)
    differ get one section each, instead of being refused.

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
    if separate_tables:
        groups: dict = {}
        for r in results:
            groups.setdefault(_settings_key(r), []).append(r)
        if len(groups) > 1:
            lines = ["# sos-bench leaderboard", ""]
            for k, key in enumerate(sorted(groups), 1):
                settings = json.loads(key)
                spec = settings["spec"]
                spec_text = (", ".join(f"{n} {v}" for n, v in sorted(spec.items()))
                             if isinstance(spec, dict) else str(spec))
                title = (f"## Settings {k}: max_steps {settings['max_steps']}; results "
                         f"schema {settings['results_schema_version']}")
                lines += [title, "", f"Spec: {spec_text}.", ""]
                lines += _body(groups[key])
            lines.append(FOOTNOTE)
            return "\n".join(lines) + "\n"
    lines = ["# sos-bench leaderboard", ""] + _body(results)
    lines.append(FOOTNOTE)
    return "\n".join(lines) + "\n"


def _body(results: list[dict]) -> list[str]:
    """The header line and the tables of results that may share a table (else ResultsError)."""
    shas = {}
    for r in results:
        shas.setdefault(r["episodes_sha256"], []).append(method_name(r))
    if len(shas) > 1:
        raise ResultsError("results disagree on episodes_sha256 (different episode sets cannot "
                           "share a table): "
                           + "; ".join(f"{sha[:SHA_PREFIX]}: {', '.join(names)}"
                                       for sha, names in sorted(shas.items())))
    header = _header(results)
    _check_settings(results)
    named = sorted(zip(_display_names(results), results), key=_sort_key)
    plain = [(n, r) for n, r in named if not r["privileged"]]
    privileged = [(n, r) for n, r in named if r["privileged"]]

    lines = [header, ""]
    if plain:
        lines += _table(plain, bold_best=True) + [""]
    if privileged:
        lines += [f"### {PRIVILEGED_TITLE}", ""] + _table(privileged, bold_best=False) + [""]
    return lines


# --------------------------------------------------------------------------------------------
# files


def leaderboard_of_files(results_paths, *, separate_tables: bool = False) -> str:
    """The leaderboard of results files, every number recomputed from their per-episode rows
    (``results.load_verified_results``: a file whose stored numbers differ is refused)."""
    return leaderboard_markdown(load_verified_results(results_paths),
                                separate_tables=separate_tables)


def write_leaderboard(markdown_path, results_paths, *, separate_tables: bool = False) -> str:
    """Render the leaderboard of ``results_paths`` and write it atomically; returns the text."""
    text = leaderboard_of_files(results_paths, separate_tables=separate_tables)
    atomic_write_text(markdown_path, text)
    return text


def check_leaderboard(markdown_path, results_paths, *, separate_tables: bool = False) -> bool:
    """True when the file at ``markdown_path`` equals the markdown regenerated from the results
    (numbers recomputed from their rows, as ``leaderboard_of_files``).

    A missing markdown file is False; unusable or tampered results raise ResultsError.
    """
    expected = leaderboard_of_files(results_paths, separate_tables=separate_tables)
    try:
        current = Path(markdown_path).read_bytes().decode("utf-8")
    except (FileNotFoundError, UnicodeDecodeError):
        return False
    return current == expected
