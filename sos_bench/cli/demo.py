"""`sos-bench demo`: the demo (``sos_bench.demo.run_demo``) from the command line."""

from __future__ import annotations

from pathlib import Path

import click

from ..demo import DEFAULT_EPISODES_PER_SCENE, DEFAULT_OUT_DIR, DEFAULT_SEED, run_demo
from .common import friendly_errors


@click.command("demo")
@click.option(
    "--seed", type=int, default=DEFAULT_SEED, show_default=True, help="Procedural scene seed."
)
@click.option(
    "--episodes-per-scene",
    type=click.IntRange(1),
    default=DEFAULT_EPISODES_PER_SCENE,
    show_default=True,
    help="Episodes of each test scene to evaluate the baselines on.",
)
@click.option(
    "--scenes",
    type=click.IntRange(1),
    default=None,
    help="Evaluate on the first N scenes of the test split only (default: all 14): a quicker look.",
)
@click.option(
    "--workers", type=click.IntRange(1), default=None, help="Processes (default: all cores)."
)
@click.option(
    "--out-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=DEFAULT_OUT_DIR,
    show_default=True,
)
@friendly_errors
def demo(
    seed: int, episodes_per_scene: int, scenes: int | None, workers: int | None, out_dir: Path
) -> None:
    """The main job on the embedded default, end to end: a procedural apartment (summary and
    picture), the sos-procedural-v1 test split (reused, or generated when missing), the
    baselines evaluated in all modes, the leaderboard, and a picture of one episode."""
    run_demo(
        seed=seed,
        episodes_per_scene=episodes_per_scene,
        scenes=scenes,
        workers=workers,
        out_dir=out_dir,
        echo=click.echo,
    )
