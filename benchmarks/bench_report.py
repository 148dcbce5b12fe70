"""The HTML report at scale: 2,000 episodes x 6 policies, build time and page sizes.

1. Tables and lists: the six committed results of sos-procedural-v1 test (420 episodes each)
   are grown to 2,000 episodes by reusing their rows (episode ids suffixed ``/rK``, scenes
   kept; aggregates and per-scene blocks recomputed with the harness's own ``aggregate``), and
   the site is built without episode pages (``worst=0``): index, policy pages, episode list.
2. Episode pages (the depth players): three baselines evaluated with trajectories on one
   episode per test scene, the site built with the default rule (each policy's 3 worst
   episodes per mode); time and bytes per episode page. At 2,000 x 6 the rule gives at most
   6 policies x 3 modes x 3 = 54 episode pages, whatever the number of episodes.

Run: `make bench` or `.venv/bin/python -m benchmarks.bench_report`.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from sos_bench.datasets import load_recipe
from sos_bench.evaluate import ALL_MODES, EvaluationRequest, evaluate
from sos_bench.metrics import aggregate, per_scene
from sos_bench.report import DEFAULT_WORST, build_report

from .common import print_table

EPISODES = 2000
COMMITTED = Path(__file__).resolve().parents[1] / "leaderboards" / "sos-procedural-v1-test"
PLAYER_POLICIES = ("oracle-inspection", "oracle-navigation", "random", "obstacle-avoider")
POLICIES_AT_SCALE = 6


def grown_results(data: dict, episodes: int) -> dict:
    """The results dict with ``episodes`` episodes per mode, reusing its rows in turn."""
    out = dict(data)
    rows = []
    for mode in data["modes"]:
        real = [r for r in data["episodes"] if r["mode"] == mode]
        for i in range(episodes):
            row = dict(real[i % len(real)])
            if i >= len(real):
                row["episode_id"] = f"{row['episode_id']}/r{i // len(real)}"
            rows.append(row)
    out["episodes"] = rows
    out["episodes_evaluated"] = out["episodes_requested"] = episodes
    out["episodes_sha256"] = "0" * 64  # a synthetic set: no episode file matches it
    out["modes"] = {
        m: aggregate([r for r in rows if r["mode"] == m], seed=data["seed"]) for m in data["modes"]
    }
    out["per_scene"] = {
        m: per_scene([r for r in rows if r["mode"] == m], seed=data["seed"]) for m in data["modes"]
    }
    out.pop("trajectories_file", None)
    return out


def _kb(path: Path) -> str:
    return f"{path.stat().st_size / 1024:,.0f}"


def _tree_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="sos-bench-report-") as tmp:
        tmp = Path(tmp)
        paths = []
        for source in sorted(COMMITTED.glob("*.json")):
            grown = grown_results(json.loads(source.read_text()), EPISODES)
            paths.append(tmp / "results" / source.name)
            paths[-1].parent.mkdir(parents=True, exist_ok=True)
            paths[-1].write_text(json.dumps(grown))
        t0 = time.perf_counter()
        site = build_report(paths, tmp / "site", worst=0)
        t_tables = time.perf_counter() - t0
        (entry,) = site.sets
        folder = site.out / entry.key
        policy_pages = sorted(folder.glob("policy-*.html"))
        rows = [
            ["index.html (leaderboard, 4 tabs)", _kb(site.index)],
            ["largest policy page", _kb(max(policy_pages, key=lambda p: p.stat().st_size))],
            ["episodes.html (every episode x policy, 3 tabs)", _kb(folder / "episodes.html")],
            ["whole site", f"{_tree_bytes(site.out) / 1024:,.0f}"],
        ]
        print_table(
            f"Report of {EPISODES:,} episodes x {len(paths)} policies x 3 modes, "
            f"no episode pages: built in {t_tables:.1f} s (one process)",
            ["page", "KiB"],
            rows,
        )

        split = load_recipe("sos-procedural-v1").split("test")
        player_paths = []
        for policy in PLAYER_POLICIES:
            out = tmp / "players" / f"{policy}.json"
            evaluate(
                EvaluationRequest(
                    policy=policy,
                    policy_args={},
                    episodes=split.committed_path,
                    modes=ALL_MODES,
                    trajectories=True,
                    max_episodes_per_scene=1,
                ),
                out,
                workers=1,
                progress=False,
            )
            player_paths.append(out)
        t0 = time.perf_counter()
        site = build_report(player_paths, tmp / "players-site", worst=DEFAULT_WORST)
        t_pages = time.perf_counter() - t0
        (entry,) = site.sets
        folder = site.out / entry.key
        pages = sorted(folder.glob("episode-*.html"))
        html = sum(p.stat().st_size for p in pages) / len(pages)
        assets = sum(_tree_bytes(folder / p.stem) for p in pages) / len(pages)
        per_page = t_pages / len(pages)
        bound = POLICIES_AT_SCALE * len(ALL_MODES) * DEFAULT_WORST
        # a page's cost is about linear in its trajectories (the frames rendered)
        estimate = bound * per_page * POLICIES_AT_SCALE / len(PLAYER_POLICIES)
        print_table(
            f"Episode pages (depth players, 64x64 frames): {len(PLAYER_POLICIES)} "
            f"baselines x 3 modes with trajectories, worst {DEFAULT_WORST} per policy "
            f"and mode -> {len(pages)} pages",
            [
                "build s",
                "s per episode page",
                "HTML KiB per page",
                "picture + frames KiB per page",
                f"estimate for {POLICIES_AT_SCALE} policies ({bound} pages at most)",
            ],
            [
                [
                    f"{t_pages:.1f}",
                    f"{per_page:.2f}",
                    f"{html / 1024:,.0f}",
                    f"{assets / 1024:,.0f}",
                    f"{estimate:.0f} s",
                ]
            ],
        )


if __name__ == "__main__":
    main()
