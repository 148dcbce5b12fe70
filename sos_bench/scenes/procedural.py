"""Procedural apartments: the benchmark's embedded default scene family (``procedural:SEED``).

World frame z up, metres; the apartment covers [0, size_x] x [0, size_y] with the floor at z = 0.

Layout (all from the seed): the short side of the footprint is cut into bands of rooms; apartments
whose long side reaches ``CORRIDOR_ALWAYS_FROM`` (and half of the smaller ones) get a corridor band
running the full length, with rooms on both sides. Each room band is cut into rooms along its
length. Rooms are numbered in the order they were cut; ``Layout.spaces`` lists the rooms and
then the corridor.

Rooms and the corridor are the clear floor between wall faces. Walls are ``WALL_THICKNESS`` thick
and ``WALL_HEIGHT`` high. Doorways are full-height gaps in the walls (no lintel), so no wall piece
ever floats above the floor and no face of a lintel coincides with a wall's. A random spanning
tree of doors (preferring doors onto the corridor) makes every room reachable; a few extra doors
close loops so that walking distance exceeds straight-line distance by varying amounts.

Furniture stands against the walls. Each piece either touches a wall of its room or keeps
``FURNITURE_GAP`` from it, keeps ``FURNITURE_GAP`` from every other piece, stays out of the room's
central square and out of every door's clearance zone (``DOOR_CLEARANCE`` either side of the
doorway). Pieces that touch walls and keep such gaps cannot cut a rectangular room in two.

The mesh: an upward floor quad at z = 0 and a downward ceiling quad just above the wall tops, both
over the whole footprint, then one closed box (12 triangles, outward normals) per wall piece and
per piece of furniture. Coordinates are rounded to 1 mm so the mesh bytes are the same everywhere.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np

from .building_parts import EPS, Rect, box_mesh, mm, mm_mesh, quad, shared_wall
from .scene import Scene, mesh_digest

GENERATOR_VERSION = "1"

WALL_HEIGHT = 2.5
WALL_THICKNESS = 0.12
CEILING_HEIGHT = WALL_HEIGHT + 0.01  # just above the wall tops: no coincident faces
FOOTPRINT_RANGE = (8.0, 25.0)
# Room sides are drawn 1 cm inside the documented [2.5, 6] m so rounding never leaves it.
ROOM_SIDE_RANGE = (2.51, 5.99)
CORRIDOR_WIDTH_RANGE = (1.2, 1.8)
CORRIDOR_ALWAYS_FROM = 14.0  # long side (m) from which every apartment has a corridor
DOOR_WIDTH_RANGE = (0.8, 1.2)
DOOR_CORNER_MARGIN = 0.15
DOOR_CLEARANCE = 1.0
FURNITURE_GAP = 0.5
CENTRAL_FREE_SIDE = 0.6
PLACEMENT_ATTEMPTS = 12

# kind: (side along the wall, depth away from the wall, height), each a (min, max) range in m.
FURNITURE_TYPES = {
    "table": ((0.8, 1.6), (0.6, 0.9), (0.7, 0.8)),
    "bed": ((0.9, 1.6), (1.9, 2.05), (0.45, 0.6)),
    "sofa": ((1.6, 2.2), (0.8, 0.95), (0.75, 0.9)),
    "cabinet": ((0.6, 1.6), (0.4, 0.6), (0.4, 0.9)),
    "shelf": ((0.6, 1.2), (0.3, 0.45), (1.8, 2.2)),
    "wardrobe": ((0.9, 1.8), (0.55, 0.65), (1.8, 2.2)),
}
# The kinds a room of each purpose tries, in order, until it holds its number of pieces.
ROOM_FURNISHINGS = (
    ("bed", "wardrobe", "cabinet", "table", "shelf"),
    ("sofa", "shelf", "table", "cabinet", "sofa"),
    ("cabinet", "shelf", "table", "cabinet", "shelf"),
    ("table", "shelf", "cabinet", "shelf", "sofa"),
)
FURNITURE_PER_ROOM = (2, 5)


@dataclass(frozen=True)
class Door:
    """A doorway between spaces[a] and spaces[b]: a full-height gap through one wall.

    opening: the gap's footprint (door width along the wall, wall thickness across it).
    """

    a: int
    b: int
    opening: Rect

    @property
    def runs_along_x(self) -> bool:
        """The wall (and the doorway) runs along x; one passes through it along y."""
        return self.opening.x_size > self.opening.y_size

    @property
    def width(self) -> float:
        return max(self.opening.x_size, self.opening.y_size)

    @property
    def segment(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """End points of the doorway on the wall's centre line."""
        o = self.opening
        cx, cy = o.center
        if self.runs_along_x:
            return (o.x0, cy), (o.x1, cy)
        return (cx, o.y0), (cx, o.y1)

    @property
    def clearance(self) -> Rect:
        """The zone kept free of furniture: DOOR_CLEARANCE in front of and behind the doorway."""
        if self.runs_along_x:
            return self.opening.grown(0.0, DOOR_CLEARANCE)
        return self.opening.grown(DOOR_CLEARANCE, 0.0)


