"""Learning: the Gymnasium environments (envs), the training rewards (rewards), PPO training
(train) and the paper's policy network (network), behind the ``learn`` extra.

Importing this package imports none of torch, gymnasium or stable-baselines3; its modules do.
Commands and policies that need them call ``require_learn_extra`` first, which turns a missing
package into a one-line error with the install command.
"""

from __future__ import annotations

import importlib

from ..errors import SosBenchError

LEARN_INSTALL_HINT = (
    'pip install -e ".[learn]" (in a clone; for an installed wheel: pip install "torch==2.13.0" '
    "gymnasium stable-baselines3 tensorboard)"
)
"""sos-bench is not on a package index, so the hint names what a clone and a wheel need."""
TRAINING_MODULES = ("torch", "gymnasium", "stable_baselines3", "tensorboard")
"""What `sos-bench train` imports (SB3 writes its TensorBoard logs with tensorboard); a learned
policy needs torch alone."""


def require_learn_extra(purpose: str, modules: tuple[str, ...] = TRAINING_MODULES) -> None:
    """Raise a one-line SosBenchError naming ``purpose`` when one of ``modules`` cannot be
    imported (the learn extra is not installed)."""
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as err:
            raise SosBenchError(
                f"{purpose} needs the learn extra ({err}); install it with: {LEARN_INSTALL_HINT}"
            ) from None
