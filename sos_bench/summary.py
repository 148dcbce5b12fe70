"""Plain-data summaries of scenes and grids (what `sos-bench scenes info` prints)."""

from __future__ import annotations

from .grid import Grid
from .scenes.scene import Scene


def scene_summary(scene: Scene, grid: Grid) -> dict:
    (x0, y0, z0), (x1, y1, z1) = scene.bounds.tolist()
    areas = grid.island_areas()
    return {
        "scene_id": scene.scene_id,
        "source": scene.source,
        "kind": scene.kind,
        "sha256": scene.sha256,
        "extent_m": [round(x1 - x0, 3), round(y1 - y0, 3), round(z1 - z0, 3)],
        "bounds_min": [round(v, 4) for v in (x0, y0, z0)],
        "bounds_max": [round(v, 4) for v in (x1, y1, z1)],
        "floor_height": round(scene.floor_height, 4),
        "triangles": scene.triangle_count,
        "grid_shape": list(grid.shape),
        "grid_resolution": grid.resolution,
        "free_area_m2": round(float(grid.free.sum()) * grid.resolution**2, 3),
        "occupied_area_m2": round(float(grid.occupied.sum()) * grid.resolution**2, 3),
        "islands": grid.island_count,
        "island_areas_m2": [round(float(a), 3) for a in areas[:10]],
    }


def format_summary(summary: dict) -> str:
    s = summary
    lines = [
        f"scene        {s['scene_id']}  ({s['kind']}, {s['source']})",
        f"sha256       {s['sha256']}",
        f"extent       {s['extent_m'][0]:.2f} x {s['extent_m'][1]:.2f} x {s['extent_m'][2]:.2f} m"
        f"  (min {s['bounds_min']}, max {s['bounds_max']})",
        f"floor        z = {s['floor_height']:.3f} m",
        f"triangles    {s['triangles']:,}",
        f"grid         {s['grid_shape'][0]} x {s['grid_shape'][1]} cells "
        f"of {s['grid_resolution']} m",
        f"free area    {s['free_area_m2']:.2f} m^2 navigable (after erosion)",
        f"islands      {s['islands']}"
        + (
            f"  (largest: {', '.join(f'{a:.2f}' for a in s['island_areas_m2'][:5])} m^2)"
            if s["islands"]
            else ""
        ),
    ]
    return "\n".join(lines)
