"""The policy plugin API: what a policy must do, and how `--policy` names are loaded.

A policy is any class with

    reset(self, *, seed: int) -> None      # called before every episode
    act(self, obs: dict) -> array of 3      # called every step; see sos_bench.sim for `obs`

and, optionally,

    depth_resolution = (H, W)              # class attribute: the depth image it wants (128 x 128)
    privileged = True                      # class attribute: it needs the map and ground truth;
                                           # then obs["privileged"] is a PrivilegedInfo and its
                                           # results are marked privileged and listed apart
    name = "My method"                     # class attribute: the name shown in leaderboards
    batch_size = 32                        # with act_batch: the most episodes per call
    training = "PPO, 2M steps, ..."        # one line: how it was trained (results and
                                           # leaderboards carry it)
    reads_depth = False                    # class attribute: it never reads obs["depth"]; the
                                           # harness then renders nothing and its observations
                                           # have no "depth" key (the rows are the same: a
                                           # render draws no noise any other part reads)

and, for a policy that acts for many episodes in one call (a network: one forward pass),

    reset(self, *, seed: int, slot: int = 0) -> None
    act_batch(self, obs_list, slots) -> array [N, 3]

`evaluate` then runs up to ``batch_size`` episodes of a scene in lockstep and calls
``act_batch`` once per step for all of them: ``obs_list[i]`` belongs to the episode in slot
``slots[i]`` (an int in [0, batch_size)), started by ``reset(seed=..., slot=slots[i])``; a
slot is reused once its episode is over. Keep per-episode state (memory, random streams) per
slot, and make each row's action independent of the other rows (so results do not depend on
what else is in the batch). Every call runs under the harness's guard
(``sos_bench.policy_sandbox``: a time limit, one-line errors, private copies for a privileged
policy).

The built-in policies that read only ``obs["privileged"]`` and their own state (the oracles,
``random``: ``DEPTHLESS_BUILTINS``) run without depth images too; their classes do not say
so themselves, since a built-in's source file is part of its results files' ``sha256``.

`--policy` takes `module.path:ClassName`, `path/to/file.py:ClassName`, or a built-in alias
(`random`, `obstacle-avoider`, `oracle-inspection`, `oracle-navigation`, the tour oracles
`oracle-tour` and `oracle-greedy`, and the
trained `sos`, `ddppo`, and `sos-v1`, `sos-v2`, `ddppo-v1` to `ddppo-v4` (earlier ones,
kept for old results), which need the `learn` extra). `--policy-arg key=value`
(repeatable) is passed to the constructor; values are parsed as JSON when they parse
(`n=3`, `gain=0.5`, `flag=true`), otherwise kept as strings.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import importlib.util
import inspect
import json
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .errors import PolicyError, did_you_mean

ALIASES = {
    "random": "sos_bench.baselines.random_policy:RandomPolicy",
    "obstacle-avoider": "sos_bench.baselines.obstacle_avoider:ObstacleAvoider",
    "oracle-navigation": "sos_bench.baselines.oracles:NavigationOracle",
    "oracle-inspection": "sos_bench.baselines.oracles:InspectionOracle",
    "oracle-tour": "sos_bench.baselines.oracles:TourOracle",
    "oracle-greedy": "sos_bench.baselines.oracles:GreedyOracle",
    "sos": "sos_bench.baselines.learned:SosPolicy",
    "sos-v1": "sos_bench.baselines.learned:SosV1Policy",
    "sos-v2": "sos_bench.baselines.learned:SosV2Policy",
    "ddppo": "sos_bench.baselines.learned:DDPPOPolicy",
    "ddppo-v1": "sos_bench.baselines.learned:DDPPOV1Policy",
    "ddppo-v2": "sos_bench.baselines.learned:DDPPOV2Policy",
    "ddppo-v3": "sos_bench.baselines.learned:DDPPOV3Policy",
    "ddppo-v4": "sos_bench.baselines.learned:DDPPOV4Policy",
}
"""Built-in policies, written against this public API only (the ``sos_bench.baselines``
subpackage; imported as modules, so they work the same from a clone and an installed wheel)."""

LEARNED_ALIASES = tuple(
    alias for alias, target in ALIASES.items() if target.startswith("sos_bench.baselines.learned:")
)
"""The built-in aliases of trained networks (shipped weights; they need the `learn` extra)."""

DEFAULT_DEPTH_RESOLUTION = (128, 128)

DEPTHLESS_BUILTINS = frozenset(
    ALIASES[alias]
    for alias in (
        "random",
        "oracle-navigation",
        "oracle-inspection",
        "oracle-tour",
        "oracle-greedy",
    )
)
"""The built-in classes (``module:Class``, as ``ALIASES`` names them) that never read
``obs["depth"]``: ``reads_depth`` False unless the instance says otherwise."""


@runtime_checkable
class Policy(Protocol):
    def reset(self, *, seed: int) -> None: ...

    def act(self, obs: dict) -> Any: ...


@dataclass(frozen=True)
class PrivilegedInfo:
    """What a privileged policy gets in obs["privileged"] each step: the current pose
    (float64 [3]: x, y, yaw), the Episode record (ground truth included) and the Grid. All
    three are the policy's own copies: writing to them never reaches the simulator."""

    pose: np.ndarray
    episode: Any
    grid: Any


