"""The report's HTML pages as strings (pure functions of the model; no timestamps, so the same
results build the same bytes). Styles and scripts are the two files of ``static/``, shipped
into the site's ``assets/`` folder."""

from __future__ import annotations

import html
import json
import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .. import __version__
from ..leaderboard import (
    FOOTNOTE,
    PRIVILEGED_TITLE,
    TOUR_FOOTNOTE,
    Cell,
    LeaderboardTable,
    block_cell,
)
from ..metrics import TOUR_BLOCK_METRICS
from .model import MODE_LABELS, EpisodeSetEntry, PolicyEntry, outcome_counts, worst_rows

if TYPE_CHECKING:
    from ..episodes.schema import Episode
    from ..episodes.tour_schema import TourEpisode
    from ..leaderboard import TableRow

__all__ = [
    "episode_page",
    "episodes_page",
    "index_page",
    "markdown_inline",
    "page",
    "policy_page",
]

esc = html.escape


def markdown_inline(text: str) -> str:
    """The inline markdown the leaderboard's lines use (``**bold**``, backticks) as HTML."""
    out = esc(text, quote=False)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", out)


def page(title: str, body: str, *, root: str, nav: Sequence[tuple[str, str]] = ()) -> str:
    """A whole page; ``root`` is the relative path to the site's root ("" or "../")."""
    links = "".join(f'<a href="{esc(href)}">{esc(text)}</a>' for text, href in nav)
    return (
        '<!doctype html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{esc(title)}</title>\n"
        f'<link rel="stylesheet" href="{root}assets/report.css">\n</head>\n<body>\n'
        f'<header class="site"><a class="home" href="{root}index.html">sos-bench report</a>'
        f"<nav>{links}</nav></header>\n<main>\n{body}\n</main>\n"
        f"<footer>Built by sos-bench {esc(__version__)} from results files; opens from "
        "file:// (nothing is fetched).</footer>\n"
        f'<script src="{root}assets/report.js"></script>\n</body>\n</html>\n'
    )


def _cell_html(cell: Cell, col_key: str) -> str:
    if cell.value is None:
        return f'<td class="missing" data-col="{col_key}">\u2013</td>'
    value = (
        f'<strong class="value">{esc(cell.value)}</strong>'
        if cell.bold
        else f'<span class="value">{esc(cell.value)}</span>'
    )
    ci = f' <span class="ci">{esc(cell.ci)}</span>' if cell.ci else ""
    return f'<td data-col="{col_key}" data-value="{cell.mean!r}">{value}{ci}</td>'


