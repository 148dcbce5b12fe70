"""Seeds derived from one root seed, so that each item (an episode, a scene's episode) can be
rerun alone: item k of ``count`` gets the first 64-bit word of ``SeedSequence.spawn(count)[k]``
shifted right by one bit (a non-negative int64, what the episode files' ``seed`` column holds)."""

from __future__ import annotations

import numpy as np

__all__ = ["spawn_seeds"]


def spawn_seeds(root: int | np.random.SeedSequence, count: int) -> list[int]:
    """The ``count`` int64 seeds of the children of ``root`` (a seed, or a SeedSequence whose
    ``spawn`` is called: spawning again from the same sequence gives new children)."""
    sequence = root if isinstance(root, np.random.SeedSequence) else np.random.SeedSequence(root)
    return [
        int(child.generate_state(1, np.uint64)[0] >> np.uint64(1))
        for child in sequence.spawn(count)
    ]
