"""The paper's policy network (Fig. 5) in torch, and the file it saves itself to.

``ObservationEncoder``: a three-layer CNN on the depth image (divided by max_depth) and a
128-unit layer; single linear layers on the target vector (/5 m), the target angle (/pi) and the
past three actions; concatenated. Training (sos_bench.learn.train) wraps it as stable-baselines3's
features extractor. ``PolicyNetwork``: the encoder, the policy MLP (tanh) and the linear head that
gives the mean of the Gaussian over the 3 action values, plus the Gaussian's log standard
deviations: what a trained policy needs to act, with torch alone.

File format (``FORMAT_VERSION`` 1), a torch file that loads with ``torch.load(weights_only=True)``:

    {"format": "sos-bench policy network", "format_version": 1,
     "arguments": the constructor arguments (JSON types), "num_timesteps": training steps,
     "versions": {"sos_bench": ..., "torch": ...},
     "state_dict": the network's own parameter names -> tensors}

Files exported before this format (``policy.pt`` of older runs: stable-baselines3's parameter
names) convert with ``convert_legacy_export``.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch import nn

from .. import __version__
from ..errors import WeightsFileError
from ..memory import FIRST_MEMORY_CHANNELS, MEMORY_CHANNELS

FORMAT = "sos-bench policy network"
FORMAT_VERSION = 1
ACTION_SIZE = 3
PREVIOUS_ACTIONS = 3
CNN_OUT = 128
VECTOR_OUT = 32
ANGLE_OUT = 16
ACTIONS_OUT = 32
NET_ARCH = (64, 64)
"""Hidden layers of the policy MLP (and, in training, of the value MLP)."""
MEMORY_OUT = 64
MEMORY_ARGUMENTS = ("memory_cells", "memory_out", "memory_channels")
"""Constructor arguments that a network without memory does not save (files from before the
memory branch load unchanged)."""


class ObservationEncoder(nn.Module):
    """depth [B, H, W] (m), target_vector [B, 2], target_angle [B, 1], prev_actions [B, 3, 3]
    -> features [B, out_dim]. (Its parameter names are in stable-baselines3 checkpoints.)"""

    def __init__(
        self,
        depth_resolution: Sequence[int],
        max_depth: float,
        *,
        cnn_out: int = CNN_OUT,
        vector_out: int = VECTOR_OUT,
        angle_out: int = ANGLE_OUT,
        actions_out: int = ACTIONS_OUT,
        memory_cells: int = 0,
        memory_out: int = MEMORY_OUT,
        # 2, not MEMORY_CHANNELS: stable-baselines3 checkpoints from before the bump channel
        # pickle a features extractor that builds this encoder without naming the channels
        memory_channels: int = FIRST_MEMORY_CHANNELS,
    ) -> None:
        super().__init__()
        h, w = depth_resolution
        self.max_depth = float(max_depth)
        self.cnn = nn.Sequential(
            nn.Conv2d(1, 32, 8, stride=4),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, 1, h, w)).shape[1]
        self.cnn_head = nn.Sequential(nn.Linear(n, cnn_out), nn.ReLU())
        self.vector = nn.Sequential(nn.Linear(2, vector_out), nn.ReLU())
        self.angle = nn.Sequential(nn.Linear(1, angle_out), nn.ReLU())
        self.actions = nn.Sequential(
            nn.Linear(PREVIOUS_ACTIONS * ACTION_SIZE, actions_out), nn.ReLU()
        )
        self.out_dim = cnn_out + vector_out + angle_out + actions_out
        self.memory_cells = int(memory_cells)
        self.memory_channels = int(memory_channels)
        self.memory: nn.Sequential | None = None
        if self.memory_cells:
            self.memory = nn.Sequential(
                nn.Linear(self.memory_channels * self.memory_cells**2, memory_out), nn.ReLU()
            )
            self.out_dim += memory_out

    def forward(
        self,
        depth: torch.Tensor,
        target_vector: torch.Tensor,
        target_angle: torch.Tensor,
        prev_actions: torch.Tensor,
        memory: torch.Tensor | None = None,
    ) -> torch.Tensor:
        d = (depth.float() / self.max_depth).unsqueeze(1)
        parts = [
            self.cnn_head(self.cnn(d)),
            self.vector(target_vector.float() / 5.0),
            self.angle(target_angle.float() / np.pi),
            self.actions(prev_actions.float().reshape(len(depth), PREVIOUS_ACTIONS * ACTION_SIZE)),
        ]
        if self.memory is not None:
            if memory is None:
                raise ValueError("this network has a memory branch: pass the memory")
            parts.append(self.memory(memory.float().reshape(len(depth), -1)))
        return torch.cat(parts, dim=1)


class PolicyNetwork(nn.Module):
    """The trained policy: observations -> the mean of the action Gaussian (``forward``), and
    ``log_std``, its log standard deviations. ``save(path)`` / ``PolicyNetwork.load(path)``."""

    def __init__(
        self,
        depth_resolution: Sequence[int],
        max_depth: float,
        *,
        cnn_out: int = CNN_OUT,
        vector_out: int = VECTOR_OUT,
        angle_out: int = ANGLE_OUT,
        actions_out: int = ACTIONS_OUT,
        net_arch: Sequence[int] = NET_ARCH,
        memory_cells: int = 0,
        memory_out: int = MEMORY_OUT,
        memory_channels: int = MEMORY_CHANNELS,
    ) -> None:
        super().__init__()
        h, w = (int(v) for v in depth_resolution)
        # the constructor arguments as saved (sequences as lists)
        self.arguments: dict[str, Any] = {
            "depth_resolution": [h, w],
            "max_depth": float(max_depth),
            "cnn_out": int(cnn_out),
            "vector_out": int(vector_out),
            "angle_out": int(angle_out),
            "actions_out": int(actions_out),
            "net_arch": [int(width) for width in net_arch],
        }
        if memory_cells:
            self.arguments.update(
                memory_cells=int(memory_cells),
                memory_out=int(memory_out),
                memory_channels=int(memory_channels),
            )
        self.encoder = ObservationEncoder(
            (h, w),
            max_depth,
            cnn_out=cnn_out,
            vector_out=vector_out,
            angle_out=angle_out,
            actions_out=actions_out,
            memory_cells=memory_cells,
            memory_out=memory_out,
            memory_channels=memory_channels,
        )
        layers: list[nn.Module] = []
        size = self.encoder.out_dim
        for width in self.arguments["net_arch"]:
            layers += [nn.Linear(size, width), nn.Tanh()]
            size = width
        self.policy_mlp = nn.Sequential(*layers)
        self.action_mean = nn.Linear(size, ACTION_SIZE)
        self.log_std = nn.Parameter(torch.zeros(ACTION_SIZE))
        self.num_timesteps = 0  # environment steps of training behind the weights (saved)

    @property
    def depth_resolution(self) -> tuple[int, int]:
        h, w = self.arguments["depth_resolution"]
        return h, w

    @property
    def memory_cells(self) -> int:
        """N of the memory input [C, N, N] (sos_bench.memory); 0: a network without memory."""
        return self.encoder.memory_cells

    @property
    def memory_channels(self) -> int:
        """C of the memory input [C, N, N] (sos_bench.memory.MEMORY_CHANNELS; 2: the first
        layout, without bumps)."""
        return self.encoder.memory_channels

    def forward(
        self,
        depth: torch.Tensor,
        target_vector: torch.Tensor,
        target_angle: torch.Tensor,
        prev_actions: torch.Tensor,
        memory: torch.Tensor | None = None,
    ) -> torch.Tensor:
        return self.action_mean(
            self.policy_mlp(self.encoder(depth, target_vector, target_angle, prev_actions, memory))
        )

    def forward_each(
        self,
        depth: torch.Tensor,
        target_vector: torch.Tensor,
        target_angle: torch.Tensor,
        prev_actions: torch.Tensor,
        memory: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``forward`` with each row the same bits as in a batch of one, whatever else is in
        the batch (batched evaluation gives the per-episode results). The first two
        convolutions run batched: their kernels round a row alike whatever the batch. The third
        convolution and the linear layers round differently by batch size, so they run a row
        at a time, through the same kernels as a batch of one."""
        enc = self.encoder
        # addmm(bias, x, weight.t()) is what linear runs for a 2-D input: the same kernel,
        # without linear's dispatch, which costs more than these small products
        addmm, relu = torch.addmm, torch.relu
        x = enc.cnn[:4]((depth.float() / enc.max_depth).unsqueeze(1))
        # nn.Sequential's items are typed as Module: name the layer types they hold
        conv3 = cast(nn.Conv2d, enc.cnn[4])
        head, lv, la, lp = (
            cast(nn.Linear, seq[0]) for seq in (enc.cnn_head, enc.vector, enc.angle, enc.actions)
        )
        hb, hw, vb, vw = head.bias, head.weight.t(), lv.bias, lv.weight.t()
        ab, aw, pb, pw = la.bias, la.weight.t(), lp.bias, lp.weight.t()
        hidden = [(m.bias, m.weight.t()) for m in self.policy_mlp if isinstance(m, nn.Linear)]
        mb, mw = self.action_mean.bias, self.action_mean.weight.t()
        vec, ang = target_vector.float() / 5.0, target_angle.float() / np.pi
        prev = prev_actions.float().reshape(len(depth), PREVIOUS_ACTIONS * ACTION_SIZE)
        remembered = None
        if enc.memory is not None:
            if memory is None:
                raise ValueError("this network has a memory branch: pass the memory")
            lm = cast(nn.Linear, enc.memory[0])
            mb_, mw_ = lm.bias, lm.weight.t()
            remembered = memory.float().reshape(len(depth), -1)
        rows = []
        for i in range(len(x)):
            image = relu(torch.conv2d(x[i : i + 1], conv3.weight, conv3.bias, conv3.stride))
            parts = [
                relu(addmm(hb, image.flatten(1), hw)),
                relu(addmm(vb, vec[i : i + 1], vw)),
                relu(addmm(ab, ang[i : i + 1], aw)),
                relu(addmm(pb, prev[i : i + 1], pw)),
            ]
            if remembered is not None:
                parts.append(relu(addmm(mb_, remembered[i : i + 1], mw_)))
            h = torch.cat(parts, dim=1)
            for bias, weight in hidden:
                h = torch.tanh(addmm(bias, h, weight))
            rows.append(addmm(mb, h, mw))
        return torch.cat(rows)

    def save(self, path: str | Path) -> None:
        """Write the network file (format above); atomic (a temporary file, then a rename)."""
        payload = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "arguments": self.arguments,
            "num_timesteps": int(self.num_timesteps),
            "versions": {"sos_bench": __version__, "torch": str(torch.__version__)},
            "state_dict": {k: v.detach().cpu() for k, v in self.state_dict().items()},
        }
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        torch.save(payload, tmp)
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> PolicyNetwork:
        """The network saved at ``path``, in eval mode; WeightsFileError for a file that is
        missing, not a network file, or of another format version."""
        path = Path(path)
        payload = read_payload(path)
        if payload.get("format") != FORMAT:
            if {"state_dict", "network", "depth_resolution"} <= set(payload):
                raise WeightsFileError(
                    f"{path}: a policy export from before the network file format; convert it "
                    f"with sos_bench.learn.network.convert_legacy_export(old, new)"
                )
            raise WeightsFileError(f"{path}: not a sos-bench policy network file")
        version = payload.get("format_version")
        if version != FORMAT_VERSION:
            written = payload.get("versions", {}).get("sos_bench", "an unknown version")
            raise WeightsFileError(
                f"{path}: network file format version {version!r} (written by sos-bench "
                f"{written}); this sos-bench ({__version__}) reads version {FORMAT_VERSION}"
            )
        arguments = payload.get("arguments")
        expected = set(inspect.signature(cls).parameters)
        if not isinstance(arguments, dict) or not (
            expected - set(MEMORY_ARGUMENTS) <= set(arguments) <= expected
        ):
            raise WeightsFileError(
                f"{path}: the network arguments must be "
                f"{', '.join(sorted(expected - set(MEMORY_ARGUMENTS)))} (and, for a network with "
                f"memory, {', '.join(MEMORY_ARGUMENTS)}); got {arguments!r}"
            )
        if arguments.get("memory_cells") and "memory_channels" not in arguments:
            arguments = {**arguments, "memory_channels": FIRST_MEMORY_CHANNELS}
        network = build_without_rng(cls, arguments)
        try:
            network.load_state_dict(payload["state_dict"])
        except (KeyError, RuntimeError) as err:
            raise WeightsFileError(
                f"{path}: the weights do not fit the network "
                f"{arguments}: {str(err).splitlines()[0]}"
            ) from None
        network.num_timesteps = int(payload.get("num_timesteps", 0))
        return network.eval()


