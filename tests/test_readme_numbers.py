"""The README's leaderboard summaries quote the committed results: NC&NS SR / SPL per split, and
the tour table's NC&NS SR, tour SPL, progress, PPL and order regret."""

from __future__ import annotations

import json
import re
from pathlib import Path

from sos_bench.leaderboard import format_value
from sos_bench.metrics import METRIC_BY_KEY, TOUR_BLOCK_METRICS

ROOT = Path(__file__).resolve().parents[1]
SPLITS = ("sos-procedural-v1", "sos-procedural-v2", "sos-real-v1", "sos-surface-v1")


def _quoted(policy: str, split: str) -> str:
    result = json.loads((ROOT / "leaderboards" / f"{split}-test" / f"{policy}.json").read_text())
    block = result["modes"]["ncns"]
    sr = format_value(METRIC_BY_KEY["sr"], block["sr"]["mean"])
    spl = format_value(METRIC_BY_KEY["spl"], block["spl"]["mean"])
    return f"{sr.removesuffix('.0') if sr == '100.0' else sr} % / {spl}"


TOUR_SECTION = "## Inspection rounds (sos-tour-v1)"
TOUR_POLICIES = ("obstacle-avoider", "sos", "ddppo", "random", "oracle-tour", "oracle-greedy")
TOUR_COLUMNS = ("sr", "tour_spl", "progress", "ppl", "order_regret")


def _table(text: str) -> dict[str, list[str]]:
    rows = re.findall(r"^\| `([a-z-]+)`[^|]*\|(.*)\|$", text, flags=re.MULTILINE)
    return {policy: [c.strip() for c in cells.split("|")] for policy, cells in rows}


def _readme_parts() -> tuple[str, str]:
    readme = (ROOT / "README.md").read_text()
    assert TOUR_SECTION in readme, "the README lost its tour section"
    single, tours = readme.split(TOUR_SECTION, 1)
    return single, tours.split("\n## ", 1)[0]


def test_the_readme_tour_table_matches_the_committed_results():
    table = _table(_readme_parts()[1])
    assert set(table) == set(TOUR_POLICIES), sorted(table)
    for policy in TOUR_POLICIES:
        path = ROOT / "leaderboards" / "sos-tour-v1-test" / f"{policy}.json"
        block = json.loads(path.read_text())["modes"]["ncns"]
        quoted = []
        for key in TOUR_COLUMNS:
            metric = next(m for m in TOUR_BLOCK_METRICS if m.key == key)
            text = format_value(metric, block[key]["mean"])
            quoted.append(f"{text.removesuffix('.0')} %" if key == "sr" else text)
        assert table[policy] == quoted, policy


def test_the_readme_summary_matches_the_committed_results():
    table = _table(_readme_parts()[0])
    policies = (
        "sos",
        "obstacle-avoider",
        "ddppo",
        "random",
        "oracle-inspection",
        "oracle-navigation",
    )
    assert set(policies) <= set(table), "the README's leaderboard summary lost a row"
    for policy in policies:
        assert table[policy] == [_quoted(policy, s) for s in SPLITS], policy