@dataclass(frozen=True)
class Furniture:
    kind: str
    footprint: Rect
    height: float
    room: int


@dataclass(frozen=True)
class Layout:
    """A procedural apartment in plan: everything the mesh is built from.

    size: (x, y) extent of the footprint [0, size_x] x [0, size_y], outer walls included.
    rooms, corridor: clear floor rectangles between wall faces.
    doors: index into ``spaces`` (rooms, then the corridor when there is one).
    walls: footprints of the wall boxes (doorways already cut out), each WALL_HEIGHT high.
    """

    seed: int
    size: tuple[float, float]
    wall_thickness: float
    wall_height: float
    rooms: tuple[Rect, ...]
    corridor: Rect | None
    doors: tuple[Door, ...]
    walls: tuple[Rect, ...]
    furniture: tuple[Furniture, ...]

    @property
    def spaces(self) -> tuple[Rect, ...]:
        return self.rooms + ((self.corridor,) if self.corridor is not None else ())

    @property
    def footprint(self) -> Rect:
        return Rect(0.0, 0.0, self.size[0], self.size[1])


# ---------------------------------------------------------------------------------------------
# Layout


def procedural_layout(seed: int) -> Layout:
    """The plan of apartment ``seed`` (deterministic)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    t = WALL_THICKNESS
    long_side, short_side = sorted(
        (mm(rng.uniform(*FOOTPRINT_RANGE)) for _ in range(2)), reverse=True
    )
    with_corridor = long_side >= CORRIDOR_ALWAYS_FROM or rng.random() < 0.5
    bands, corridor_band = _bands(rng, short_side, with_corridor)

    rooms: list[Rect] = []
    rooms_by_band: list[list[Rect]] = []
    corridor = None
    for index, (y0, y1) in enumerate(bands):
        if index == corridor_band:
            corridor = Rect(t, y0, mm(long_side - t), y1)
            rooms_by_band.append([corridor])
            continue
        band_rooms = [Rect(x0, y0, x1, y1) for x0, x1 in _cut(rng, long_side, ROOM_SIDE_RANGE)]
        rooms.extend(band_rooms)
        rooms_by_band.append(band_rooms)
    spaces = rooms + ([corridor] if corridor is not None else [])

    doors = _doors(rng, spaces, corridor_index=len(rooms) if corridor is not None else None)
    walls = _walls(long_side, short_side, bands, rooms_by_band, doors)
    furniture = _furniture(rng, rooms, doors)
    layout = Layout(
        seed=int(seed),
        size=(long_side, short_side),
        wall_thickness=t,
        wall_height=WALL_HEIGHT,
        rooms=tuple(rooms),
        corridor=corridor,
        doors=tuple(doors),
        walls=tuple(walls),
        furniture=tuple(furniture),
    )
    return _transposed(layout) if rng.random() < 0.5 else layout


def _split(
    rng: np.random.Generator, total: float, n: int, side_range: tuple[float, float]
) -> list[float]:
    """n lengths in side_range (rounded to mm) that sum to total."""
    lo, hi = side_range
    parts = np.full(n, total / n)
    for _ in range(100):
        trial = rng.uniform(lo, hi, n)
        trial *= total / trial.sum()
        if trial.min() >= lo and trial.max() <= hi:
            parts = trial
            break
    rounded = [mm(p) for p in parts[:-1]]
    return [*rounded, mm(total - sum(rounded))]


def _positions(lengths: Iterable[float], start: float) -> list[tuple[float, float]]:
    """(lo, hi) of consecutive clear spans of the given lengths, one wall apart."""
    spans: list[tuple[float, float]] = []
    lo = start
    for length in lengths:
        hi = mm(lo + length)
        spans.append((lo, hi))
        lo = mm(hi + WALL_THICKNESS)
    return spans


def _part_count(
    rng: np.random.Generator, free: float, side_range: tuple[float, float], at_least: int = 1
) -> int:
    """A random number of spans (each a clear length plus one wall) that can fill ``free`` m."""
    lo, hi = side_range
    t = WALL_THICKNESS
    fewest = max(at_least, math.ceil(free / (hi + t)))
    most = max(fewest, math.floor(free / (lo + t)))
    return int(rng.integers(fewest, most + 1))


def _cut(
    rng: np.random.Generator, length: float, side_range: tuple[float, float]
) -> list[tuple[float, float]]:
    """Cut a run of ``length`` m (outer walls at both ends) into clear spans in side_range."""
    t = WALL_THICKNESS
    free = length - t
    n = _part_count(rng, free, side_range)
    return _positions(_split(rng, mm(free - n * t), n, side_range), start=t)


def _bands(
    rng: np.random.Generator, length: float, with_corridor: bool
) -> tuple[list[tuple[float, float]], int | None]:
    """The (y0, y1) clear spans of the bands across the short side; the corridor's index or None."""
    if not with_corridor:
        return _cut(rng, length, ROOM_SIDE_RANGE), None
    t = WALL_THICKNESS
    corridor_width = mm(rng.uniform(*CORRIDOR_WIDTH_RANGE))
    free = length - t - (corridor_width + t)
    n = _part_count(rng, free, ROOM_SIDE_RANGE, at_least=2)
    depths = _split(rng, mm(free - n * t), n, ROOM_SIDE_RANGE)
    corridor_index = int(rng.integers(1, n))
    depths.insert(corridor_index, corridor_width)
    return _positions(depths, start=t), corridor_index


