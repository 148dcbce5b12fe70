"""The demo: the main job on the embedded default, end to end.

A procedural apartment (its summary and top-down picture), the sos-procedural-v1 test split
(the committed file, or generated when missing), the baselines evaluated in all modes on the
first episodes of each scene, their leaderboard, and a picture of one episode with two
baselines' trajectories. ``sos-bench demo`` runs it; ``echo`` receives what it prints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from .context import scene_grid
from .datasets import load_recipe
from .episodes import read_episodes, write_episodes
from .episodes.generate import generate_episode_set, scene_jobs
from .episodes.sampling import SamplingParameters
from .evaluate import ALL_MODES, EvaluationRequest, evaluate
from .leaderboard import leaderboard_markdown
from .modes import Mode
from .plots import save_grid_picture
from .report import build_report
from .report.episode_view import episode_view, load_scene_context, save_view_picture
from .results import trajectory_overlays
from .scenes import load_scene
from .summary import format_summary, scene_summary

__all__ = ["DEMO_POLICIES", "DemoOutputs", "run_demo"]

DEMO_POLICIES = ("random", "obstacle-avoider", "oracle-navigation", "oracle-inspection")
"""The baselines the demo evaluates, in the leaderboard's order."""
PICTURE_POLICIES = ("obstacle-avoider", "oracle-navigation")
"""The baselines whose trajectories the episode picture shows (mode ncns)."""
DATASET = "sos-procedural-v1"
SPLIT = "test"
EVALUATION_SEED = 0
DEFAULT_SEED = 0
"""The procedural scene shown first."""
DEFAULT_EPISODES_PER_SCENE = 3
DEFAULT_OUT_DIR = Path("out/demo")


@dataclass(frozen=True)
class DemoOutputs:
    """What ``run_demo`` wrote (and read: ``episodes`` may be the committed split)."""

    scene_picture: Path
    episodes: Path
    results: tuple[Path, ...]
    """One results file per policy of DEMO_POLICIES, with trajectories."""
    leaderboard: Path
    episode_picture: Path
    report: Path
    """The HTML report's index.html."""


def run_demo(
    *,
    seed: int = DEFAULT_SEED,
    episodes_per_scene: int = DEFAULT_EPISODES_PER_SCENE,
    scenes: int | None = None,
    workers: int | None = None,
    out_dir: Path = DEFAULT_OUT_DIR,
    echo: Callable[[str], None] = print,
) -> DemoOutputs:
    """Run the demo into ``out_dir``: scene ``procedural:{seed}``, the baselines on the first
    ``episodes_per_scene`` episodes of each test scene, or of the first ``scenes`` of them
    (None: all; the episodes of those scenes are written to an episode file of ``out_dir``),
    with ``workers`` processes (None: all cores). Each line of its account goes to ``echo``."""
    if scenes is not None and scenes < 1:
        raise ValueError(f"scenes must be >= 1, got {scenes!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = load_scene(f"procedural:{seed}")
    grid = scene_grid(s)
    echo(format_summary(scene_summary(s, grid)))
    picture = out_dir / f"{s.scene_id}.png"
    save_grid_picture(grid, picture, title=f"{s.scene_id} (top-down)")
    echo(f"wrote {picture}\n")

    split = load_recipe(DATASET).split(SPLIT)
    n_scenes = len(split.scenes) if scenes is None else min(scenes, len(split.scenes))
    episodes_file = split.committed_path
    if episodes_file.exists():
        episodes_file = split.committed_file()  # its bytes checked against the recipe's pin
        echo(f"reusing the committed test split {episodes_file}")
        if n_scenes < len(split.scenes):
            episodes_file = first_scenes(episodes_file, n_scenes, out_dir)
            echo(f"its first {n_scenes} scene(s): {episodes_file}")
    else:
        episodes_file = out_dir / f"{DATASET}-{SPLIT}.parquet"
        part = f" (its first {n_scenes} scene(s))" if n_scenes < len(split.scenes) else ""
        echo(f"generating the test split into {episodes_file}{part}")
        jobs = scene_jobs(
            list(split.scenes), split.episodes_per_scene, split.seed, SPLIT, SamplingParameters()
        )
        generate_episode_set(
            jobs[:n_scenes],
            episodes_file,
            workers=workers,
            generator_info={"dataset": DATASET, "split": SPLIT, "seed": split.seed},
        )
    results, results_files = [], []
    for policy in DEMO_POLICIES:
        echo(f"evaluating {policy} on {episodes_per_scene} episode(s) per scene, all modes")
        request = EvaluationRequest(
            policy=policy,
            policy_args={},
            episodes=episodes_file,
            modes=ALL_MODES,
            seed=EVALUATION_SEED,
            trajectories=True,
            max_episodes_per_scene=episodes_per_scene,
        )
        results_files.append(out_dir / "results" / f"{policy}.json")
        results.append(evaluate(request, results_files[-1], workers=workers, progress=False))
    markdown = leaderboard_markdown(results)
    leaderboard = out_dir / "leaderboard.md"
    leaderboard.write_text(markdown)
    echo("\n" + markdown)
    echo(f"wrote {leaderboard} (the full-split table is leaderboards/{DATASET}-{SPLIT}.md)")

    episodes, meta = read_episodes(episodes_file)
    context = load_scene_context(meta, episodes[0].scene_id, episodes_path=episodes_file)
    view = episode_view(episodes[0], meta, context)
    overlays = trajectory_overlays(
        [out_dir / "results" / f"{p}.json" for p in PICTURE_POLICIES],
        view.episode.episode_id,
        Mode.NCNS.value,
    )
    ep_picture = out_dir / "episode.png"
    save_view_picture(view, ep_picture, overlays=overlays)
    echo(f"wrote {ep_picture}")
    site = build_report(results_files, out_dir / "report")
    echo(f"wrote the report: {site.index}")
    return DemoOutputs(
        scene_picture=picture,
        episodes=episodes_file,
        results=tuple(results_files),
        leaderboard=leaderboard,
        episode_picture=ep_picture,
        report=site.index,
    )


def first_scenes(episodes_file: Path, n_scenes: int, out_dir: Path) -> Path:
    """The episodes of the first ``n_scenes`` scenes (file order) of ``episodes_file``, written
    to ``out_dir`` with the same metadata (its scenes those kept)."""
    episodes, meta = read_episodes(episodes_file)
    kept = list(dict.fromkeys(e.scene_id for e in episodes))[:n_scenes]
    subset = [e for e in episodes if e.scene_id in kept]
    meta = replace(meta, scenes={k: v for k, v in meta.scenes.items() if k in kept})
    path = out_dir / f"{DATASET}-{SPLIT}-first-{n_scenes}-scenes.parquet"
    write_episodes(path, subset, meta)
    return path
