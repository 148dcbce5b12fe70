"""The paper's Table I ("Sight Over Site", Sec. IV-B) and the table that sets ours beside it.

    files = sorted(Path("leaderboards/sos-procedural-v1-test").glob("*.json"))
    print(paper_comparison_markdown(paper_comparison_rows(load_results(files))))

``PAPER_TABLE_I`` holds the paper's values as printed (SR in %, SPL). ``PAIRS`` says which of
our policies stands for which of the paper's rows; what differs for each pair is in
docs/paper-comparison.md, whose table is this module's output (a test checks it).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from .leaderboard import format_value
from .metrics import METRIC_BY_KEY
from .modes import Mode

__all__ = [
    "PAIRS",
    "PAPER_TABLE_I",
    "PaperRow",
    "paper_comparison_markdown",
    "paper_comparison_rows",
]


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table I: SR (%) and SPL per mode, as printed."""

    method: str
    sr: Mapping[str, float]
    spl: Mapping[str, float]


PAPER_TABLE_I = (
    PaperRow(
        "Random",
        {"cs": 20.67, "cns": 15.87, "ncns": 5.53},
        {"cs": 0.0628, "cns": 0.0302, "ncns": 0.0264},
    ),
    PaperRow(
        "Obstacle Avoider",
        {"cs": 13.7, "cns": 13.7, "ncns": 13.7},
        {"cs": 0.1017, "cns": 0.1017, "ncns": 0.1017},
    ),
    PaperRow(
        "DD-PPO",
        {"cs": 93.75, "cns": 74.28, "ncns": 19.61},
        {"cs": 0.6224, "cns": 0.3351, "ncns": 0.1233},
    ),
    PaperRow(
        "Ours",
        {"cs": 92.07, "cns": 90.38, "ncns": 81.49},
        {"cs": 0.6657, "cns": 0.6536, "ncns": 0.6021},
    ),
)

PAIRS = (
    ("Random", "random"),
    ("Obstacle Avoider", "obstacle-avoider"),
    ("DD-PPO", "ddppo"),
    ("Ours", "sos"),
)
"""(the paper's row, our policy id)."""


def paper_comparison_rows(
    results: Iterable[Mapping[str, Any]],
) -> list[tuple[PaperRow, Mapping[str, Any] | None]]:
    """Each paper row with our result of its paired policy (matched by ``policy.id``; None
    when ``results`` has none)."""
    by_id = {str(r["policy"].get("id")): r for r in results}
    table = {row.method: row for row in PAPER_TABLE_I}
    return [(table[method], by_id.get(policy)) for method, policy in PAIRS]


def _ours(result: Mapping[str, Any] | None, mode: str, key: str) -> str:
    stat = ((result or {}).get("modes", {}).get(mode) or {}).get(key)
    if not isinstance(stat, dict) or stat.get("mean") is None:
        return "\u2013"
    metric = METRIC_BY_KEY[key]
    text = format_value(metric, stat["mean"])
    return f"{text} %" if metric.percent else text


def paper_comparison_markdown(rows: list[tuple[PaperRow, Mapping[str, Any] | None]]) -> str:
    """A markdown table: per mode, the paper's SR and SPL and ours, one line per paper row."""
    head = ["Method", "source"] + [f"{label} ({m.label})" for m in Mode for label in ("SR", "SPL")]
    lines = ["| " + " | ".join(head) + " |", "|:---|:---|" + "---:|" * (len(head) - 2)]
    modes = Mode.values()
    for paper, ours in rows:
        paper_cells = [c for m in modes for c in (f"{paper.sr[m]:g} %", f"{paper.spl[m]:g}")]
        our_cells = [c for m in modes for c in (_ours(ours, m, "sr"), _ours(ours, m, "spl"))]
        name = str((ours or {}).get("policy", {}).get("id", "\u2013"))
        lines.append("| " + " | ".join([paper.method, "paper (Gibson)", *paper_cells]) + " |")
        lines.append("| " + " | ".join(["", f"ours: `{name}`", *our_cells]) + " |")
    return "\n".join(lines) + "\n"
