"""Drafts of the v2 buildings (apartment, office, hall): walls (``Rect``s), openings and spaces
in the plan frame, before any furniture; each builder draws from the generator it is given."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from ..building_parts import Rect, mm, shared_wall
from ..procedural import procedural_layout
from .records import DOOR_MARGIN, DOOR_WIDTH, WALL_THICKNESS, Opening

_Band = tuple[float, str, tuple[float, float] | None]
"""(depth, kind, room side range or None) of a band of ``_band_building``."""


_Span = tuple[float, float, str, tuple[float, float] | None]
"""(y0, y1, kind, room side range or None): where ``_band_building`` put a band."""


@dataclass
class Draft:
    size: tuple[float, float]
    walls: list  # Rect
    openings: list  # Opening
    spaces: list  # (kind, Rect)
    traits: set
    extra_solids: list  # Solid (cores, chamfers) that are not wall Rects


def _lengths(rng: np.random.Generator, total: float, lo: float, hi: float) -> list[float]:
    """Lengths in about [lo, hi] that sum to ``total`` (one wall thickness between them)."""
    t = WALL_THICKNESS
    n = max(1, round(float((total + t) / (rng.uniform(lo, hi) + t))))
    free = total - (n - 1) * t
    raw = rng.uniform(0.85, 1.15, n)
    parts = [mm(x) for x in raw / raw.sum() * free]
    parts[-1] = mm(free - sum(parts[:-1]))
    return parts


def _cut_run(run: Rect, gaps: Iterable[tuple[float, float]]) -> list[Rect]:
    """The pieces of a straight wall left when the (lo, hi) gaps along it are cut out."""
    along_x = run.x_size >= run.y_size
    lo, hi = (run.x0, run.x1) if along_x else (run.y0, run.y1)
    pieces: list[Rect] = []
    start = lo
    for g0, g1 in [*sorted(gaps), (hi, hi)]:
        g0, g1 = min(max(g0, lo), hi), max(min(g1, hi), lo)
        if g0 - start > 1e-6:
            pieces.append(
                Rect(start, run.y0, g0, run.y1) if along_x else Rect(run.x0, start, run.x1, g0)
            )
        start = max(start, g1)
    return pieces


def _door_gap(
    rng: np.random.Generator, lo: float, hi: float, width: float | None = None
) -> tuple[float, float] | None:
    room = hi - lo - 2 * DOOR_MARGIN
    width = mm(rng.uniform(*DOOR_WIDTH) if width is None else width)
    if room < width:
        return None
    start = mm(lo + DOOR_MARGIN + rng.random() * (room - width))
    return start, mm(start + width)


def _band_building(
    rng: np.random.Generator, width: float, bands: list[_Band]
) -> tuple[Draft, list[_Span], list[list[tuple[str, Rect]]]]:
    """Bands stacked along y (each (depth, kind, room side range or None)) between outer
    walls; room bands are cut into rooms along x. Walls between bands get doors later."""
    t = WALL_THICKNESS
    y = t
    spans: list[_Span] = []
    for depth, kind, sides in bands:
        spans.append((mm(y), mm(y + depth), kind, sides))
        y += depth + t
    size = (mm(width), mm(y))
    walls = [
        Rect(0.0, 0.0, size[0], t),
        Rect(0.0, mm(size[1] - t), size[0], size[1]),
        Rect(0.0, t, t, mm(size[1] - t)),
        Rect(mm(size[0] - t), t, size[0], mm(size[1] - t)),
    ]
    spaces: list[tuple[str, Rect]] = []
    by_band: list[list[tuple[str, Rect]]] = []
    for y0, y1, kind, sides in spans:
        band: list[tuple[str, Rect]]
        if sides is None:
            band = [(kind, Rect(t, y0, mm(size[0] - t), y1))]
        else:
            band, x = [], t
            for length in _lengths(rng, size[0] - 2 * t, *sides):
                band.append((kind, Rect(mm(x), y0, mm(x + length), y1)))
                x += length + t
            walls += [Rect(a.x1, y0, b.x0, y1) for (_, a), (_, b) in pairwise(band)]
        spaces += band
        by_band.append(band)
    return Draft(size, walls, [], spaces, set(), []), spans, by_band


def _band_wall_with_doors(
    rng: np.random.Generator,
    draft: Draft,
    y_lo: float,
    y_hi: float,
    spans: Iterable[tuple[float, float]],
    *,
    wide: bool = False,
    remove: bool = False,
) -> None:
    """The wall between two bands (y_lo..y_hi) with one doorway (or wide opening) in each
    (x0, x1) span, or no wall at all (``remove``: one open plan)."""
    t = WALL_THICKNESS
    run = Rect(t, y_lo, mm(draft.size[0] - t), y_hi)
    if remove:
        draft.openings.append(Opening((run.center[0], run.center[1]), run.x_size, True, True))
        draft.traits.add("open-plan")
        return
    gaps = []
    for x0, x1 in spans:
        if wide:
            gap = _door_gap(rng, x0, x1, rng.uniform(1.5, max(1.5, (x1 - x0) * 0.7)))
        else:
            gap = _door_gap(rng, x0, x1)
        if gap is None:
            gap = _door_gap(rng, x0, x1, DOOR_WIDTH[0])
        if gap is not None:
            gaps.append(gap)
            draft.openings.append(
                Opening(((gap[0] + gap[1]) / 2, (y_lo + y_hi) / 2), gap[1] - gap[0], True, wide)
            )
    draft.walls += _cut_run(run, gaps)


def office_draft(rng: np.random.Generator) -> Draft:
    width = rng.uniform(16.0, 30.0)
    corridor: _Band = (rng.uniform(1.5, 2.2), "corridor", None)
    offices: _Band = (rng.uniform(3.0, 4.5), "office", (2.6, 4.0))
    far: _Band
    other = rng.random()
    if other < 0.5:
        far = (rng.uniform(6.0, 10.0), "open-office", None)
    else:
        far = (rng.uniform(3.0, 4.5), "office", (2.6, 4.0))
    draft, spans, by_band = _band_building(rng, width, [offices, corridor, far])
    draft.traits.add("office-rows")
    _band_wall_with_doors(rng, draft, spans[0][1], spans[1][0], _x_spans(by_band[0]))
    if far[1] == "open-office":
        _band_wall_with_doors(
            rng,
            draft,
            spans[1][1],
            spans[2][0],
            _segments(rng, draft.size[0]),
            wide=True,
            remove=rng.random() < 0.4,
        )
        draft.traits.add("open-plan")
    else:
        _band_wall_with_doors(rng, draft, spans[1][1], spans[2][0], _x_spans(by_band[2]))
    # some offices become meeting rooms
    draft.spaces = [
        ("meeting", r)
        if k == "office" and r.x_size * r.y_size > 13 and rng.random() < 0.5
        else (k, r)
        for k, r in draft.spaces
    ]
    return draft


def _x_spans(band: Iterable[tuple[str, Rect]]) -> list[tuple[float, float]]:
    return [(r.x0, r.x1) for _, r in band]


def _segments(rng: np.random.Generator, width: float) -> list[tuple[float, float]]:
    """Two to four equal stretches along x, one wide opening in each."""
    n = int(rng.integers(2, 5))
    edges = np.linspace(WALL_THICKNESS, width - WALL_THICKNESS, n + 1)
    return [(mm(a), mm(b)) for a, b in pairwise(edges)]


def hall_draft(rng: np.random.Generator) -> Draft:
    width = rng.uniform(12.0, 26.0)
    hall: _Band = (rng.uniform(8.0, 15.0), "hall", None)
    bands = [hall]
    side = rng.random() < 0.6
    if side:
        bands.append((rng.uniform(3.0, 4.5), "office", (3.0, 5.0)))
    draft, spans, by_band = _band_building(rng, width, bands)
    draft.traits.add("hall")
    if side:
        _band_wall_with_doors(
            rng, draft, spans[0][1], spans[1][0], _x_spans(by_band[1]), wide=rng.random() < 0.3
        )
    hall_rect = draft.spaces[0][1]
    if rng.random() < 0.5:
        # a solid core in a lower corner: the hall becomes L-shaped
        cw = mm(hall_rect.x_size * rng.uniform(0.25, 0.4))
        ch = mm(hall_rect.y_size * rng.uniform(0.3, 0.45))
        left = rng.random() < 0.5
        x0 = hall_rect.x0 if left else mm(hall_rect.x1 - cw)
        core = Rect(x0, hall_rect.y0, mm(x0 + cw), mm(hall_rect.y0 + ch))
        draft.walls.append(core)
        draft.traits.add("l-shape")
    return draft


def apartment_draft(rng: np.random.Generator) -> Draft:
    base = procedural_layout(1_000_000_000 + int(rng.integers(1_000_000_000)))
    walls = list(base.walls)
    openings = []
    for d in base.doors:
        o = d.opening
        openings.append(Opening(o.center, d.width, d.runs_along_x))
    rooms = list(base.rooms)
    order = np.argsort([-(r.x_size * r.y_size) for r in rooms], kind="stable")
    kinds = ["bedroom"] * len(rooms)
    names = ["living", "kitchen", "bedroom", "office", "bedroom", "living"]
    for rank, index in enumerate(order):
        kinds[index] = names[rank % len(names)] if rank < 2 else str(rng.choice(names[2:]))
    spaces = list(zip(kinds, rooms, strict=True))
    if base.corridor is not None:
        spaces.append(("corridor", base.corridor))
    traits = set()
    # wide openings between neighbouring rooms: open plan, L- and T-shaped spaces
    pairs = [
        (i, j, w)
        for i in range(len(rooms))
        for j in range(i + 1, len(rooms))
        if (w := shared_wall(rooms[i], rooms[j], WALL_THICKNESS)) is not None
        and max(w.x_size, w.y_size) >= 1.9
    ]
    if pairs:
        for k in rng.permutation(len(pairs))[: int(rng.integers(1, 3))]:
            i, j, wall = pairs[int(k)]
            along_x = wall.x_size > wall.y_size
            lo, hi = (wall.x0, wall.x1) if along_x else (wall.y0, wall.y1)
            gap = _door_gap(rng, lo, hi, rng.uniform(1.5, hi - lo - 2 * DOOR_MARGIN))
            if gap is None:
                continue
            cut = []
            for piece in walls:
                # a piece of this wall: the same cross-section, overlapping the gap
                if along_x:
                    mine = (
                        abs(piece.y0 - wall.y0) < 1e-6
                        and abs(piece.y1 - wall.y1) < 1e-6
                        and piece.x_size > piece.y_size
                        and min(piece.x1, gap[1]) > max(piece.x0, gap[0])
                    )
                else:
                    mine = (
                        abs(piece.x0 - wall.x0) < 1e-6
                        and abs(piece.x1 - wall.x1) < 1e-6
                        and piece.y_size > piece.x_size
                        and min(piece.y1, gap[1]) > max(piece.y0, gap[0])
                    )
                cut += _cut_run(piece, [gap]) if mine else [piece]
            walls = cut
            mid = (gap[0] + gap[1]) / 2
            center = (mid, wall.center[1]) if along_x else (wall.center[0], mid)
            openings.append(Opening(center, gap[1] - gap[0], along_x, True))
            traits.add("open-plan")
            a, b = rooms[i], rooms[j]
            # the union is a rectangle only when both rooms span the same stretch of the wall
            same = (
                (abs(a.x0 - b.x0) < 0.2 and abs(a.x1 - b.x1) < 0.2)
                if along_x
                else (abs(a.y0 - b.y0) < 0.2 and abs(a.y1 - b.y1) < 0.2)
            )
            if not same:
                traits.add("l-shape")
    return Draft(base.size, walls, openings, spaces, traits, [])
