"""What the report shows, read from results files: episode sets, their policies, their tables.

Results are grouped into episode sets by (episodes_sha256, episodes_evaluated): exactly the
results that ``leaderboard_markdown`` accepts in one table, so every number of the site is a
cell of ``leaderboard_table`` (or ``block_cell`` of a per-scene block), printed the same way.

Episode pages (the rule, also in docs/report.md): for every policy and mode, its ``worst``
episodes -- failures first, then the lowest SPL, then the lowest SoftSPL, then by id -- plus
any episode asked for by id. Every other episode is listed with its outcomes but gets no page,
so a set of 2,000 episodes x 6 policies builds at most 6 x 3 x worst depth players.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..leaderboard import (
    MODE_COLUMNS,
    SHA_PREFIX,
    LeaderboardTable,
    is_tour_result,
    leaderboard_table,
    tour_main_metrics,
)
from ..metrics import METRICS, TOUR_BLOCK_METRICS
from ..results import Results, ResultsError

__all__ = [
    "MODE_LABELS",
    "OUTCOME_ORDER",
    "EpisodeSetEntry",
    "PolicyEntry",
    "group_results",
    "outcome_counts",
    "select_episodes",
    "slug",
    "worst_rows",
]

MODE_LABELS = dict(MODE_COLUMNS)
#: Outcomes in the order tables list them (any other outcome follows, sorted).
OUTCOME_ORDER = ("success", "timeout", "collision")


def slug(text: str) -> str:
    """A file-name-safe form of text: lowercase letters, digits, '-' and '_' only."""
    out = re.sub(r"[^a-z0-9_]+", "-", str(text).lower()).strip("-")
    return out or "x"


@dataclass(frozen=True)
class PolicyEntry:
    """One results file in its episode set: ``name`` as the leaderboard prints it, ``slug``
    unique in the set (its page's file name)."""

    results: Results
    name: str
    slug: str

    @property
    def data(self) -> Mapping:
        return self.results.data

    @property
    def privileged(self) -> bool:
        return bool(self.data["privileged"])

    @property
    def has_trajectories(self) -> bool:
        """Evaluated with --trajectories, and the trajectories file is beside the results."""
        path = self.results.trajectories_path
        return path is not None and path.exists()

    def rows(self, mode: str) -> list:
        return [r for r in self.results.rows if r["mode"] == mode]


@dataclass(frozen=True)
class EpisodeSetEntry:
    """The results of one episode set: ``table`` is the markdown leaderboard's, ``mode_tables``
    one table per mode with every metric of ``metrics`` (``metrics.METRICS``; of a tour set,
    ``metrics.TOUR_BLOCK_METRICS``)."""

    key: str
    title: str
    sha256: str
    episodes_evaluated: int
    policies: tuple
    """PolicyEntry, in table order (comparable rows, then privileged)."""
    modes: tuple
    """The modes any of its results evaluated, in ``MODE_COLUMNS`` order."""
    table: LeaderboardTable
    mode_tables: Mapping
    metrics: tuple = METRICS

    def policy(self, result: Mapping) -> PolicyEntry:
        """The entry of a table row's result."""
        return next(p for p in self.policies if p.data is result)


def _set_title(results: Sequence[Results]) -> tuple[str, str]:
    data = results[0].data
    sha = str(data["episodes_sha256"])[:SHA_PREFIX]
    ds = data.get("dataset")
    if ds and ds.get("name"):
        name = f"{ds['name']}" + (f"-{ds['split']}" if ds.get("split") else "")
    else:
        name = "episodes"
    return f"{name}-{sha}", (name if ds and ds.get("name") else f"episode set {sha}")


def group_results(paths: Sequence) -> list[EpisodeSetEntry]:
    """The episode sets of the results files at ``paths``, in order of first appearance.

    Raises:
        ResultsError: no paths, a file that cannot be read, or results of one set that cannot
            share a table (see ``leaderboard_table``).
    """
    loaded = [Results.load(p) for p in paths]
    if not loaded:
        raise ResultsError("no results files given")
    groups: dict = {}
    for res in loaded:
        groups.setdefault((res.data["episodes_sha256"], res.data["episodes_evaluated"]), []).append(
            res
        )
    keys = Counter(_set_title(g)[0] for g in groups.values())
    sets = []
    for (sha, count), members in groups.items():
        key, name = _set_title(members)
        if keys[key] > 1:
            key = f"{key}-{count}"
        datas = [m.data for m in members]
        tours = any(map(is_tour_result, datas))
        # a tour set's "All modes" table: SR and tour SPL (the markdown's first table)
        table = leaderboard_table(datas, metrics=tour_main_metrics() if tours else None)
        by_id = {id(m.data): m for m in members}
        used: set = set()
        policies = []
        for row in table.plain + table.privileged:
            base = s = slug(row.name)
            n = 2
            while s in used:
                s, n = f"{base}-{n}", n + 1
            used.add(s)
            policies.append(PolicyEntry(by_id[id(row.result)], row.name, s))
        modes = tuple(m for m, _ in MODE_COLUMNS if any(m in d["modes"] for d in datas))
        metrics = TOUR_BLOCK_METRICS if tours else METRICS
        mode_tables = {
            m: leaderboard_table(datas, modes=[(m, MODE_LABELS[m])], metrics=metrics) for m in modes
        }
        sets.append(
            EpisodeSetEntry(
                key=key,
                title=f"{name} ({count} episodes)",
                sha256=sha,
                episodes_evaluated=count,
                policies=tuple(policies),
                modes=modes,
                table=table,
                mode_tables=mode_tables,
                metrics=metrics,
            )
        )
    return sets


def _badness(row: Mapping) -> tuple:
    return (
        bool(row["success"]),
        float(row["spl"]),
        float(row["soft_spl"] or 0.0),
        str(row["episode_id"]),
    )


def worst_rows(rows: Sequence[Mapping], k: int) -> list:
    """The k worst rows: failures first, then the lowest SPL, SoftSPL, then by episode id."""
    return sorted(rows, key=_badness)[: max(0, int(k))]


def outcome_counts(rows: Sequence[Mapping]) -> dict:
    """{outcome: count}, outcomes in ``OUTCOME_ORDER`` (those seen), then any other sorted."""
    counts = Counter(str(r["outcome"]) for r in rows)
    order = [o for o in OUTCOME_ORDER if o in counts] + sorted(set(counts) - set(OUTCOME_ORDER))
    return {o: counts[o] for o in order}


def select_episodes(entry: EpisodeSetEntry, worst: int, extra: Sequence[str] = ()) -> list:
    """The ids of the episodes that get a page (module docstring), in order of first choice."""
    chosen = dict.fromkeys(str(e) for e in extra)
    for policy in entry.policies:
        for mode in entry.modes:
            for row in worst_rows(policy.rows(mode), worst):
                chosen.setdefault(str(row["episode_id"]))
    return list(chosen)
