"""What a policy ran into where a collision ended its episode (NC&NS), and whether it could
have seen it: docs/training.md, "Where `sos` still fails".

    python docs/collision_diagnosis.py RESULTS.json EPISODES.parquet

RESULTS.json: `sos-bench evaluate ... --mode ncns --trajectories --out RESULTS.json` on
EPISODES.parquet (its trajectories file lies beside it). For every collision it prints the
steps taken, the turns just before the last (forward) step, the height range of what lies
within 0.25 m of the contact point (horizontal rays at 0.05-1.5 m above the floor, along the
heading and 30, 60 and 90 degrees to either side, so that a wall grazed by the robot's side
counts; none: a corner between the rays), and whether the point 1 cm in front of that
obstacle's face at its top was observable from any earlier pose of the episode by the
benchmark's own visibility rule (`sos_bench.visibility.observable`: in the camera's view,
within sensor range, line of sight clear), that is, in a depth frame the policy received.
"""

from __future__ import annotations

import collections
import math
import sys

import numpy as np
import pandas as pd

from sos_bench.episodes.io import read_episodes_metadata
from sos_bench.episodes.resolve import load_episode_scene
from sos_bench.errors import SosBenchError
from sos_bench.raycast import RayCaster
from sos_bench.results import Results
from sos_bench.visibility import observable

HEIGHTS = np.arange(0.05, 1.55, 0.05)
SIDE_ANGLES = (0.0, -0.5, 0.5, -1.0, 1.0, -math.pi / 2, math.pi / 2)
NEAR = 0.25


def obstacle(caster: RayCaster, floor: float, pose: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(lowest, highest) height above the floor with something within NEAR of the contact,
    and a point 1 cm in front of the obstacle's face at its highest (NaNs if nothing)."""
    origins = np.column_stack(
        [np.full(len(HEIGHTS), pose[0]), np.full(len(HEIGHTS), pose[1]), floor + HEIGHTS]
    )
    directions = [
        np.array([math.cos(pose[2] + side), math.sin(pose[2] + side), 0.0]) for side in SIDE_ANGLES
    ]
    hits = np.array(
        [caster.first_hit(origins, np.tile(d, (len(HEIGHTS), 1)))[0] for d in directions]
    )  # [sides, heights]
    near = (hits < NEAR).any(axis=0)
    if not near.any():
        return math.nan, math.nan, np.full(3, math.nan)
    top = int(np.flatnonzero(near).max())
    side = int(np.argmin(hits[:, top]))
    face = origins[top] + (hits[side, top] - 0.01) * directions[side]
    return float(HEIGHTS[near].min()), float(HEIGHTS[top]), face


def main(results_path: str, episodes_path: str) -> None:
    results = Results.load(results_path)
    trajectories = results.trajectories()
    metadata = read_episodes_metadata(episodes_path)
    spec = metadata.spec
    scenes: dict = {}
    rows = []
    for result in results.rows:
        if result["mode"] != "ncns" or result["outcome"] != "collision":
            continue
        scene_id = result["scene_id"]
        if scene_id not in scenes:
            scene = load_episode_scene(metadata, scene_id, episodes_path=episodes_path)
            scenes[scene_id] = (scene.floor_height, RayCaster.from_scene(scene))
        floor, caster = scenes[scene_id]
        poses = trajectories[(result["episode_id"], "ncns")]
        contact = poses[-1]
        turns = 0
        for k in range(len(poses) - 2, 0, -1):
            if np.hypot(*(poses[k, :2] - poses[k - 1, :2])) > 1e-9:
                break
            turns += 1
        low, high, face = obstacle(caster, floor, contact)
        seen = None
        if not math.isnan(high):
            seen = bool(observable(caster, poses[:-1], face, floor, spec).any())
        rows.append(
            dict(
                episode=result["episode_id"],
                steps=len(poses) - 1,
                turns_before=turns,
                low=low,
                high=high,
                seen_before=seen,
            )
        )
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    print(f"{len(table)} collisions")
    print(
        "top below 0.6 m:",
        int((table.high < 0.6).sum()),
        "; no ray hit:",
        int(table.high.isna().sum()),
    )
    print("seen before:", dict(collections.Counter(table.seen_before)))
    print("first step:", int((table.steps == 1).sum()))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: python docs/collision_diagnosis.py RESULTS.json EPISODES.parquet")
    try:
        main(sys.argv[1], sys.argv[2])
    except SosBenchError as error:
        sys.exit(f"error: {error}")
