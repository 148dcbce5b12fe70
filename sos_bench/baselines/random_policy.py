"""Random: uniform actions over the action box (the paper's "Random" row)."""

import numpy as np


class RandomPolicy:
    name = "Random"

    def __init__(self):
        self._rng = np.random.default_rng(0)

    def reset(self, *, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def act(self, obs) -> np.ndarray:
        return np.array(
            [self._rng.uniform(0, 1), self._rng.uniform(0, 1), self._rng.uniform(-1, 1)]
        )
