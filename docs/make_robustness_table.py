"""Evaluate every baseline under each visibility rule and noise model and write docs/robustness.md.

Run from the repository root:
    python docs/make_robustness_table.py               # evaluate what is missing, then the table
    python docs/make_robustness_table.py --table-only  # the table of docs/robustness/'s results

The episodes are the first EPISODES_PER_SCENE episodes of each scene of the sos-procedural-v1
test split (a quick look: the intervals are wide); one results file per (policy, conditions) in
docs/robustness/, evaluated with the default seed (0), one worker.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sos_bench.conditions import Conditions
from sos_bench.datasets import load_recipe
from sos_bench.evaluate import ALL_MODES, EvaluationRequest, evaluate
from sos_bench.io_utils import atomic_write_text
from sos_bench.modes import Mode

DATASET, SPLIT = "sos-procedural-v1", "test"
EPISODES_PER_SCENE = 2
POLICIES = ("oracle-inspection", "oracle-navigation", "sos", "ddppo", "obstacle-avoider", "random")
CONDITIONS = {
    "clean": Conditions(),
    "visibility depth": Conditions(visibility="depth"),
    "visibility depth5x5": Conditions(visibility="depth5x5"),
    "depth noise stereo": Conditions(depth_noise="stereo"),
    "depth noise kinect": Conditions(depth_noise="kinect"),
    "actuation noise locobot": Conditions(actuation_noise="locobot"),
}
HERE = Path(__file__).resolve().parent
RESULTS = HERE / "robustness"
TABLE = HERE / "robustness.md"


def results_path(policy: str, label: str) -> Path:
    return RESULTS / f"{policy}--{label.replace(' ', '-')}.json"


def run_missing() -> None:
    episodes = load_recipe(DATASET).split(SPLIT).committed_path
    RESULTS.mkdir(exist_ok=True)
    for policy in POLICIES:
        for label, conditions in CONDITIONS.items():
            out = results_path(policy, label)
            if out.exists():
                continue
            print(f"{policy} / {label}", flush=True)
            request = EvaluationRequest(
                policy=policy,
                policy_args={},
                episodes=episodes,
                modes=ALL_MODES,
                max_episodes_per_scene=EPISODES_PER_SCENE,
                conditions=conditions,
            )
            evaluate(request, out, workers=1, progress=False)


def table() -> str:
    header = "| policy | conditions | " + " | ".join(
        f"SR {Mode(m).label} | SPL {Mode(m).label}" for m in ALL_MODES
    )
    lines = [header + " |", "|---|---|" + "---:|---:|" * len(ALL_MODES)]
    evaluated = set()
    for policy in POLICIES:
        for label in CONDITIONS:
            data = json.loads(results_path(policy, label).read_text(encoding="utf-8"))
            evaluated.add(data["episodes_evaluated"])
            cells = []
            for m in ALL_MODES:
                block = data["modes"][m]
                cells.append(f"{100 * block['sr']['mean']:.1f}")
                cells.append(f"{block['spl']['mean']:.3f}")
            name = data["policy"]["name"]
            lines.append(f"| {name} | {label} | " + " | ".join(cells) + " |")
    (count,) = evaluated
    intro = (
        f"{count} episodes (the first {EPISODES_PER_SCENE} of each scene of the {DATASET} "
        f"{SPLIT} split), seed 0; SR in %, SPL in [0, 1]; made by "
        "`python docs/make_robustness_table.py` from the results in `docs/robustness/`."
    )
    return "\n".join([intro, "", *lines]) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table-only", action="store_true")
    args = parser.parse_args()
    if not args.table_only:
        run_missing()
    text = TABLE.read_text(encoding="utf-8")
    begin, end = "<!-- table -->\n", "<!-- /table -->\n"
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    atomic_write_text(TABLE, head + begin + table() + end + tail)
    print(f"wrote {TABLE}")


if __name__ == "__main__":
    main()
