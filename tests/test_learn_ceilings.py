"""Ceiling randomisation in training (sos_bench.learn.ceilings) and warm starts (--init)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from stable_baselines3.common.vec_env import DummyVecEnv

from sos_bench.cli import main
from sos_bench.context import SceneContext
from sos_bench.datasets import load_recipe
from sos_bench.learn.ceilings import (
    CeilingRandomisation,
    ceiling_variant_contexts,
    tiled_ceiling,
    without_ceiling,
)
from sos_bench.learn.envs import SosEnv
from sos_bench.learn.vecenv import SosVecEnv
from sos_bench.raycast import RayCaster
from sos_bench.visibility import observable

TEST_SPLIT = str(load_recipe("sos-procedural-v1").split("test").committed_path)
UP = np.array([[0.0, 0.0, 1.0]])


def _up_hit(scene, x, y):
    t, _ = RayCaster.from_scene(scene).first_hit(np.array([[x, y, 1.25]]), UP)
    return float(t[0])


@pytest.fixture(scope="module")
def room():
    return SceneContext.load("procedural:3")


def test_without_ceiling_removes_only_the_top_quad(room):
    scene = room.scene
    bare = without_ceiling(scene)
    assert len(scene.faces) - len(bare.faces) == 2  # the procedural ceiling is one quad
    (r, c) = np.argwhere(room.grid.free)[0]
    ((x, y),) = room.grid.cell_centers([r], [c])
    assert _up_hit(scene, x, y) == pytest.approx(2.51 - 1.25, abs=1e-4)
    assert np.isinf(_up_hit(bare, x, y))
    assert without_ceiling(bare) is bare  # no ceiling left to remove


def test_a_tiled_ceiling_has_its_holes_where_keep_is_false(room):
    bare = without_ceiling(room.scene)
    (x0, y0) = bare.bounds[0, :2]
    (x1, y1) = bare.bounds[1, :2]
    tile = 1.0
    shape = (len(np.arange(y0, y1, tile)), len(np.arange(x0, x1, tile)))
    keep = np.ones(shape, bool)
    keep[1, 2] = False
    ceiling = tiled_ceiling(bare, 3.0, tile, keep)
    assert _up_hit(ceiling, x0 + 2.5, y0 + 1.5) == np.inf  # in the hole (row 1, col 2)
    assert _up_hit(ceiling, x0 + 1.5, y0 + 1.5) == pytest.approx(3.0 - 1.25, abs=1e-4)
    with pytest.raises(ValueError, match="keep must be"):
        tiled_ceiling(bare, 3.0, tile, keep[:1])


def test_variants_are_seeded_and_change_only_what_the_camera_sees(room):
    rnd = CeilingRandomisation(variants=8)
    a, b = rnd.scenes(room.scene), rnd.scenes(room.scene)
    assert [s.sha256 for s in a] == [s.sha256 for s in b]
    assert len({s.sha256 for s in a}) >= 5  # none, heights and holes give different scenes
    assert [s.sha256 for s in CeilingRandomisation(variants=8, seed=1).scenes(room.scene)] != [
        s.sha256 for s in a
    ]
    contexts = ceiling_variant_contexts(room, rnd)
    assert contexts[0] is room and all(c.grid is room.grid for c in contexts)
    # targets (0.5-1.5 m) and camera (1.25 m) lie below every variant's ceiling (>= 2.2 m):
    # lines of sight are the same in each; the frames differ in their upper part only
    rng = np.random.default_rng(0)
    free = np.argwhere(room.grid.free)
    cells = free[rng.choice(len(free), 40)]
    xy = room.grid.cell_centers(cells[:, 0], cells[:, 1])
    poses = np.column_stack([xy, rng.uniform(-np.pi, np.pi, len(xy))])
    targets = np.column_stack([xy[::-1], rng.uniform(0.5, 1.5, len(xy))])
    seen = [observable(c.caster, poses, targets, c.grid.floor_height, c.spec) for c in contexts]
    assert all(np.array_equal(seen[0], s) for s in seen[1:])
    frames = [c.camera(32, 32).render(poses) for c in contexts]
    lower = slice(17, 32)  # below the horizon
    assert all(np.array_equal(frames[0][:, lower], f[:, lower]) for f in frames[1:])
    assert any(not np.array_equal(frames[0], f) for f in frames[1:])


def test_an_env_with_randomised_ceilings_draws_variants_and_batches_bit_for_bit():
    rnd = CeilingRandomisation(variants=4)

    def make():
        return SosEnv(TEST_SPLIT, depth_resolution=(24, 32), max_steps=10, ceilings=rnd)

    env = make()
    shown = set()
    for seed in range(12):
        env.reset(seed=seed)
        shown.add(env.current_sim.context.scene.sha256)
    assert len(shown) > 4  # several scenes, each in several ceiling variants

    n = 4
    dummy, batched = DummyVecEnv([make] * n), SosVecEnv([make] * n)
    for venv in (dummy, batched):
        venv.seed(3)
    od, ob = dummy.reset(), batched.reset()
    assert all(np.array_equal(od[k], ob[k]) for k in od)
    rng = np.random.default_rng(1)
    for _ in range(25):
        actions = rng.uniform([0, 0, -1], [1, 1, 1], size=(n, 3)).astype(np.float32)
        (od, rd, dd, _), (ob, rb, db, _) = dummy.step(actions), batched.step(actions)
        assert all(od[k].tobytes() == ob[k].tobytes() for k in od)
        assert rd.tobytes() == rb.tobytes() and dd.tobytes() == db.tobytes()


def test_train_warm_starts_from_a_policy_file_and_records_it(tmp_path):
    from sos_bench.baselines.learned import WEIGHTS_DIR
    from sos_bench.learn.network import PolicyNetwork

    weights = WEIGHTS_DIR / "sos-v2.pt"  # a network without memory
    # one env: a rollout (SB3's n_steps = 256) per run, the first checkpoint at 256 steps and
    # the resumed run's at 512
    out = tmp_path / "run"
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "8",
            "--envs",
            "1",
            "--out",
            str(out),
            "--episodes",
            TEST_SPLIT,
            "--init",
            str(weights),
            "--checkpoint-every",
            "1000000",
        ],
    )
    assert r.exit_code == 0, r.output
    config = json.loads((out / "config.json").read_text())
    assert config["init"]["file"] == "sos-v2.pt" and len(config["init"]["sha256"]) == 64
    assert config["ceilings"]["variants"] == CeilingRandomisation().variants
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "512",
            "--envs",
            "1",
            "--out",
            str(out),
            "--episodes",
            TEST_SPLIT,
            "--resume",
            "--checkpoint-every",
            "1000000",
            "--learning-rate",
            "1e-4",
        ],
    )
    assert r.exit_code == 0, r.output
    resumed = json.loads((out / "config.json").read_text())
    assert resumed["init"] == config["init"]  # kept
    # the resumed part ran at the rate given now, not at the checkpoint's 3e-4
    assert config["learning_rate"] == 3e-4 and resumed["learning_rate"] == 1e-4
    from stable_baselines3 import PPO

    first, second = sorted((out / "checkpoints").glob("step_*.zip"))
    for path, rate in ((first, 3e-4), (second, 1e-4)):
        model = PPO.load(path, device="cpu")
        assert model.learning_rate == rate and model.lr_schedule(0.5) == rate
    # the warm start itself: a fresh PPO model given the file's weights acts as the file does
    import torch

    from sos_bench.learn.train import policy_network, ppo_policy_kwargs, warm_start

    venv = DummyVecEnv([lambda: SosEnv(TEST_SPLIT, depth_resolution=(64, 64))])
    model = PPO(
        "MultiInputPolicy",
        venv,
        n_steps=16,
        batch_size=16,
        seed=0,
        device="cpu",
        policy_kwargs=ppo_policy_kwargs(),
    )
    fresh = policy_network(model).state_dict()
    warm_start(model, weights)
    start, copied = PolicyNetwork.load(weights).state_dict(), policy_network(model).state_dict()
    assert all(torch.equal(start[k], copied[k]) for k in start)
    assert not all(torch.equal(start[k], fresh[k]) for k in start)

    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "8",
            "--envs",
            "1",
            "--out",
            str(tmp_path / "bad"),
            "--episodes",
            TEST_SPLIT,
            "--init",
            str(TEST_SPLIT),
        ],
    )
    assert r.exit_code != 0 and "test.parquet" in r.output and "Traceback" not in r.output


def test_train_takes_the_evaluation_conditions_and_records_them(tmp_path):
    out = tmp_path / "run"
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "8",
            "--envs",
            "1",
            "--out",
            str(out),
            "--episodes",
            TEST_SPLIT,
            "--depth-noise",
            "stereo",
            "--actuation-noise",
            "locobot",
            "--ceilings",
            "scene",
            "--checkpoint-every",
            "1000000",
        ],
    )
    assert r.exit_code == 0, r.output
    config = json.loads((out / "config.json").read_text())
    assert config["conditions"] == {
        "visibility": "geometric",
        "depth_noise": "stereo",
        "actuation_noise": "locobot",
    }
    assert config["ceilings"] is None
    r = CliRunner().invoke(
        main,
        [
            "train",
            "--task",
            "inspection",
            "--steps",
            "8",
            "--out",
            str(tmp_path / "x"),
            "--episodes",
            TEST_SPLIT,
            "--depth-noise",
            "lidar",
        ],
    )
    assert r.exit_code == 2 and "lidar" in r.output