def _table_html(
    table: LeaderboardTable,
    rows: Sequence[TableRow],
    entry: EpisodeSetEntry,
    kind: str,
    tab: str,
    link_prefix: str,
) -> str:
    head = "".join(
        f'<th data-col="{c.mode}:{c.metric.key}" data-higher='
        f'"{int(c.metric.higher_is_better)}">{esc(c.label)}</th>'
        for c in table.columns
    )
    body = []
    for row in rows:
        policy = entry.policy(row.result)
        cells = "".join(
            _cell_html(cell, f"{c.mode}:{c.metric.key}")
            for cell, c in zip(row.cells, table.columns, strict=True)
        )
        body.append(
            f'<tr data-policy="{policy.slug}"><th scope="row"><a href="{link_prefix}'
            f'policy-{policy.slug}.html">{esc(row.name)}</a></th>{cells}</tr>'
        )
    return (
        f'<table class="leaderboard sortable" data-kind="{kind}" data-tab="{tab}">'
        f'<thead><tr><th data-sort-type="text">Method</th>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def _tables(table: LeaderboardTable, entry: EpisodeSetEntry, tab: str, link_prefix: str) -> str:
    out = []
    if table.plain:
        out.append(_table_html(table, table.plain, entry, "plain", tab, link_prefix))
    if table.privileged:
        out.append(
            f"<h3>{esc(PRIVILEGED_TITLE)}</h3>"
            + _table_html(table, table.privileged, entry, "privileged", tab, link_prefix)
        )
    return "\n".join(out)


def _tabs(panels: Sequence[tuple[str, str, str]], box_id: str = "", between: str = "") -> str:
    """A tab box: panels are (key, label, html); the first is selected; ``between`` goes
    between the tab buttons and the panels (content that follows the tab, not in it)."""
    ident = f' id="{box_id}"' if box_id else ""
    buttons = "".join(
        f'<button type="button" role="tab" data-tab="{k}" aria-selected="'
        f'{"true" if i == 0 else "false"}">{esc(label)}</button>'
        for i, (k, label, _h) in enumerate(panels)
    )
    body = "".join(
        f'<div class="tabpanel" data-panel="{k}"{" hidden" if i else ""}>{h}</div>'
        for i, (k, _label, h) in enumerate(panels)
    )
    return (
        f'<div class="tabs" data-tabs{ident}><div class="tablist" role="tablist">'
        f"{buttons}</div>{between}{body}</div>"
    )


def leaderboard_section(entry: EpisodeSetEntry) -> str:
    """The leaderboard of one set: all modes (the markdown table), then one tab per mode with
    every metric."""
    prefix = f"{entry.key}/"
    footnote = TOUR_FOOTNOTE if entry.metrics == TOUR_BLOCK_METRICS else FOOTNOTE
    panels = [("all", "All modes", _tables(entry.table, entry, "all", prefix))]
    panels += [
        (m, MODE_LABELS[m], _tables(entry.mode_tables[m], entry, m, prefix)) for m in entry.modes
    ]
    return (
        f'<section class="episode-set" id="set-{entry.key}" data-set="{entry.key}">'
        f'<h2>{esc(entry.title)}</h2><p class="meta">{markdown_inline(entry.table.header)}'
        f'</p>{_tabs(panels)}<p class="footnote">{markdown_inline(footnote)}</p>'
        f'<p><a href="{prefix}episodes.html">Every episode and its outcomes</a></p></section>'
    )


def index_page(sets: Sequence[EpisodeSetEntry]) -> str:
    body = "<h1>sos-bench leaderboard</h1>" + "".join(leaderboard_section(s) for s in sets)
    return page("sos-bench leaderboard", body, root="")


def _outcome(row: Mapping) -> str:
    return f'<span class="o-{esc(str(row["outcome"]))}">{esc(str(row["outcome"]))}</span>'


def _episode_link(eid: str, pages: Mapping[str, str]) -> str:
    return f'<a href="{esc(pages[eid])}">{esc(eid)}</a>' if eid in pages else esc(eid)


def _rows_table(rows: Sequence[Mapping[str, Any]], pages: Mapping[str, str]) -> str:
    body = "".join(
        f"<tr><td>{_episode_link(str(r['episode_id']), pages)}</td><td>{esc(str(r['scene_id']))}"
        f"</td><td>{_outcome(r)}</td><td>{r['steps']}</td><td>{r['path_length']:.2f}</td>"
        f"<td>{r['spl']:.3f}</td><td>{(r['soft_spl'] or 0.0):.3f}</td><td>{r['collisions']}</td>"
        "</tr>"
        for r in rows
    )
    return (
        '<table class="sortable episodes"><thead><tr><th data-sort-type="text">Episode</th>'
        '<th data-sort-type="text">Scene</th><th data-sort-type="text">Outcome</th>'
        '<th data-higher="0">Steps</th><th data-higher="0">Path (m)</th><th>SPL</th>'
        '<th>SoftSPL</th><th data-higher="0">Collisions</th></tr></thead>'
        f"<tbody>{body}</tbody></table>"
    )


def policy_page(
    entry: EpisodeSetEntry, policy: PolicyEntry, pages: Mapping[str, str], worst: int
) -> str:
    """Per mode: the metrics (the leaderboard's cells), outcome counts, per-scene SR/SPL, the
    worst episodes. ``pages``: {episode_id: href} of the episodes that have a page."""
    data = policy.data
    pol = data["policy"]
    facts = [
        ("policy id", pol.get("id")),
        ("arguments", json.dumps(pol.get("args"), sort_keys=True)),
        ("privileged", "yes (uses the map)" if policy.privileged else "no"),
        ("seed", data.get("seed")),
        ("results file", policy.results.path.name),
        ("sos-bench", data.get("sos_bench_version")),
        ("git", data.get("git_hash")),
        (
            "trajectories",
            "yes" if policy.has_trajectories else "no (evaluate with --trajectories to draw them)",
        ),
    ]
    panels = []
    for mode in entry.modes:
        table = entry.mode_tables[mode]
        row = next((r for r in table.plain + table.privileged if r.result is data), None)
        metrics = ""
        if row is not None:
            metrics = (
                '<table class="metrics"><thead><tr>'
                + "".join(f"<th>{esc(c.metric.label)}</th>" for c in table.columns)
                + "</tr></thead><tbody>"
                "<tr>"
                + "".join(
                    _cell_html(cell, f"{c.mode}:{c.metric.key}")
                    for cell, c in zip(row.cells, table.columns, strict=True)
                )
                + "</tr></tbody></table>"
            )
        rows = policy.rows(mode)
        counts = outcome_counts(rows)
        outcomes = (
            '<table class="outcomes"><thead><tr>'
            + "".join(f'<th class="o-{esc(o)}">{esc(o)}</th>' for o in counts)
            + "</tr></thead><tbody><tr>"
            + "".join(f"<td>{n}</td>" for n in counts.values())
            + "</tr></tbody></table>"
        )
        scenes = (data.get("per_scene") or {}).get(mode) or {}
        scene_rows = "".join(
            f"<tr><td>{esc(str(sid))}</td><td>{block.get('episodes', '')}</td>"
            + "".join(_cell_html(block_cell(block, m), f"{mode}:{m.key}") for m in entry.metrics)
            + "</tr>"
            for sid, block in scenes.items()
        )
        scene_table = (
            '<table class="sortable per-scene"><thead><tr><th data-sort-type="text">'
            "Scene</th><th>Episodes</th>"
            + "".join(
                f'<th data-higher="{int(m.higher_is_better)}">{esc(m.label)}</th>'
                for m in entry.metrics
            )
            + f"</tr></thead><tbody>{scene_rows}</tbody></table>"
        )
        panels.append(
            (
                mode,
                MODE_LABELS[mode],
                (
                    f"{metrics}<h3>Outcomes</h3>{outcomes}<h3>Worst episodes ({worst})</h3>"
                    f"{_rows_table(worst_rows(rows, worst), pages)}"
                    f"<h3>Per scene</h3>{scene_table}"
                ),
            )
        )
    body = (
        f'<h1>{esc(policy.name)}</h1><p class="meta">{esc(entry.title)}</p>'
        '<table class="facts"><tbody>'
        + "".join(f'<tr><th scope="row">{esc(k)}</th><td>{esc(str(v))}</td></tr>' for k, v in facts)
        + "</tbody></table>"
        + _tabs(panels)
    )
    return page(
        f"{policy.name}: {entry.title}",
        body,
        root="../",
        nav=[("Leaderboard", f"../index.html#set-{entry.key}"), ("Episodes", "episodes.html")],
    )


def episodes_page(entry: EpisodeSetEntry, pages: Mapping[str, str]) -> str:
    """Every episode of the set and each policy's outcome and SPL in it, one tab per mode."""
    panels = []
    for mode in entry.modes:
        by_policy = [{str(r["episode_id"]): r for r in p.rows(mode)} for p in entry.policies]
        ids = list(dict.fromkeys(e for rows in by_policy for e in rows))
        head = "".join(f"<th>{esc(p.name)}</th>" for p in entry.policies)
        lines = []
        for eid in ids:
            first = next(rows[eid] for rows in by_policy if eid in rows)
            # compact cells (2,000 episodes x 6 policies x 3 modes): the outcome is the colour
            cells = "".join(
                f'<td class="o-{esc(str(rows[eid]["outcome"]))}">{rows[eid]["spl"]:.3f}</td>'
                if eid in rows
                else '<td class="missing">\u2013</td>'
                for rows in by_policy
            )
            lines.append(
                f"<tr><td>{_episode_link(eid, pages)}</td>"
                f"<td>{esc(str(first['scene_id']))}</td>{cells}</tr>"
            )
        panels.append(
            (
                mode,
                MODE_LABELS[mode],
                (
                    '<table class="sortable all-episodes"><thead><tr><th data-sort-type="text">'
                    f'Episode</th><th data-sort-type="text">Scene</th>{head}</tr></thead>'
                    f"<tbody>{''.join(lines)}</tbody></table>"
                ),
            )
        )
    body = (
        f'<h1>Episodes: {esc(entry.title)}</h1><p class="meta">SPL of each policy; the '
        'colour is the outcome (<span class="o-success">success</span>, <span class='
        '"o-timeout">timeout</span>, <span class="o-collision">collision</span>). Linked '
        "episodes have a page (each policy's worst episodes, and those asked for with "
        "--episode).</p>" + _tabs(panels)
    )
    return page(
        f"Episodes: {entry.title}",
        body,
        root="../",
        nav=[("Leaderboard", f"../index.html#set-{entry.key}")],
    )


def episode_page(
    entry: EpisodeSetEntry,
    episode: Episode | TourEpisode,
    *,
    picture: str,
    picture_size: tuple,
    world_to_pixel: Sequence[float],
    runs: Mapping,
    colours: Mapping[str, str],
    frame_size: tuple,
    fps: float,
) -> str:
    """One episode: the picture with every policy's trajectory (toggle each; one set per mode
    tab), each policy's row, and the depth-frame player.

    runs: {mode: {policy slug: {"poses", "sprite", "frames", "columns", "visible",
    "target_pixel", "outcome"}}} (for a tour also "first_seen": per target the step it was
    first seen, -1 if never: a numbered ring there); picture_size: (width, height) pixels of
    the picture."""
    from ..plots import TARGET_COLOURS

    width, height = picture_size
    t = world_to_pixel
    lines = []
    for mode, by_policy in runs.items():
        for s, run in by_policy.items():
            pts = " ".join(
                f"{t[0] * x + t[1]:.1f},{t[2] * y + t[3]:.1f}" for x, y, _yaw in run["poses"]
            )
            lines.append(
                f'<polyline data-policy="{s}" data-mode="{mode}" stroke="{colours[s]}" '
                f'points="{pts}"/>'
            )
            for k, step in enumerate(run.get("first_seen") or ()):
                if not 0 <= step < len(run["poses"]):
                    continue
                x, y, _yaw = run["poses"][step]
                colour = TARGET_COLOURS[k % len(TARGET_COLOURS)]
                px, py = t[0] * x + t[1], t[2] * y + t[3]
                lines.append(
                    f'<g class="seen-mark" data-policy="{s}" data-mode="{mode}">'
                    f'<circle cx="{px:.1f}" cy="{py:.1f}" r="7" stroke="{colour}"/>'
                    f'<text x="{px + 8:.1f}" y="{py - 6:.1f}" fill="{colour}">{k + 1}</text>'
                    f"<title>T{k + 1} first seen at step {step}</title></g>"
                )
    svg = (
        f'<svg viewBox="0 0 {width} {height}" preserveAspectRatio="none">{"".join(lines)}'
        '<line id="agent-heading" stroke="#000" stroke-width="2.5" style="display:none"/>'
        '<circle id="agent" r="6" fill="#ffd43b" stroke="#000" stroke-width="1.5" '
        'style="display:none"/></svg>'
    )
    legend = "".join(
        f'<label><input type="checkbox" checked data-toggle-policy="{p.slug}">'
        f'<span class="swatch" style="background:{colours[p.slug]}"></span>{esc(p.name)}</label>'
        for p in entry.policies
        if any(p.slug in by for by in runs.values())
    )
    ep = episode
    tour = hasattr(ep, "target_positions")
    row_panels = []
    for mode in entry.modes:
        rows = [
            (p, next((r for r in p.rows(mode) if r["episode_id"] == ep.episode_id), None))
            for p in entry.policies
        ]
        body = "".join(
            f'<tr><th scope="row"><a href="policy-{p.slug}.html">{esc(p.name)}</a></th>'
            + (
                f"<td>{_outcome(r)}</td>"
                + (f"<td>{_seen(r)}</td>" if tour else "")
                + f"<td>{r['steps']}</td><td>{r['path_length']:.2f}</td>"
                f"<td>{r['spl']:.3f}</td><td>{(r['soft_spl'] or 0.0):.3f}</td>"
                f"<td>{r['collisions']}</td>"
                if r
                else f'<td colspan="{7 if tour else 6}" class="missing">not evaluated</td>'
            )
            + "</tr>"
            for p, r in rows
        )
        row_panels.append(
            (
                mode,
                MODE_LABELS[mode],
                (
                    '<table class="sortable episode-rows"><thead><tr><th data-sort-type='
                    '"text">Method</th><th data-sort-type="text">Outcome</th>'
                    + ('<th data-sort-type="text">Seen (order)</th>' if tour else "")
                    + '<th data-higher="0">Steps</th><th data-higher="0">Path (m)</th><th>SPL</th>'
                    '<th>SoftSPL</th><th data-higher="0">Collisions</th></tr></thead>'
                    f"<tbody>{body}</tbody></table>"
                ),
            )
        )
    data = {
        "fps": fps,
        "frame": {"height": frame_size[0], "width": frame_size[1]},
        "world_to_pixel": list(world_to_pixel),
        "policies": [{"slug": p.slug, "name": p.name} for p in entry.policies],
        "modes": runs,
    }
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    player = (
        '<h3>Depth frames</h3><div class="player" data-loaded="0" data-frame="0">'
        '<label>Policy <select id="player-policy"></select></label>'
        '<div id="depth-frame" class="depth"><div class="target"></div></div>'
        '<div class="timeline"><div class="visible-mark" style="display:none"></div>'
        '<input type="range" id="frame-slider" min="0" max="0" value="0"></div>'
        '<div class="controls"><button type="button" id="play">Play</button>'
        '<span id="frame-label"></span></div><div id="player-status" class="status"></div>'
        "</div>"
        if any(runs.values())
        else '<p class="muted">No trajectories: evaluate with --trajectories to draw them and play '
        "their depth frames.</p>"
    )
    body = (
        f"<h1>Episode {esc(ep.episode_id)}</h1>"
        + _episode_meta(ep)
        + _tabs(
            row_panels,
            "episode-modes",
            between=(
                '<div class="episode-layout"><div><div class="topdown">'
                f'<img src="{esc(picture)}" width="{width}" height="{height}" alt="top-down view">'
                f"{svg}</div></div><div>"
                + (f'<div class="legend"><h3>Trajectories</h3>{legend}</div>' if legend else "")
                + f"{player}</div></div>"
            ),
        )
        + f'<script type="application/json" id="episode-data">{payload}</script>'
    )
    return page(
        f"Episode {ep.episode_id}: {entry.title}",
        body,
        root="../",
        nav=[("Leaderboard", f"../index.html#set-{entry.key}"), ("Episodes", "episodes.html")],
    )


def _episode_meta(ep: Episode | TourEpisode) -> str:
    """The line under an episode page's title: its ground truth."""
    from ..episodes.tour_schema import TourEpisode

    if isinstance(ep, TourEpisode):
        order = " \u2192 ".join(f"T{k + 1}" for k in ep.tour_order)
        cells = ", ".join(f"T{k + 1} {n}" for k, n in enumerate(ep.visible_cell_counts))
        return (
            f'<p class="meta">Scene {esc(ep.scene_id)}; {ep.target_count} targets; shortest '
            f"tour {ep.tour_length:.2f} m ({esc(order)}); greedy tour {ep.greedy_length:.2f} m; "
            f"nearest-first tour {ep.nearest_first_length:.2f} m; budget {ep.max_steps} steps; "
            f"cells that see each target: {esc(cells)}. Rings: where a run first saw each "
            "target.</p>"
        )
    return (
        f'<p class="meta">Scene {esc(ep.scene_id)}; shortest inspection path '
        f"{ep.inspection_path_length:.2f} m; navigation path {ep.navigation_path_length:.2f} m "
        f"(target visible after {ep.navigation_visible_length:.2f} m); straight line "
        f"{ep.euclidean_distance:.2f} m; {ep.visible_cell_count} cells see the target.</p>"
    )


def _seen(row: Mapping[str, Any]) -> str:
    """A tour row's targets seen, of K, and the order it saw them in."""
    order = " \u2192 ".join(f"T{k + 1}" for k in row.get("seen_order") or ())
    return esc(f"{row.get('targets_seen', 0)}/{row.get('target_count', '?')}") + (
        f" ({esc(order)})" if order else ""
    )
