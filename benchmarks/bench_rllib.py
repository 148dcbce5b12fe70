"""PPO on RLlib against PPO on stable-baselines3: learning curves and throughput (issue 30).

Both engines train the same network (sos_bench.learn.network) on the same episodes with the
same seeds and PPO settings (`sos-bench train --engine sb3|rllib`, sos_bench/learn/
rllib_engine.py), one run after the other, interleaved by seed. The table gives, at every
fifth of --steps, each engine's success rate and episode reward (the learning curve's window of
the last 200 episodes) as the mean over the seeds and their range [min, max], and the env steps
per second of training; the last line says whether the two engines end alike: their ranges
over the seeds overlap, or their means differ by no more than the wider range.

    nice -n 5 python -m benchmarks.bench_rllib --steps 100000 --seeds 0 1 2 --depth-size 36 \
        --out runs/engines
    python -m benchmarks.bench_rllib --steps 8192 --seeds 0 --env-runners 1 2 --out /tmp/t

Needs the rllib extra (pip install -e ".[rllib]"). The episodes: a slice of sos-procedural-v1's
train split (a test split is never trained on), the first --scenes of its scenes at
--episodes-per-scene each with the split's seed derivation (scene i's episodes from child i of
the split's seed, as the whole split's), generated once into --out/train-slice-SxE.parquet
(S scenes, E episodes each) and reused when there; the same file for both engines and every
seed. Runs already in --out are read, not trained again, when their learning curve reaches
--steps: a longer run is read at --steps (its first --steps steps are those of a run of
--steps: the learning rate and clip range are constant), and so is a run stopped (SIGTERM: a
policy.pt at its last step) past --steps; a folder that falls short is refused in one line.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import numpy as np

from sos_bench.datasets import load_recipe
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.learn.config import TrainConfig

from .common import print_table

MILESTONES = 5
EMA = 0.01
"""The coefficient of RLlib's timers (MetricsLogger.log_time's default)."""


DATASET = "sos-procedural-v1"


def train_slice(out: Path, scenes: int, per_scene: int) -> Path:
    """The episodes both engines train on: the first ``scenes`` scenes of the dataset's train
    split, ``per_scene`` episodes each, seeded as the split seeds them (scene_jobs spawns child
    i of the split's seed for scene i, whatever the number of scenes); generated once."""
    path = out / f"train-slice-{scenes}x{per_scene}.parquet"
    if path.is_file():
        return path
    split = load_recipe(DATASET).split("train")
    if not 1 <= scenes <= len(split.scenes):
        raise SystemExit(f"--scenes must be 1..{len(split.scenes)}, got {scenes}")
    jobs = scene_jobs(
        list(split.scenes[:scenes]),
        per_scene,
        split.seed,
        "train",
        SamplingParameters(),
        sources=list(split.sources[:scenes]) if split.sources else None,
    )
    out.mkdir(parents=True, exist_ok=True)
    generate_episode_set(
        jobs,
        path,
        workers=1,
        progress=False,
        generator_info={"dataset": DATASET, "split": "train", "seed": split.seed},
    )
    return path


def run(
    out: Path,
    engine: str,
    seed: int,
    steps: int,
    env_runners: int,
    envs: int,
    depth: int,
    episodes: Path,
) -> Path:
    """Train one run (unless its folder holds one that reached ``steps``); returns its folder."""
    folder = out / (f"sb3-seed{seed}" if engine == "sb3" else f"rllib-x{env_runners}-seed{seed}")
    if folder.is_dir() and any(folder.iterdir()):
        n = reached(folder)
        if (folder / "policy.pt").is_file() and n >= steps:
            return folder
        # training again would append to its learning curve
        raise SystemExit(
            f"{folder}: a run that reached {n:,} steps, fewer than --steps {steps:,} (stopped, "
            f"or still training): give --steps {n:,} or fewer, or remove the folder"
        )
    config = TrainConfig(
        "inspection",
        steps,
        envs=envs,
        seed=seed,
        depth_resolution=(depth, depth),
        episodes=str(episodes),
        checkpoint_every=10**9,
    )
    t0 = time.time()
    if engine == "sb3":
        from sos_bench.learn.train import train_ppo

        train_ppo(config, folder)
    else:
        from sos_bench.learn.rllib_engine import train_rllib

        train_rllib(config, folder, env_runners=env_runners)
    (folder / "wall_s.txt").write_text(f"{time.time() - t0:.1f} {steps}\n")
    return folder


def curve(folder: Path) -> list[dict[str, float]]:
    path = folder / "learning_curve.csv"
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def reached(folder: Path) -> int:
    """The steps of the learning curve's last row (0: none)."""
    rows = curve(folder)
    return int(rows[-1]["timesteps"]) if rows else 0


def wall(folder: Path) -> str:
    """The run's wall seconds and the steps it trained in them (of a run that finished; else
    "stopped"); wall_s.txt: "SECONDS STEPS" (files of one number: config.json's steps)."""
    path = folder / "wall_s.txt"
    if not path.is_file():
        return "stopped"
    parts = path.read_text().split()
    if len(parts) > 1:
        steps = int(parts[1])
    else:
        steps = int(json.loads((folder / "config.json").read_text())["steps"])
    return f"{float(parts[0]):.0f} s/{steps:,}"


def sampling_rate(folder: Path) -> float:
    """Env steps per second of RLlib's sampling: each iteration's steps over its seconds of
    sampling (out/logs/learner.jsonl holds RLlib's timer, an EMA of coefficient 0.01 started
    at the first value, so x_t = (e_t - 0.99 e_(t-1)) / 0.01), the median over the
    iterations after the first (the envs start)."""
    rows = [json.loads(line) for line in (folder / "logs" / "learner.jsonl").open()]
    ema = [r.get("sample_s") for r in rows]
    if len(rows) < 2 or None in ema:
        return float("nan")
    steps = np.diff([r["timesteps"] for r in rows])
    seconds = [(ema[t] - (1 - EMA) * ema[t - 1]) / EMA for t in range(1, len(ema))]
    return float(np.median([n / x for n, x in zip(steps, seconds, strict=True)]))


def short_iterations(folder: Path, steps: int) -> tuple[int, int]:
    """(iterations that sampled fewer than envs x n_steps env steps, iterations) up to
    ``steps``, from out/logs/learner.jsonl: an env runner that does not answer within RLlib's
    sample_timeout_s leaves its share out of the iteration's batch."""
    config = json.loads((folder / "config.json").read_text())
    full = int(config["envs"]) * int(config["n_steps"])
    rows = [json.loads(line) for line in (folder / "logs" / "learner.jsonl").open()]
    counts = np.diff([0] + [r["timesteps"] for r in rows if r["timesteps"] <= steps + full])
    return int((counts < full).sum()), len(counts)


def at(rows: list[dict[str, float]], step: float, key: str, slack: int) -> float:
    """The curve's value at the last row at or before ``step`` + ``slack`` (nan before the
    first row); slack: half an iteration (envs x n_steps / 2), as each RLlib iteration counts
    up to envs - 1 steps more than envs x n_steps (a reset after an episode takes a step of
    the vector env, uncounted), which add up over the iterations (8,201 after 4 of 2,048)."""
    before = [r[key] for r in rows if r["timesteps"] <= step + slack]
    return before[-1] if before else float("nan")


def spread(values: list[float]) -> str:
    v = np.array(values, dtype=float)
    if len(v) == 1:
        return f"{v[0]:.3f}"
    return f"{v.mean():.3f} [{v.min():.3f}, {v.max():.3f}]"


def alike(a: list[float], b: list[float]) -> bool:
    """The two engines' values over the seeds overlap, or their means differ by no more than
    the wider of their ranges."""
    overlap = min(max(a), max(b)) >= max(min(a), min(b))
    width = max(max(a) - min(a), max(b) - min(b))
    return overlap or abs(float(np.mean(a)) - float(np.mean(b))) <= width


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--depth-size", type=int, default=64)
    parser.add_argument("--env-runners", type=int, nargs="+", default=[2])
    parser.add_argument("--engines", nargs="+", default=["sb3", "rllib"])
    parser.add_argument("--scenes", type=int, default=14)
    parser.add_argument("--episodes-per-scene", type=int, default=30)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    # Ray starts its workers (the env runners) 15 steps nicer than the raylet (its
    # worker_niceness): under `nice -n 5` on a loaded machine they ran at 19 and sampled at a
    # few env steps/s while SB3's envs, in the benchmark's own process, ran at 5
    os.environ.setdefault("RAY_worker_niceness", "0")
    episodes = train_slice(args.out, args.scenes, args.episodes_per_scene)
    kinds = [("sb3", 0)] if "sb3" in args.engines else []
    if "rllib" in args.engines:
        kinds += [("rllib", n) for n in args.env_runners]
    folders: dict[tuple[str, int], list[Path]] = {kind: [] for kind in kinds}
    for seed in args.seeds:
        for engine, runners in kinds:
            folders[(engine, runners)].append(
                run(
                    args.out,
                    engine,
                    seed,
                    args.steps,
                    runners,
                    args.envs,
                    args.depth_size,
                    episodes,
                )
            )
    name = {kind: kind[0] if kind[0] == "sb3" else f"rllib x{kind[1]}" for kind in kinds}
    curves = {kind: [curve(f) for f in fs] for kind, fs in folders.items()}
    slack = args.envs * TrainConfig.__dataclass_fields__["n_steps"].default // 2
    table = []
    for i in range(1, MILESTONES + 1):
        step = args.steps * i / MILESTONES
        row = [f"{step:,.0f}"]
        for kind in kinds:
            row.append(spread([at(c, step, "success_rate", slack) for c in curves[kind]]))
            row.append(spread([at(c, step, "episode_reward_mean", slack) for c in curves[kind]]))
        table.append(row)
    header = ["steps"]
    for kind in kinds:
        header += [f"{name[kind]} SR", f"{name[kind]} reward"]
    print_table(
        f"Learning curves: SR and episode reward, mean [min, max] over seeds {args.seeds}",
        header,
        table,
    )
    for kind in kinds:
        if kind[0] == "rllib":
            sampling = [sampling_rate(f) for f in folders[kind]]
            print(
                f"{name[kind]}: {np.mean(sampling):.0f} env steps/s while sampling "
                f"({np.mean(sampling) / max(kind[1], 1):.0f} per env runner; RLlib's sampling "
                "timer, the update excluded)"
            )
            short = [short_iterations(f, args.steps) for f in folders[kind]]
            print(
                f"{name[kind]}: iterations on a short batch (an env runner past RLlib's "
                "sample_timeout_s), per seed: " + ", ".join(f"{a} of {b}" for a, b in short)
            )
        rates = []
        for c in curves[kind]:
            rows = [r for r in c if r["timesteps"] <= args.steps + args.envs]
            rates.append(np.median([r["steps_per_s"] for r in rows[1:] or rows]))
        print(
            f"{name[kind]}: {np.mean(rates):.0f} env steps/s while training (median of the "
            f"curve's rows up to {args.steps:,}); wall per run (s/steps): "
            + ", ".join(wall(f) for f in folders[kind])
        )
    if ("sb3", 0) in curves:
        for kind in kinds[1:]:
            for key in ("success_rate", "episode_reward_mean"):
                a = [at(c, args.steps, key, slack) for c in curves[("sb3", 0)]]
                b = [at(c, args.steps, key, slack) for c in curves[kind]]
                verdict = "alike" if alike(a, b) else "NOT alike"
                print(f"{key} at {args.steps:,} steps, sb3 vs {name[kind]}: {verdict}")


if __name__ == "__main__":
    main()
