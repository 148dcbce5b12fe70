"""Results files -> the leaderboard table (the paper's Table I layout), as markdown.

``leaderboard_markdown`` is a pure function: the same results give the same bytes (no
timestamps, no dependence on the order of the inputs), so a committed table can be checked
against its results files (``check_leaderboard``).

Results schema read here (other keys are ignored)::

    {"sos_bench_version": "0.1.0", "episodes_sha256": "...", "episodes_evaluated": 420,
     "dataset": {"name", "split", ...} | null,
     "policy": {"id", "name", "args"}, "privileged": false, "seed": 0,
     "modes": {"cs" | "cns" | "ncns": {"sr": {"mean", "ci_low", "ci_high"}, "spl": {...}}}}

Layout: a title, one line naming the episode set, the table of comparable methods, the
privileged methods (oracles that use the map) in a second table, and a footnote. SR is printed
as a percentage with one decimal, SPL with three, each followed by its 95 % CI in brackets; a
mode a result lacks is "–". In each column of the first table the best value, compared at the
printed precision, is bold (ties all bold). Rows are sorted by SPL (NC&NS), best first, then by
name.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .errors import SchemaError
from .io_utils import atomic_write_text
from .modes import Mode

__all__ = ["MODES", "ResultsError", "leaderboard_markdown", "load_results",
           "check_leaderboard", "write_leaderboard"]

#: (results key, column label) of the three evaluation modes, in table order.
MODES = tuple((mode.value, mode.label) for mode in Mode)

DASH = "\u2013"  # en dash: a mode the result lacks
SHA_PREFIX = 12
PRIVILEGED_TITLE = "Privileged (use the map; not comparable)"

REQUIRED_KEYS = ("sos_bench_version", "episodes_sha256", "episodes_evaluated", "policy",
                 "privileged", "modes")


class ResultsError(SchemaError, ValueError):
    """Results that cannot be read or cannot share one table (names the file or method)."""


# --------------------------------------------------------------------------------------------
# validation


def _method_name(result: dict) -> str:
    pol = result.get("policy") if isinstance(result, dict) else None
    if isinstance(pol, dict):
        name = pol.get("name") or pol.get("id")
        if name:
            return str(name)
    return "?"


def _validate(result, where: str) -> None:
    """Raise ResultsError (prefixed by ``where``) when ``result`` lacks what the table needs."""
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
    for key, _label in MODES:
        if key not in modes or modes[key] is None:
            continue
        block = modes[key]
        if not isinstance(block, dict):
            raise ResultsError(f"{where}: modes.{key} must be an object")
        for metric in ("sr", "spl"):
            stat = block.get(metric)
            if stat is None:
                continue
            if not isinstance(stat, dict):
                raise ResultsError(f"{where}: modes.{key}.{metric} must be an object")
            for field in ("mean", "ci_low", "ci_high"):
                x = stat.get(field)
                if x is None:
                    continue
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ResultsError(f"{where}: modes.{key}.{metric}.{field} must be a finite "
                                       f"number or null, got {x!r}")


# --------------------------------------------------------------------------------------------
# formatting


def _stat(result: dict, mode: str, metric: str):
    """(mean, low, high) of one cell, or None when the result lacks it."""
    block = (result["modes"].get(mode) or {}).get(metric)
    if not isinstance(block, dict) or block.get("mean") is None:
        return None
    return block["mean"], block.get("ci_low"), block.get("ci_high")


def _rounded(metric: str, x: float) -> float:
    """The value as printed (SR in percent, one decimal; SPL three decimals)."""
    return round(100.0 * x, 1) if metric == "sr" else round(x, 3)


def _fmt(metric: str, x: float) -> str:
    # "+ 0.0" turns a printed "-0.0" into "0.0"
    value = _rounded(metric, x) + 0.0
    return f"{value:.1f}" if metric == "sr" else f"{value:.3f}"


def _cell(stat, metric: str, bold: bool) -> str:
    if stat is None:
        return DASH
    mean, low, high = stat
    value = _fmt(metric, mean) + (" %" if metric == "sr" else "")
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

    base = [_method_name(r) for r in results]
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


def _columns():
    return [(mode, label, metric) for mode, label in MODES for metric in ("sr", "spl")]


def _table(rows: list[tuple[str, dict]], *, bold_best: bool) -> list[str]:
    cols = _columns()
    header = "| Method | " + " | ".join(f"{'SR' if m == 'sr' else 'SPL'} ({label})"
                                        for _mode, label, m in cols) + " |"
    rule = "|:---|" + "---:|" * len(cols)
    best = {}
    if bold_best:
        for mode, _label, metric in cols:
            vals = [_rounded(metric, s[0]) for _n, r in rows
                    if (s := _stat(r, mode, metric)) is not None]
            best[(mode, metric)] = max(vals) if vals else None
    lines = [header, rule]
    for name, r in rows:
        cells = []
        for mode, _label, metric in cols:
            s = _stat(r, mode, metric)
            b = (s is not None and best.get((mode, metric)) is not None
                 and _rounded(metric, s[0]) == best[(mode, metric)])
            cells.append(_cell(s, metric, b))
        lines.append(f"| {_escape(name)} | " + " | ".join(cells) + " |")
    return lines


def _sort_key(item):
    name, r = item
    s = _stat(r, "ncns", "spl")
    # last key: the modes themselves, so that even identical names sort deterministically
    return (s is None, -(s[0] if s is not None else 0.0), name,
            json.dumps(r["modes"], sort_keys=True, default=str))


def _header(results: list[dict]) -> str:
    names = [_method_name(r) for r in results]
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


FOOTNOTE = (
    "SR: success rate, the percentage of episodes in which the target became visible. "
    "SPL: success weighted by path length, the mean of `s * l / max(p, l)`, l the shortest "
    "inspection path. Brackets: 95 % percentile bootstrap confidence interval, stratified by "
    "scene. Modes: C&S = collisions with sliding, C&NS = collisions without sliding, "
    "NC&NS = a collision ends the episode. Bold: the best comparable value of each column "
    "(ties all bold). Rows sorted by SPL (NC&NS)."
)


def leaderboard_markdown(results: list[dict]) -> str:
    """The leaderboard for ``results`` (parsed results files) as markdown, ending in a newline.

    Raises:
        ResultsError (a ValueError): no results, a result lacking a needed key, or results that
            disagree on ``episodes_sha256`` (different episode sets cannot share a table), on
            the number of episodes evaluated, or on the dataset name/split.
    """
    results = list(results)
    if not results:
        raise ResultsError("no results to tabulate")
    for i, r in enumerate(results):
        _validate(r, f"results[{i}] ({_method_name(r)})")
    shas = {}
    for r in results:
        shas.setdefault(r["episodes_sha256"], []).append(_method_name(r))
    if len(shas) > 1:
        raise ResultsError("results disagree on episodes_sha256 (different episode sets cannot "
                           "share a table): "
                           + "; ".join(f"{sha[:SHA_PREFIX]}: {', '.join(names)}"
                                       for sha, names in sorted(shas.items())))
    header = _header(results)
    named = sorted(zip(_display_names(results), results), key=_sort_key)
    plain = [(n, r) for n, r in named if not r["privileged"]]
    privileged = [(n, r) for n, r in named if r["privileged"]]

    lines = ["# sos-bench leaderboard", "", header, ""]
    if plain:
        lines += _table(plain, bold_best=True) + [""]
    if privileged:
        lines += [f"### {PRIVILEGED_TITLE}", ""] + _table(privileged, bold_best=False) + [""]
    lines.append(FOOTNOTE)
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# files


def load_results(paths) -> list[dict]:
    """Parse results files, in the order given.

    Raises:
        ResultsError: a file is missing, unreadable, not JSON, or lacks a key the table needs
            (the message names the file).
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    out = []
    for path in paths:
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
            raise ResultsError(f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: "
                               f"{e.msg})") from None
        _validate(data, str(path))
        out.append(data)
    return out


def write_leaderboard(markdown_path, results_paths) -> str:
    """Render the leaderboard of ``results_paths`` and write it atomically; returns the text."""
    text = leaderboard_markdown(load_results(results_paths))
    atomic_write_text(markdown_path, text)
    return text


def check_leaderboard(markdown_path, results_paths) -> bool:
    """True when the file at ``markdown_path`` equals the markdown regenerated from the results.

    A missing markdown file is False; unusable results raise ResultsError.
    """
    expected = leaderboard_markdown(load_results(results_paths))
    try:
        current = Path(markdown_path).read_bytes().decode("utf-8")
    except (FileNotFoundError, UnicodeDecodeError):
        return False
    return current == expected
