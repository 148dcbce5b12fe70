"""Executors: local processes and Ray give the same bytes and rows; Ray stays optional."""

import json
import math
import operator
import subprocess
import sys

import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.episodes import file_sha256
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.io import episode_folder_files
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.errors import SosBenchError
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.executors import LocalExecutor, RayExecutor, make_executor

SCENES = ["procedural:3", "procedural:11"]
INFO = {"split": "custom", "seed": 7}  # what the CLI records for these arguments


# Every test here reads and fills the run's grid cache (tests/conftest.py), as Ray's workers do
# (they inherit SOS_BENCH_CACHE): the two grids are computed once, not once per run.
def jobs(seed=7, episodes=2, scenes=SCENES, **params):
    return scene_jobs(
        scenes, episodes, seed=seed, split="custom", params=SamplingParameters(**params)
    )


# --- the local executor --------------------------------------------------------------------------


@pytest.mark.parametrize("workers", [1, 2])
def test_local_executor_maps_every_call_once(workers):
    args = [(k, k + 1) for k in range(5)]
    ex = LocalExecutor(workers)
    got = dict(ex.map_unordered(operator.mul, args))
    assert got == {k: k * (k + 1) for k in range(5)}
    assert ex.run(operator.mul, args) == [k * (k + 1) for k in range(5)]
    assert ex.run(operator.mul, []) == []


def test_local_executor_raises_the_worker_error():
    with pytest.raises(ValueError, match="math domain error"):
        LocalExecutor(2).run(math.sqrt, [(4.0,), (-1.0,), (9.0,)])
    with pytest.raises(ValueError):
        LocalExecutor(0)


def test_make_executor_checks_its_options():
    assert isinstance(make_executor("local", workers=3), LocalExecutor)
    with pytest.raises(SosBenchError, match="--ray-address needs --executor ray"):
        make_executor("local", ray_address="auto")
    with pytest.raises(SosBenchError, match="unknown executor"):
        make_executor("dask")


# --- Ray stays optional --------------------------------------------------------------------------


def test_importing_sos_bench_does_not_import_ray():
    code = (
        "import sys, sos_bench, sos_bench.cli, sos_bench.executors, sos_bench.cache, "
        "sos_bench.evaluate, sos_bench.episodes.generate; "
        "sos_bench.executors.LocalExecutor(1); print('ray' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_missing_ray_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(SosBenchError, match=r'pip install "ray\[default\]"'):
        RayExecutor()
    for args in (
        ["generate", "--scene", "procedural:3", "--out", str(tmp_path / "e.parquet")],
        [
            "evaluate",
            "--policy",
            "random",
            "--episodes",
            str(tmp_path / "e.parquet"),
            "--out",
            str(tmp_path / "r.json"),
        ],
    ):
        r = CliRunner().invoke(main, [*args, "--executor", "ray", "--quiet"])
        assert r.exit_code == 2, r.output
        assert "needs Ray" in r.output and 'pip install "ray[default]"' in r.output
        assert "Traceback" not in r.output
    assert not (tmp_path / "e.parquet").exists()


# --- Ray: the same outputs as local processes -----------------------------------------------


@pytest.fixture(scope="module")
def local_outputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("local")
    generate_episode_set(
        jobs(), root / "eps.parquet", workers=1, progress=False, generator_info=INFO
    )
    generate_episode_set(jobs(), root / "eps", workers=1, progress=False, generator_info=INFO)
    return root


def test_ray_executor_maps_and_reraises_the_task_error(ray_runtime):
    ex = RayExecutor()  # reuses the runtime of this process and leaves it running
    assert ex.run(operator.mul, [(k, 3) for k in range(4)]) == [0, 3, 6, 9]
    with pytest.raises(ValueError, match="math domain error"):
        ex.run(math.sqrt, [(-1.0,)])
    ex.close()
    assert ray_runtime.is_initialized()
    with pytest.raises(SosBenchError, match="applies to a local Ray runtime only"):
        RayExecutor(address="auto", num_cpus=2)


def test_ray_generation_writes_the_same_bytes_as_local(ray_runtime, local_outputs, tmp_path):
    with RayExecutor() as ex:
        report = generate_episode_set(
            jobs(), tmp_path / "eps.parquet", executor=ex, progress=False, generator_info=INFO
        )
        generate_episode_set(
            jobs(), tmp_path / "eps", executor=ex, progress=False, generator_info=INFO
        )
    assert report.episodes == 4 and report.scenes == 2
    assert file_sha256(tmp_path / "eps.parquet") == file_sha256(local_outputs / "eps.parquet")
    ray_files = episode_folder_files(tmp_path / "eps")
    local_files = episode_folder_files(local_outputs / "eps")
    assert [f.name for f in ray_files] == [f.name for f in local_files]
    assert [file_sha256(f) for f in ray_files] == [file_sha256(f) for f in local_files]
    assert not (tmp_path / "eps.parquet.parts").exists() and not (tmp_path / "eps.parts").exists()


def test_ray_evaluation_gives_the_same_rows_as_local(ray_runtime, local_outputs, tmp_path):
    def request(episodes):
        return EvaluationRequest(
            policy="random",
            policy_args={},
            episodes=episodes,
            modes=("cs", "ncns"),
            seed=3,
            max_episodes_per_scene=2,
            max_steps=30,  # same rows is the property: short episodes show it
        )

    local = evaluate(
        request(local_outputs / "eps.parquet"), tmp_path / "local.json", workers=1, progress=False
    )
    with RayExecutor() as ex:
        ray_file = evaluate(
            request(local_outputs / "eps.parquet"),
            tmp_path / "ray.json",
            executor=ex,
            progress=False,
        )
        ray_folder = evaluate(
            request(local_outputs / "eps"), tmp_path / "rayd.json", executor=ex, progress=False
        )
    assert len(local["episodes"]) == 2 * 2 * 2
    for other in (ray_file, ray_folder):
        assert other["episodes"] == local["episodes"]
        assert other["modes"] == local["modes"] and other["per_scene"] == local["per_scene"]
    assert json.loads((tmp_path / "ray.json").read_text())["episodes"] == local["episodes"]


def test_ray_generation_error_is_the_one_line_message(ray_runtime, tmp_path):
    bad = jobs(
        scenes=["procedural:3"], episodes=1, min_distance=40, max_distance=45, max_attempts=50
    )
    with RayExecutor() as ex, pytest.raises(SosBenchError, match="no episode found in 50"):
        generate_episode_set(bad, tmp_path / "x.parquet", executor=ex, progress=False)
    assert not (tmp_path / "x.parquet").exists()


def test_cli_generate_with_ray(ray_runtime, local_outputs, tmp_path):
    out = tmp_path / "cli.parquet"
    r = CliRunner().invoke(
        main,
        [
            "generate",
            *[arg for s in SCENES for arg in ("--scene", s)],
            "--episodes-per-scene",
            "2",
            "--seed",
            "7",
            "--out",
            str(out),
            "--executor",
            "ray",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    assert file_sha256(out) == file_sha256(local_outputs / "eps.parquet")
