"""What a training run's ``config.json`` says about how a policy was trained, in one line.

``sos-bench train`` writes ``config.json`` into its run folder; the shipped weights keep theirs
next to them as ``NAME-config.json``. ``training_summary`` turns one into the line that results
files (``policy.training``) and leaderboards carry for a learned policy.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_LEARNING_RATE", "run_config_of", "training_summary"]

DEFAULT_LEARNING_RATE = 3e-4
"""PPO's learning rate unless ``sos-bench train --learning-rate`` says otherwise; a summary
names the rate only when it differs."""

TASK_TEXT = {"inspection": "inspection reward", "pointnav": "point-goal reward"}


def run_config_of(weights: str | Path) -> dict | None:
    """The run config beside a weights file: ``NAME-config.json`` for ``NAME.pt``, or the
    run folder's ``config.json`` for ``policy.pt``; None when there is none or it is unreadable."""
    weights = Path(weights)
    for candidate in (
        weights.with_name(f"{weights.stem}-config.json"),
        weights.parent / "config.json",
    ):
        if candidate.is_file():
            try:
                data = json.loads(candidate.read_text())
            except (OSError, ValueError):
                return None
            return data if isinstance(data, dict) else None
    return None


def _episodes_text(config: dict[str, Any]) -> str:
    if "dataset" in config:
        return f"{config['dataset']} {config.get('split', 'train')} (sampled on the fly)"
    name = str(config.get("episodes", "?"))
    made = config.get("episodes_generated_with")
    return f"{name} ({made})" if made else name


def training_summary(config: dict[str, Any], steps: int | None) -> str:
    """One line: algorithm, task reward, training mode, steps (``steps``: those of the weights,
    else the config's), episodes, seed, and the warm start, ceiling randomisation, memory and
    action-noise cap if any."""
    algorithm = str(config.get("algorithm", "ppo")).upper()
    parts = [algorithm]
    task = config.get("task")
    if algorithm == "DAGGER":  # no reward: imitation (sos_bench.learn.dagger)
        parts.append("imitation of the navigation oracle")
    elif task:
        parts.append(TASK_TEXT.get(str(task), str(task)))
    if config.get("mode"):
        parts.append(f"mode {config['mode']}")
    n = steps if steps else config.get("steps")
    if n:
        parts.append(f"{int(n):,} steps")
    parts.append(f"episodes {_episodes_text(config)}")
    if "seed" in config:
        parts.append(f"seed {config['seed']}")
    init = config.get("init")
    if isinstance(init, dict) and init.get("file"):
        origin = f" ({init['from']})" if init.get("from") else ""
        parts.append(f"warm start from {init['file']}{origin}")
    rate = config.get("learning_rate")
    if rate is not None and rate != DEFAULT_LEARNING_RATE:
        parts.append(f"learning rate {rate:g}")
    if config.get("ceilings"):
        parts.append("randomised ceilings")
    if config.get("memory_cells"):
        cells = int(config["memory_cells"])
        parts.append(f"egocentric memory {cells} x {cells}")
    if config.get("collision_penalty"):
        parts.append(f"collision penalty {float(config['collision_penalty']):g} per step")
    if config.get("max_action_std"):
        parts.append(f"action std capped at {float(config['max_action_std']):g}")
    return "; ".join(parts)
