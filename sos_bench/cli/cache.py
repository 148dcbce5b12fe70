"""`sos-bench cache info|clear`: the derived-data cache of occupancy grids."""

from __future__ import annotations

import json

import click

from .common import friendly_errors


@click.group("cache")
def cache():
    """The derived-data cache (occupancy grids): $SOS_BENCH_CACHE, else ~/.cache/sos-bench."""


@cache.command("info")
@click.option("--json", "as_json", is_flag=True, help="Print path, entries and bytes as JSON.")
@friendly_errors
def cache_info(as_json):
    """Print the cache folder, its number of entries and their size."""
    from ..cache import cache_info as info

    summary = info()
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"path: {summary['path']}\nentries: {summary['entries']}\n"
               f"size: {summary['bytes'] / 1e6:.1f} MB"
               + ("" if summary["enabled"] else "\n(disabled by SOS_BENCH_NO_CACHE)"))


@cache.command("clear")
@friendly_errors
def cache_clear():
    """Delete every cache entry (results never depend on the cache)."""
    from ..cache import clear_cache

    removed = clear_cache()
    click.echo(f"removed {removed['entries']} entries ({removed['bytes'] / 1e6:.1f} MB) from "
               f"{removed['path']}")
