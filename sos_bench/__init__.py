"""sos-bench: the reference benchmark for perceptive inspection (paper: "Sight Over Site")."""

import sys as _sys

__version__ = "0.1.0"

if "gymnasium" in _sys.modules:  # gym.make("sos_bench:sos/Inspection-v1") imports this package
    from .learn.registration import register_envs as _register_envs

    _register_envs()