@dataclass(frozen=True)
class LoadedPolicy:
    policy: Any
    id: str
    """The --policy string as given."""
    args: dict
    name: str
    privileged: bool
    depth_resolution: tuple[int, int]
    batch_size: int = 1
    """Episodes per ``act_batch`` call; 1 for a policy without act_batch (act per episode)."""
    training: str | None = None
    """How the policy was trained (its optional ``training`` attribute: one line, e.g. a learned
    policy's steps and recipe); results files and leaderboards carry it."""
    reads_depth: bool = True
    """Whether its observations hold ``depth`` (its ``reads_depth`` attribute; False for
    ``DEPTHLESS_BUILTINS``): without, the harness renders nothing."""

    @functools.cached_property
    def sha256(self) -> str | None:
        """Digest of the policy's source file and, where it has one (``weights_path``), of its
        weights file: results of other code or weights never mix (resume key, results file).
        Computed when first asked (the driver), not in every worker that loads the policy."""
        return policy_digest(self.policy)

    def describe(self) -> dict:
        described = {"id": self.id, "args": self.args, "name": self.name, "sha256": self.sha256}
        if self.training is not None:
            described["training"] = self.training
        return described


def policy_digest(policy: object) -> str | None:
    """sha256 over the source file of the policy's class and its ``weights_path`` file, if any."""
    import hashlib

    digest = hashlib.sha256()
    candidates: list[str | None] = []
    with contextlib.suppress(TypeError):  # a built-in class has no source file
        candidates.append(inspect.getsourcefile(type(policy)))
    weights = getattr(policy, "weights_path", None)
    if weights is not None:
        candidates.append(str(weights))
    files = [f for f in candidates if f and Path(f).is_file()]
    if not files:
        return None
    for f in files:
        digest.update(Path(f).read_bytes())
    return digest.hexdigest()


def parse_policy_args(pairs: Iterable[str] | None) -> dict[str, Any]:
    """['k=v', ...] -> {k: json-or-str}; raises PolicyError on an item without '='."""
    out = {}
    for item in pairs or ():
        if "=" not in item:
            raise PolicyError(f"--policy-arg {item!r} is not key=value")
        key, value = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


