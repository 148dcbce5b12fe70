"""The derived-data cache: same grids and bytes as without it, corrupt entries rewritten, CLI."""

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sos_bench import grid as grid_mod
from sos_bench.cache import (
    CacheSettings,
    cache_info,
    cached_grid,
    clear_cache,
    default_cache_dir,
    grid_key,
    grid_path,
)
from sos_bench.cli import main
from sos_bench.episodes import file_sha256
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.grid import compute_grid
from sos_bench.scenes import load_scene
from sos_bench.spec import DEFAULT_SPEC, Spec


@pytest.fixture(autouse=True)
def cache_dir(tmp_path, monkeypatch):
    """Every test here has its own cache folder: never the user's ~/.cache."""
    root = tmp_path / "cache"
    monkeypatch.setenv("SOS_BENCH_CACHE", str(root))
    monkeypatch.delenv("SOS_BENCH_NO_CACHE", raising=False)
    return root


@pytest.fixture(scope="module")
def scene():
    return load_scene("procedural:3")


@pytest.fixture(scope="module")
def reference(scene):
    return compute_grid(scene, DEFAULT_SPEC)


def assert_same_grid(a, b):
    for name in ("free", "occupied", "floor", "islands"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name
    assert a.resolution == b.resolution and a.floor_height == b.floor_height
    assert a.origin.dtype == b.origin.dtype and np.array_equal(a.origin, b.origin)


def count_computes(monkeypatch):
    calls = []
    real = grid_mod.compute_grid

    def counting(*args, **kw):
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(grid_mod, "compute_grid", counting)
    return calls


def test_cached_grid_is_the_computed_grid_and_is_stored_once(
    scene, reference, cache_dir, monkeypatch
):
    calls = count_computes(monkeypatch)
    first = cached_grid(scene, DEFAULT_SPEC)
    second = cached_grid(scene, DEFAULT_SPEC)
    assert len(calls) == 1
    assert_same_grid(first, reference)
    assert_same_grid(second, reference)
    entry = grid_path(CacheSettings(), grid_key(scene, DEFAULT_SPEC))
    assert entry.is_file() and cache_dir in entry.parents
    assert [p for p in entry.parent.iterdir()] == [entry]  # no temp file left


def test_key_follows_scene_floor_and_spec(scene):
    key = grid_key(scene, DEFAULT_SPEC)
    assert key == grid_key(load_scene("procedural:3"), DEFAULT_SPEC) and len(key) == 64
    assert key != grid_key(load_scene("procedural:11"), DEFAULT_SPEC)
    assert key != grid_key(scene, Spec(agent_radius=0.2))
    from dataclasses import replace

    assert key != grid_key(replace(scene, floor_height=scene.floor_height + 0.01), DEFAULT_SPEC)


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty", "other_key", "edited"])
def test_a_corrupt_entry_is_ignored_and_rewritten(scene, reference, monkeypatch, damage):
    cached_grid(scene, DEFAULT_SPEC)
    entry = grid_path(CacheSettings(), grid_key(scene, DEFAULT_SPEC))
    good = entry.read_bytes()
    if damage == "garbage":
        entry.write_bytes(b"not an npz file")
    elif damage == "truncated":
        entry.write_bytes(good[: len(good) // 2])
    elif damage == "empty":
        entry.write_bytes(b"")
    elif damage == "edited":  # a readable entry of this key whose grid was changed
        import io

        with np.load(entry) as data:
            arrays = {k: data[k] for k in data.files}
        arrays["free"] = arrays["free"].copy()
        arrays["free"][arrays["free"].shape[0] // 2, :] = False  # a wall across the scene
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        entry.write_bytes(buf.getvalue())
    else:  # a valid entry of another scene under this key
        other = load_scene("procedural:11")
        cached_grid(other, DEFAULT_SPEC)
        entry.write_bytes(grid_path(CacheSettings(), grid_key(other, DEFAULT_SPEC)).read_bytes())
    calls = count_computes(monkeypatch)
    assert_same_grid(cached_grid(scene, DEFAULT_SPEC), reference)
    assert len(calls) == 1
    assert entry.read_bytes() == good  # rewritten
    assert_same_grid(cached_grid(scene, DEFAULT_SPEC), reference)
    assert len(calls) == 1


def test_disabled_cache_writes_nothing(scene, reference, cache_dir, monkeypatch):
    assert_same_grid(
        cached_grid(scene, DEFAULT_SPEC, settings=CacheSettings(enabled=False)), reference
    )
    monkeypatch.setenv("SOS_BENCH_NO_CACHE", "1")
    assert CacheSettings.from_env().enabled is False
    assert_same_grid(cached_grid(scene, DEFAULT_SPEC), reference)
    assert not cache_dir.exists()
    monkeypatch.setenv("SOS_BENCH_NO_CACHE", "0")
    assert CacheSettings.from_env().enabled is True
    assert CacheSettings.from_env(disable=True).enabled is False


def test_an_unwritable_cache_is_a_warning_not_an_error(scene, reference, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    settings = CacheSettings(root=str(blocker / "cache"))  # cannot be created under a file
    with pytest.warns(RuntimeWarning, match="not writable"):
        assert_same_grid(cached_grid(scene, DEFAULT_SPEC, settings=settings), reference)


def test_concurrent_writers_leave_one_whole_entry(scene, reference):
    results = [None] * 4

    def work(k):
        results[k] = cached_grid(scene, DEFAULT_SPEC)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for g in results:
        assert_same_grid(g, reference)
    entry = grid_path(CacheSettings(), grid_key(scene, DEFAULT_SPEC))
    assert [p.name for p in entry.parent.iterdir()] == [entry.name]


def test_default_location(monkeypatch, tmp_path):
    monkeypatch.delenv("SOS_BENCH_CACHE")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "sos-bench"
    monkeypatch.setenv("SOS_BENCH_CACHE", str(tmp_path / "elsewhere"))
    assert default_cache_dir() == tmp_path / "elsewhere"
    assert CacheSettings.from_env().root == str(tmp_path / "elsewhere")


def test_generation_bytes_do_not_depend_on_the_cache(tmp_path, cache_dir):
    def run(name, cache):
        jobs = scene_jobs(["procedural:3"], 3, seed=2, split="custom", params=SamplingParameters())
        generate_episode_set(jobs, tmp_path / name, workers=1, progress=False, cache=cache)
        return file_sha256(tmp_path / name)

    without = run("off.parquet", CacheSettings(enabled=False))
    assert not cache_dir.exists()
    cold = run("cold.parquet", None)
    assert cache_info()["entries"] == 1
    warm = run("warm.parquet", None)
    assert without == cold == warm


def test_evaluation_rows_do_not_depend_on_the_cache(tmp_path):
    jobs = scene_jobs(["procedural:3"], 2, seed=2, split="custom", params=SamplingParameters())
    generate_episode_set(jobs, tmp_path / "e.parquet", workers=1, progress=False)

    def run(name, cache):
        return evaluate(
            EvaluationRequest(
                policy="random",
                policy_args={},
                episodes=tmp_path / "e.parquet",
                modes=("cs",),
                seed=1,
                cache=cache,
            ),
            tmp_path / name,
            workers=1,
            progress=False,
        )["episodes"]

    assert run("a.json", CacheSettings(enabled=False)) == run("b.json", None)


def test_cli_cache_info_and_clear(scene, cache_dir):
    r = CliRunner().invoke(main, ["cache", "info", "--json"])
    assert r.exit_code == 0 and json.loads(r.output)["entries"] == 0
    cached_grid(scene, DEFAULT_SPEC)
    r = CliRunner().invoke(main, ["cache", "info"])
    assert r.exit_code == 0, r.output
    assert f"path: {cache_dir}" in r.output and "entries: 1" in r.output and "MB" in r.output
    info = cache_info()
    assert info["entries"] == 1 and info["bytes"] > 0 and info["path"] == str(cache_dir)
    r = CliRunner().invoke(main, ["cache", "clear"])
    assert r.exit_code == 0 and "removed 1 entries" in r.output
    assert cache_info()["entries"] == 0 and not cache_dir.exists()
    assert clear_cache()["entries"] == 0  # clearing an empty cache is fine


def test_cli_no_cache_flag(tmp_path, cache_dir):
    out = tmp_path / "e.parquet"
    r = CliRunner().invoke(
        main,
        [
            "generate",
            "--scene",
            "procedural:3",
            "--episodes-per-scene",
            "1",
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
            "--no-cache",
        ],
    )
    assert r.exit_code == 0, r.output
    assert not cache_dir.exists()
    r = CliRunner().invoke(
        main,
        [
            "generate",
            "--scene",
            "procedural:3",
            "--episodes-per-scene",
            "1",
            "--out",
            str(tmp_path / "f.parquet"),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    assert r.exit_code == 0 and cache_info()["entries"] == 1
    assert file_sha256(out) == file_sha256(tmp_path / "f.parquet")
    assert Path(cache_info()["path"]) == cache_dir
