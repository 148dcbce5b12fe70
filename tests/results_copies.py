"""Copies of committed results files cut to a few scenes: valid results files (their aggregates
recomputed from the rows kept) that a leaderboard is made of in a fraction of the time, for the
tests of what a table check does (which does not depend on the number of rows)."""

from __future__ import annotations

import json
from pathlib import Path

from sos_bench.results import recomputed_results

COMMITTED_V1 = Path(__file__).resolve().parents[1] / "leaderboards" / "sos-procedural-v1-test"


def committed_results_copies(folder: Path, names, scenes: int = 2) -> list[Path]:
    """``folder``/NAME.json for each name: the committed sos-procedural-v1 results file NAME
    cut to the rows of its first ``scenes`` scenes (2: 60 episodes x 3 modes of 1,260 rows),
    its aggregates recomputed from those rows (every leaderboard read recomputes each
    aggregate's stratified bootstrap from the rows: the time of a whole file)."""
    paths = []
    for name in names:
        data = json.loads((COMMITTED_V1 / f"{name}.json").read_text())
        keep = list(dict.fromkeys(r["scene_id"] for r in data["episodes"]))[:scenes]
        data["episodes"] = [r for r in data["episodes"] if r["scene_id"] in keep]
        data.update(recomputed_results(data, name))
        path = folder / f"{name}.json"
        path.write_text(json.dumps(data, indent=1))
        paths.append(path)
    return paths