def build_without_rng(cls: type[PolicyNetwork], arguments: dict) -> PolicyNetwork:
    """``cls(**arguments)`` without drawing from torch's global random generator (its initial
    weights are overwritten anyway; during training, the generator's stream stays the same)."""
    with torch.random.fork_rng(devices=[]):
        return cls(**arguments)


def read_payload(path: Path) -> dict:
    """The dict a (network or legacy export) file holds, loaded without running pickled code."""
    if not path.is_file():
        raise WeightsFileError(
            f"{path}: weights file not found; train one with "
            "`sos-bench train ... --out RUN` (it writes RUN/policy.pt)"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a corrupt or foreign file: torch raises many kinds
        raise WeightsFileError(
            f"{path}: not a torch weights file ({type(err).__name__}: "
            f"{str(err).splitlines()[0] if str(err) else ''})"
        ) from None
    if not isinstance(payload, dict):
        raise WeightsFileError(f"{path}: not a sos-bench policy network file")
    return payload


LEGACY_PREFIXES = {
    "encoder.": "features_extractor.features.",
    "policy_mlp.": "mlp_extractor.policy_net.",
    "action_mean.": "action_net.",
}
"""Our parameter names -> those of stable-baselines3's policy, which the exports before the
network file format held."""


def convert_legacy_export(source: str | Path, target: str | Path) -> PolicyNetwork:
    """Rewrite a ``policy.pt`` exported before the network file format (stable-baselines3's
    parameter names, keys state_dict, network, depth_resolution, max_depth, num_timesteps) as a
    network file at ``target`` (may equal ``source``); returns the network. The weights are
    copied unchanged, so the network acts exactly as the old loader did.

        python -c "from sos_bench.learn.network import convert_legacy_export as c; \\
                   c('old.pt', 'new.pt')"
    """
    source = Path(source)
    payload = read_payload(source)
    if payload.get("format") == FORMAT:
        raise WeightsFileError(
            f"{source}: already a network file (format version {payload.get('format_version')!r})"
        )
    try:
        state = payload["state_dict"]
        widths = payload["network"]
        arguments = {
            "depth_resolution": list(payload["depth_resolution"]),
            "max_depth": float(payload["max_depth"]),
            **{
                k: widths[k]
                for k in ("cnn_out", "vector_out", "angle_out", "actions_out", "net_arch")
            },
        }
    except (KeyError, TypeError) as err:
        raise WeightsFileError(f"{source}: not a policy export of sos-bench (no {err})") from None
    if "log_std" not in state:
        raise WeightsFileError(
            f"{source}: no log_std (exported by an early sos-bench); export "
            "the run's checkpoint again with sos_bench.learn.train."
            "export_policy"
        )
    ours = {"log_std": state["log_std"]}
    for own, theirs in LEGACY_PREFIXES.items():
        ours.update({own + k[len(theirs) :]: v for k, v in state.items() if k.startswith(theirs)})
    network = build_without_rng(PolicyNetwork, arguments)
    network.load_state_dict(ours)
    network.num_timesteps = int(payload.get("num_timesteps", 0))
    network.save(target)
    return network.eval()
