"""`sos-bench report`: the static HTML site of results files (sos_bench.report)."""

from __future__ import annotations

from pathlib import Path

import click

from ..report import DEFAULT_WORST
from .common import friendly_errors, results_files_argument, scenes_dir_option


@click.command("report")
@results_files_argument
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="The site's folder (open its index.html; nothing is fetched).",
)
@click.option(
    "--episodes",
    "episodes_files",
    multiple=True,
    type=click.Path(path_type=Path),
    help="Episode file(s) of the results, when not at their recorded path nor a "
    "committed dataset split (repeatable; matched by sha256).",
)
@click.option(
    "--worst",
    type=click.IntRange(0),
    default=DEFAULT_WORST,
    show_default=True,
    help="Episode pages for each policy's N worst episodes in each mode.",
)
@click.option(
    "--episode",
    "episode_ids",
    multiple=True,
    metavar="ID",
    help="Also give this episode a page (repeatable).",
)
@scenes_dir_option
@friendly_errors
def report(
    results_files: tuple[Path, ...],
    out: Path,
    episodes_files: tuple[Path, ...],
    worst: int,
    episode_ids: tuple[str, ...],
    scenes_dir: str | None,
) -> None:
    """Build a static HTML report: leaderboards (sortable, per-mode tabs), a page per policy,
    episode pages with trajectories and a depth-frame player (see docs/report.md)."""
    from ..report import build_report

    site = build_report(
        results_files,
        out,
        episodes_files=episodes_files,
        worst=worst,
        episode_ids=episode_ids,
        scenes_dir=scenes_dir,
        log=click.echo,
    )
    click.echo(
        f"wrote {site.index} ({len(site.sets)} episode set(s), "
        f"{site.episode_pages} episode page(s))"
    )
