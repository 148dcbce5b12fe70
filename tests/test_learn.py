"""The learn extra: the policy network file (save, load, refusals, legacy exports) and that
nothing outside sos_bench.learn needs torch, gymnasium or stable-baselines3."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.datasets import load_recipe
from sos_bench.errors import WeightsFileError
from sos_bench.learn.network import (
    FORMAT_VERSION,
    LEGACY_PREFIXES,
    PolicyNetwork,
    convert_legacy_export,
)
from sos_bench.policies import LEARNED_ALIASES

REPO = Path(__file__).resolve().parents[1]
TEST_SPLIT = load_recipe("sos-procedural-v1").split("test").committed_path
ARGUMENTS = {
    "depth_resolution": [40, 48],
    "max_depth": 7.5,
    "cnn_out": 64,
    "vector_out": 8,
    "angle_out": 4,
    "actions_out": 16,
    "net_arch": [32, 16, 8],
}


def _network() -> PolicyNetwork:
    torch.manual_seed(3)
    network = PolicyNetwork(**ARGUMENTS)
    with torch.no_grad():
        network.log_std.copy_(torch.tensor([-0.5, 0.1, 0.3]))
    network.num_timesteps = 4096
    return network


def _inputs(batch: int = 5):
    g = torch.Generator().manual_seed(7)
    h, w = ARGUMENTS["depth_resolution"]
    return (
        torch.rand(batch, h, w, generator=g) * 7.5,
        torch.randn(batch, 2, generator=g, dtype=torch.float64),
        torch.rand(batch, 1, generator=g, dtype=torch.float64),
        torch.rand(batch, 3, 3, generator=g, dtype=torch.float64),
    )


def test_save_and_load_round_trip(tmp_path):
    network = _network().eval()
    network.save(tmp_path / "net.pt")
    loaded = PolicyNetwork.load(tmp_path / "net.pt")
    assert loaded.arguments == ARGUMENTS
    assert loaded.depth_resolution == (40, 48) and loaded.num_timesteps == 4096
    assert not loaded.training
    assert [len(m.weight) for m in loaded.policy_mlp if isinstance(m, torch.nn.Linear)] == [
        32,
        16,
        8,
    ]
    with torch.no_grad():
        assert torch.equal(loaded(*_inputs()), network(*_inputs()))
    assert torch.equal(loaded.log_std, network.log_std)
    payload = torch.load(tmp_path / "net.pt", weights_only=True)
    assert payload["format_version"] == FORMAT_VERSION
    assert set(payload["versions"]) == {"sos_bench", "torch"}
    # the same network saves to the same bytes (reproducible shipped files)
    for folder, net in (("a", network), ("b", loaded)):
        (tmp_path / folder).mkdir()
        net.save(tmp_path / folder / "net.pt")
    assert (tmp_path / "a/net.pt").read_bytes() == (tmp_path / "b/net.pt").read_bytes()


def test_loading_leaves_torchs_random_stream_alone(tmp_path):
    _network().save(tmp_path / "net.pt")
    torch.manual_seed(11)
    expected = torch.rand(4)
    torch.manual_seed(11)
    PolicyNetwork.load(tmp_path / "net.pt")
    assert torch.equal(torch.rand(4), expected)


def test_another_format_version_is_refused(tmp_path):
    _network().save(tmp_path / "net.pt")
    payload = torch.load(tmp_path / "net.pt", weights_only=True)
    payload["format_version"] = FORMAT_VERSION + 1
    payload["versions"]["sos_bench"] = "9.0.0"
    torch.save(payload, tmp_path / "future.pt")
    with pytest.raises(
        WeightsFileError,
        match=r"future.pt: network file format version 2 "
        r"\(written by sos-bench 9.0.0\); this sos-bench "
        r"\(.*\) reads version 1",
    ):
        PolicyNetwork.load(tmp_path / "future.pt")


def test_files_that_are_not_network_files_are_refused(tmp_path):
    with pytest.raises(WeightsFileError, match="not found"):
        PolicyNetwork.load(tmp_path / "missing.pt")
    (tmp_path / "text.pt").write_text("not torch")
    with pytest.raises(WeightsFileError, match="not a torch weights file"):
        PolicyNetwork.load(tmp_path / "text.pt")
    torch.save({"a": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(WeightsFileError, match="not a sos-bench policy network file"):
        PolicyNetwork.load(tmp_path / "other.pt")
    _network().save(tmp_path / "net.pt")
    payload = torch.load(tmp_path / "net.pt", weights_only=True)
    payload["arguments"]["net_arc"] = payload["arguments"].pop("net_arch")
    torch.save(payload, tmp_path / "typo.pt")
    with pytest.raises(WeightsFileError, match="network arguments must be"):
        PolicyNetwork.load(tmp_path / "typo.pt")
    payload["arguments"]["net_arch"] = [32, 16]
    del payload["arguments"]["net_arc"]
    torch.save(payload, tmp_path / "mismatch.pt")
    with pytest.raises(WeightsFileError, match="do not fit"):
        PolicyNetwork.load(tmp_path / "mismatch.pt")


def _legacy_export(network: PolicyNetwork, path: Path, *, log_std: bool = True) -> None:
    """A policy.pt as sos-bench wrote it before the network file format (SB3's names)."""
    state = {}
    for own, theirs in LEGACY_PREFIXES.items():
        state.update(
            {
                theirs + k[len(own) :]: v
                for k, v in network.state_dict().items()
                if k.startswith(own)
            }
        )
    if log_std:
        state["log_std"] = network.log_std.detach().clone()
    widths = {
        k: ARGUMENTS[k] for k in ("cnn_out", "vector_out", "angle_out", "actions_out", "net_arch")
    }
    torch.save(
        {
            "state_dict": state,
            "network": widths,
            "depth_resolution": ARGUMENTS["depth_resolution"],
            "max_depth": ARGUMENTS["max_depth"],
            "num_timesteps": 4096,
        },
        path,
    )


def test_legacy_exports_are_refused_and_convert(tmp_path):
    network = _network().eval()
    _legacy_export(network, tmp_path / "old.pt")
    with pytest.raises(WeightsFileError, match="convert_legacy_export"):
        PolicyNetwork.load(tmp_path / "old.pt")
    convert_legacy_export(tmp_path / "old.pt", tmp_path / "new.pt")
    loaded = PolicyNetwork.load(tmp_path / "new.pt")
    assert loaded.arguments == ARGUMENTS and loaded.num_timesteps == 4096
    with torch.no_grad():
        assert torch.equal(loaded(*_inputs()), network(*_inputs()))
    with pytest.raises(WeightsFileError, match="already a network file"):
        convert_legacy_export(tmp_path / "new.pt", tmp_path / "newer.pt")
    _legacy_export(network, tmp_path / "older.pt", log_std=False)
    with pytest.raises(WeightsFileError, match="no log_std"):
        convert_legacy_export(tmp_path / "older.pt", tmp_path / "x.pt")


@pytest.mark.parametrize("name", LEARNED_ALIASES)
def test_the_shipped_weights_are_network_files(name):
    network = PolicyNetwork.load(REPO / "sos_bench" / "baselines" / "weights" / f"{name}.pt")
    assert network.depth_resolution == (64, 64) and network.arguments["net_arch"] == [64, 64]
    # the steps of the run that made them (docs/training.md). sos-v2: warm-started from the v1
    # run; sos: 600k steps with memory, 32 envs, warm-started from a fine-tune of sos-v2;
    # ddppo-v2: 500k steps of its second part, warm-started from the first (600k, from sos);
    # ddppo-v3: 1.6M steps with memory, warm-started from ddppo-v2; ddppo-v4: 800k steps with
    # the memory's bump channel and a collision penalty, warm-started from ddppo-v3; ddppo: 400k
    # more at a third of the learning rate, warm-started from ddppo-v4
    assert (
        network.num_timesteps
        == {
            "sos": 600_000,
            "sos-v2": 800_000,
            "sos-v1": 1_750_008,
            "ddppo": 400_000,
            "ddppo-v4": 800_000,
            "ddppo-v3": 1_600_000,
            "ddppo-v2": 500_000,
            "ddppo-v1": 1_500_000,
        }[name]
    )
    assert network.memory_cells == (24 if name in ("sos", "ddppo", "ddppo-v4", "ddppo-v3") else 0)
    if network.memory_cells:
        assert network.memory_channels == (2 if name == "ddppo-v3" else 3)


def test_importing_sos_bench_does_not_import_the_learn_extra():
    code = (
        "import sys, sos_bench, sos_bench.cli, sos_bench.cli.learn, sos_bench.learn, "
        "sos_bench.evaluate, sos_bench.policies; "
        "sos_bench.policies.resolve_class('sos'); "
        "print(sorted(m for m in ('torch', 'gymnasium', 'stable_baselines3') "
        "if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    )
    assert out.stdout.strip() == "[]"


def test_a_missing_learn_extra_is_a_one_line_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` now raises ImportError
    from sos_bench.learn import LEARN_INSTALL_HINT

    hint = f"install it with: {LEARN_INSTALL_HINT}"
    assert 'pip install -e ".[learn]"' in hint and "torch==2.13.0" in hint
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "10",
            "--out",
            str(tmp_path / "run"),
            "--episodes",
            str(TEST_SPLIT),
        ],
    )
    assert r.exit_code == 2, r.output
    assert "sos-bench train needs the learn extra" in r.output and hint in r.output
    assert "Traceback" not in r.output and not (tmp_path / "run").exists()
    r = CliRunner().invoke(
        main,
        [
            "evaluate",
            "--policy",
            "sos",
            "--episodes",
            str(TEST_SPLIT),
            "--mode",
            "ncns",
            "--max-episodes-per-scene",
            "1",
            "--quiet",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "r.json"),
        ],
    )
    assert r.exit_code == 2, r.output
    assert "a learned policy needs the learn extra" in r.output and hint in r.output
    assert "Traceback" not in r.output and len(r.output.strip().splitlines()) == 1


def test_forward_each_gives_each_row_the_bits_of_a_batch_of_one():
    import torch

    from sos_bench.learn.network import PolicyNetwork

    torch.manual_seed(3)
    net = PolicyNetwork((64, 64), 10.0).eval()
    n = 33
    depth, vec = torch.rand(n, 64, 64) * 10, torch.randn(n, 2) * 3
    ang, prev = torch.rand(n, 1) * 6 - 3, torch.rand(n, 3, 3)
    with torch.no_grad():
        alone = torch.cat(
            [
                net(depth[i : i + 1], vec[i : i + 1], ang[i : i + 1], prev[i : i + 1])
                for i in range(n)
            ]
        )
        for size in (1, 2, 7, 33):
            assert torch.equal(
                net.forward_each(depth[:size], vec[:size], ang[:size], prev[:size]), alone[:size]
            )
        # the plain batched forward does round rows differently (why forward_each exists)
        assert torch.allclose(net(depth, vec, ang, prev), alone, atol=1e-5)
