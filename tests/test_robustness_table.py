"""docs/robustness.md is the table of the results in docs/robustness/, made under the
conditions its rows name (docs/make_robustness_table.py)."""

import importlib.util
import json
from pathlib import Path

from sos_bench.conditions import Conditions
from sos_bench.results import load_verified_results

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _script():
    spec = importlib.util.spec_from_file_location("make_robustness_table",
                                                  DOCS / "make_robustness_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_robustness_table_is_its_results():
    script = _script()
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
                    assert block["sr"]["mean"] == 1.0 and block["spl"]["mean"] > 0.9999