def resolve_class(spec: str) -> type:
    """The class named by `module:Class`, `file.py:Class` or an alias."""
    target = ALIASES.get(spec, spec)
    if ":" not in target:
        raise PolicyError(
            f"--policy {spec!r}: expected module.path:ClassName, "
            f"path/to/file.py:ClassName or one of {', '.join(ALIASES)}."
            + did_you_mean(spec, ALIASES)
        )
    where, cls_name = target.rsplit(":", 1)
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_absolute():
            path = path.resolve()
        if not path.exists():
            raise PolicyError(f"--policy {spec!r}: file {path} not found")
        mod_name = f"sos_bench_plugin_{abs(hash(str(path)))}"
        try:
            module_spec = importlib.util.spec_from_file_location(mod_name, path)
            if module_spec is None or module_spec.loader is None:
                raise ImportError(f"{path} is not a Python module")
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[mod_name] = module
            module_spec.loader.exec_module(module)
        except (Exception, SystemExit) as err:
            sys.modules.pop(mod_name, None)
            raise PolicyError(
                f"--policy {spec!r}: importing {path} failed: {type(err).__name__}: {err}"
            ) from None
    else:
        try:
            module = importlib.import_module(where)
        except (Exception, SystemExit) as err:
            raise PolicyError(
                f"--policy {spec!r}: cannot import module {where!r}: {type(err).__name__}: {err}"
            ) from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        names = [n for n, v in vars(module).items() if inspect.isclass(v)]
        raise PolicyError(
            f"--policy {spec!r}: {where} has no class {cls_name!r}." + did_you_mean(cls_name, names)
        )
    return cls


def load_policy(spec: str, args: dict | None = None) -> LoadedPolicy:
    """Instantiate the policy named by `spec` with keyword `args`, checking the protocol."""
    args = dict(args or {})
    cls = resolve_class(spec)
    for method in ("reset", "act"):
        if not callable(getattr(cls, method, None)):
            raise PolicyError(
                f"--policy {spec!r}: {cls.__name__} has no {method}() method; a "
                "policy needs reset(self, *, seed) and act(self, obs)"
            )
    try:
        policy = cls(**args)
    except TypeError as err:
        raise PolicyError(
            f"--policy {spec!r}: {cls.__name__}({', '.join(args)}) failed: {err}"
        ) from None
    except (Exception, SystemExit) as err:
        raise PolicyError(
            f"--policy {spec!r}: constructing {cls.__name__} failed: {type(err).__name__}: {err}"
        ) from None
    res = getattr(policy, "depth_resolution", DEFAULT_DEPTH_RESOLUTION)
    try:
        h, w = (int(v) for v in res)
        if h < 1 or w < 1:
            raise ValueError
    except (TypeError, ValueError):
        raise PolicyError(
            f"--policy {spec!r}: depth_resolution must be (H, W) with positive "
            f"integers, got {res!r}"
        ) from None
    return LoadedPolicy(
        policy=policy,
        id=spec,
        args=args,
        name=str(getattr(policy, "name", cls.__name__)),
        privileged=bool(getattr(policy, "privileged", False)),
        depth_resolution=(h, w),
        batch_size=_batch_size(spec, policy),
        training=_training(spec, policy),
        reads_depth=_reads_depth(spec, policy),
    )


def _reads_depth(spec: str, policy: object) -> bool:
    default = f"{type(policy).__module__}:{type(policy).__qualname__}" not in DEPTHLESS_BUILTINS
    reads = getattr(policy, "reads_depth", default)
    if not isinstance(reads, (bool, np.bool_)):
        raise PolicyError(f"--policy {spec!r}: reads_depth must be True or False, got {reads!r}")
    return bool(reads)


def _training(spec: str, policy: object) -> str | None:
    training = getattr(policy, "training", None)
    if training is None:
        return None
    if not isinstance(training, str) or "\n" in training:
        raise PolicyError(f"--policy {spec!r}: its training must be one line of text")
    return training


DEFAULT_BATCH_SIZE = 32


def _batch_size(spec: str, policy) -> int:
    """1 for a policy without act_batch; else its batch_size, after checking the protocol."""
    if not callable(getattr(policy, "act_batch", None)):
        return 1
    try:
        takes_slot = "slot" in inspect.signature(policy.reset).parameters
    except (TypeError, ValueError):
        takes_slot = False
    if not takes_slot:
        raise PolicyError(
            f"--policy {spec!r}: {type(policy).__name__} has act_batch() but its "
            "reset() takes no slot; a batched policy needs reset(self, *, seed, "
            "slot=0) and act_batch(self, obs_list, slots)"
        )
    size = getattr(policy, "batch_size", DEFAULT_BATCH_SIZE)
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise PolicyError(f"--policy {spec!r}: batch_size must be a positive integer, got {size!r}")
    return size
