"""docs/robustness.md is the table of the results in docs/robustness/, made under the
conditions its rows name (docs/make_robustness_table.py)."""

import json
from pathlib import Path

import pytest

from sos_bench.conditions import Conditions
from sos_bench.results import load_verified_results

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_robustness_table_is_its_results(docs_script):
    script = docs_script("make_robustness_table")
    text = (DOCS / "robustness.md").read_text(encoding="utf-8")
    assert script.table() in text
    load_verified_results(sorted((DOCS / "robustness").glob("*.json")))  # numbers = rows
    for policy in script.POLICIES:
        for label, conditions in script.CONDITIONS.items():
            data = json.loads(script.results_path(policy, label).read_text(encoding="utf-8"))
            assert Conditions.from_record(data.get("conditions")) == conditions
            assert data["episodes_file"] == "sos-procedural-v1/test.parquet"
            assert data["max_episodes_per_scene"] == script.EPISODES_PER_SCENE
            if policy == "oracle-inspection" and conditions.actuation is None:
                for block in data["modes"].values():
                    assert block["sr"]["mean"] == 1.0
                    assert block["spl"]["mean"] == pytest.approx(1.0, abs=1e-9)
