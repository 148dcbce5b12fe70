"""The README's leaderboard summary quotes the committed results (NC&NS SR / SPL per split)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from sos_bench.leaderboard import format_value
from sos_bench.metrics import METRIC_BY_KEY

ROOT = Path(__file__).resolve().parents[1]
SPLITS = ("sos-procedural-v1", "sos-procedural-v2", "sos-real-v1", "sos-surface-v1")


def _quoted(policy: str, split: str) -> str:
    result = json.loads((ROOT / "leaderboards" / f"{split}-test" / f"{policy}.json").read_text())
    block = result["modes"]["ncns"]
    sr = format_value(METRIC_BY_KEY["sr"], block["sr"]["mean"])
    spl = format_value(METRIC_BY_KEY["spl"], block["spl"]["mean"])
    return f"{sr.removesuffix('.0') if sr == '100.0' else sr} % / {spl}"


def test_the_readme_summary_matches_the_committed_results():
    readme = (ROOT / "README.md").read_text()
    rows = re.findall(r"^\| `([a-z-]+)`[^|]*\|(.*)\|$", readme, flags=re.MULTILINE)
    table = {policy: [c.strip() for c in cells.split("|")] for policy, cells in rows}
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