def _door_in(rng: np.random.Generator, a: int, b: int, wall: Rect) -> Door:
    """A doorway of random width at a random place along the shared wall, clear of its ends."""
    along_x = wall.x_size > wall.y_size
    lo, hi = (wall.x0, wall.x1) if along_x else (wall.y0, wall.y1)
    room_for_door = hi - lo - 2 * DOOR_CORNER_MARGIN
    width = math.floor(min(rng.uniform(*DOOR_WIDTH_RANGE), room_for_door) * 1000) / 1000
    start = mm(lo + DOOR_CORNER_MARGIN + rng.random() * max(room_for_door - width, 0.0))
    end = mm(start + width)
    opening = Rect(start, wall.y0, end, wall.y1) if along_x else Rect(wall.x0, start, wall.x1, end)
    return Door(a, b, opening)


def _doors(rng: np.random.Generator, spaces: list[Rect], corridor_index: int | None) -> list[Door]:
    """A random spanning tree of doorways over the spaces, plus a few loop-closing ones."""
    min_wall = DOOR_WIDTH_RANGE[0] + 2 * DOOR_CORNER_MARGIN + 0.002  # slack for mm rounding
    candidates = []
    for i in range(len(spaces)):
        for j in range(i + 1, len(spaces)):
            wall = shared_wall(spaces[i], spaces[j], WALL_THICKNESS)
            if wall is not None and max(wall.x_size, wall.y_size) >= min_wall:
                candidates.append((i, j, wall))
    # Kruskal over random weights; doors onto the corridor weigh less, as in real flats.
    weights = rng.random(len(candidates))
    weights[[corridor_index in (i, j) for i, j, _ in candidates]] *= 0.3
    parent = list(range(len(spaces)))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    tree: list[int] = []
    spare: list[int] = []
    for k in np.argsort(weights, kind="stable"):
        i, j, _ = candidates[k]
        if root(i) != root(j):
            parent[root(i)] = root(j)
            tree.append(int(k))
        else:
            spare.append(int(k))
    extra_count = min(len(spare), 1 + len(spaces) // 5)
    extra: np.ndarray | list[int] = (
        rng.choice(len(spare), size=extra_count, replace=False) if extra_count else []
    )
    chosen = sorted(tree + [spare[e] for e in extra])
    return [_door_in(rng, *candidates[k]) for k in chosen]


def _walls(
    size_x: float,
    size_y: float,
    bands: list[tuple[float, float]],
    rooms_by_band: Iterable[list[Rect]],
    doors: list[Door],
) -> list[Rect]:
    """Footprints of the wall boxes: outer walls, walls between bands, walls between rooms."""
    t = WALL_THICKNESS
    inner_x1, inner_y1 = mm(size_x - t), mm(size_y - t)
    runs = [
        Rect(0.0, 0.0, size_x, t),
        Rect(0.0, inner_y1, size_x, size_y),
        Rect(0.0, t, t, inner_y1),
        Rect(inner_x1, t, size_x, inner_y1),
    ]
    for (_, below_top), (above_bottom, _) in pairwise(bands):
        runs.append(Rect(t, below_top, inner_x1, above_bottom))
    for band_rooms in rooms_by_band:
        for left, right in pairwise(band_rooms):
            runs.append(Rect(left.x1, left.y0, right.x0, left.y1))
    return [piece for run in runs for piece in _cut_doorways(run, doors)]


def _cut_doorways(run: Rect, doors: list[Door]) -> list[Rect]:
    """The pieces of a straight wall that remain once the doorways inside it are cut out."""
    along_x = run.x_size > run.y_size
    gaps = sorted(
        (d.opening.x0, d.opening.x1) if along_x else (d.opening.y0, d.opening.y1)
        for d in doors
        if d.runs_along_x == along_x and _contains(run, d.opening)
    )
    lo, hi = (run.x0, run.x1) if along_x else (run.y0, run.y1)
    pieces: list[Rect] = []
    start = lo
    for gap_lo, gap_hi in [*gaps, (hi, hi)]:
        if gap_lo - start > EPS:
            pieces.append(
                Rect(start, run.y0, gap_lo, run.y1)
                if along_x
                else Rect(run.x0, start, run.x1, gap_lo)
            )
        start = gap_hi
    return pieces


def _contains(outer: Rect, inner: Rect) -> bool:
    return (
        outer.x0 - EPS <= inner.x0
        and inner.x1 <= outer.x1 + EPS
        and outer.y0 - EPS <= inner.y0
        and inner.y1 <= outer.y1 + EPS
    )


def _furniture(rng: np.random.Generator, rooms: list[Rect], doors: list[Door]) -> list[Furniture]:
    pieces: list[Furniture] = []
    for index, room in enumerate(rooms):
        keep_free = [d.clearance.grown(0.05, 0.05) for d in doors if index in (d.a, d.b)]
        cx, cy = room.center
        half = CENTRAL_FREE_SIDE / 2
        keep_free.append(Rect(cx - half, cy - half, cx + half, cy + half))
        wanted = int(rng.integers(FURNITURE_PER_ROOM[0], FURNITURE_PER_ROOM[1] + 1))
        kinds = ROOM_FURNISHINGS[int(rng.integers(len(ROOM_FURNISHINGS)))]
        placed: list[Rect] = []
        for kind in kinds:
            if len(placed) == wanted:
                break
            along, depth, height = (mm(rng.uniform(*r)) for r in FURNITURE_TYPES[kind])
            footprint = _place_against_wall(rng, room, along, depth, keep_free, placed)
            if footprint is not None:
                placed.append(footprint)
                pieces.append(Furniture(kind, footprint, height, index))
    return pieces


def _place_against_wall(
    rng: np.random.Generator,
    room: Rect,
    along: float,
    depth: float,
    keep_free: list[Rect],
    placed: list[Rect],
) -> Rect | None:
    """A footprint with its back to a random wall of the room that breaks no placement rule."""
    for _ in range(PLACEMENT_ATTEMPTS):
        side = int(rng.integers(4))  # 0: wall at y0, 1: at y1, 2: at x0, 3: at x1
        lo, hi = (room.x0, room.x1) if side < 2 else (room.y0, room.y1)
        if hi - lo < along:
            continue
        start = rng.uniform(lo, hi - along)
        # Snap to a corner rather than leave a gap too narrow to pass.
        if start - lo < FURNITURE_GAP:
            start = lo
        elif hi - (start + along) < FURNITURE_GAP:
            start = hi - along
        start = mm(start)
        end = mm(start + along)
        footprint = {
            0: Rect(start, room.y0, end, mm(room.y0 + depth)),
            1: Rect(start, mm(room.y1 - depth), end, room.y1),
            2: Rect(room.x0, start, mm(room.x0 + depth), end),
            3: Rect(mm(room.x1 - depth), start, room.x1, end),
        }[side]
        if (
            _gaps_to_walls_ok(footprint, room)
            and not any(footprint.overlaps(zone) for zone in keep_free)
            and all(footprint.distance(other) >= FURNITURE_GAP - EPS for other in placed)
        ):
            return footprint
    return None


def _gaps_to_walls_ok(footprint: Rect, room: Rect) -> bool:
    """Inside the room and, on every side, touching the wall or leaving FURNITURE_GAP to it."""
    gaps = (
        footprint.x0 - room.x0,
        room.x1 - footprint.x1,
        footprint.y0 - room.y0,
        room.y1 - footprint.y1,
    )
    return all(abs(g) < EPS or g >= FURNITURE_GAP - EPS for g in gaps)


def _transposed(layout: Layout) -> Layout:
    """The same apartment mirrored in the line x = y (its long side along y)."""
    return replace(
        layout,
        size=(layout.size[1], layout.size[0]),
        rooms=tuple(r.transposed() for r in layout.rooms),
        corridor=layout.corridor.transposed() if layout.corridor is not None else None,
        doors=tuple(replace(d, opening=d.opening.transposed()) for d in layout.doors),
        walls=tuple(w.transposed() for w in layout.walls),
        furniture=tuple(replace(f, footprint=f.footprint.transposed()) for f in layout.furniture),
    )


# ---------------------------------------------------------------------------------------------
# Mesh


def layout_mesh(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Vertices float64 [N, 3] (rounded to mm) and faces int32 [M, 3] of a layout.

    Order: floor quad, ceiling quad, wall boxes, furniture boxes (12 faces per box).
    """
    footprints = rects_to_array(list(layout.walls) + [f.footprint for f in layout.furniture])
    heights = np.array(
        [layout.wall_height] * len(layout.walls) + [f.height for f in layout.furniture]
    )
    zeros = np.zeros(len(heights))
    boxes_v, boxes_f = box_mesh(
        np.column_stack([footprints[:, 0], footprints[:, 1], zeros]),
        np.column_stack([footprints[:, 2], footprints[:, 3], heights]),
    )
    corners = layout.footprint.corners
    return mm_mesh(
        [
            quad(corners, 0.0, facing_up=True),
            quad(corners, CEILING_HEIGHT, facing_up=False),
            (boxes_v, boxes_f),
        ]
    )


def rects_to_array(rects: Iterable[Rect]) -> np.ndarray:
    """float64 [K, 4]: x0, y0, x1, y1 of each rectangle."""
    return np.array([[r.x0, r.y0, r.x1, r.y1] for r in rects], dtype=np.float64).reshape(-1, 4)


def procedural_scene(seed: int) -> Scene:
    """Apartment ``seed`` as a Scene (floor at z = 0)."""
    vertices, faces = layout_mesh(procedural_layout(seed))
    return Scene(
        vertices,
        faces,
        floor_height=0.0,
        scene_id=f"procedural-{seed}",
        source=f"procedural:{seed}",
        sha256=mesh_digest(vertices, faces),
        kind="procedural",
        source_files=(),
    )
