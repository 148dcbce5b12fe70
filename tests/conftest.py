"""Test-wide settings: the derived-data cache lives in a temporary folder, never in ~/.cache, and
is shared by the whole run (all pytest-xdist workers: its writes are atomic, its keys cover
everything a grid depends on); ``episode_set`` makes the small generated episode files that
several modules use, once per run; ``docs_script`` loads a script of docs/ as a module."""

import hashlib
import importlib.util
import json
import os
from pathlib import Path

import pytest

# `make test` runs 2 processes on 2 cores: one thread each (torch's convention, which the
# training's update follows too: TrainConfig.learner_threads), inherited by the commands the
# tests start, instead of 2 x 2 threads that wait for each other's core.
os.environ.setdefault("OMP_NUM_THREADS", "1")

DOCS = Path(__file__).resolve().parents[1] / "docs"

SLOWEST_MODULES = (
    "test_procedural_v2.py",
    "test_generate.py",
    "test_verify.py",
    "test_tour_episodes.py",
    "test_wheel.py",
    "test_evaluate.py",
    "test_envs.py",
    "test_report.py",
    "test_rllib.py",
    "test_geodesics.py",
    "test_tour_baselines.py",
    "test_reliability.py",
    "test_executors.py",
    "test_vecenv.py",
    "test_tours.py",
    "test_tours_ortools.py",
    "test_batchsim.py",
    "test_memory.py",
    "test_vecenv_workers.py",
    "test_leaderboard.py",
)
"""The modules of 10 s or more, slowest first (``--durations=0`` on the idle machine, session
15: 100 s down to 10 s; the other modules take 0-9 s). They are collected first, in this order,
and the rest after them in their order: pytest-xdist (``make test``: -n 2 --dist loadfile
--no-loadscope-reorder) hands each worker the next module when it is nearly done, so the run ends
on short modules and neither worker idles while the other finishes a long one (with only the
three slowest first, a 44 s module collected late left one core idle for up to half a minute).
An order only: a module missing here still runs, after these."""

SLOWEST_TEST_FIRST = {
    "test_procedural_v2.py": "test_the_committed_v2_test_split_is_reproduced_byte_for_byte",
    "test_generate.py": "test_the_committed_test_split_is_reproduced_byte_for_byte",
}
"""Within its module, the test that regenerates a whole committed split starts first."""


RAY_MODULES = ("test_executors.py", "test_rllib.py")
"""The modules that use the ``ray_runtime`` fixture: one work unit of pytest-xdist (the
scheduler below), collected together where the first of them is, their tests without Ray first,
then the ones with it, so that one Ray runtime serves them all (its start and stop: about 5 s of
CPU, and under load far more wall time)."""


def pytest_collection_modifyitems(session, config, items):
    """The SLOWEST_MODULES first, in their order, with SLOWEST_TEST_FIRST first in its module;
    each module's tests stay together (the RAY_MODULES' together, see there), and the other
    tests in their order."""
    rank = {name: k for k, name in enumerate(SLOWEST_MODULES)}
    ray_rank = min(rank.get(m, len(rank)) for m in RAY_MODULES)

    def key(item):
        module = item.path.name
        if module in RAY_MODULES:
            return ray_rank, True, "ray_runtime" in item.fixturenames, RAY_MODULES.index(module)
        slowest = item.name == SLOWEST_TEST_FIRST.get(module)
        return rank.get(module, len(rank)), False, False, not slowest

    items.sort(key=key)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """Under ``--dist loadfile`` (``make test``) the RAY_MODULES are one work unit: one worker
    runs them, one after the other, on one Ray runtime."""
    if config.getvalue("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class RayModulesTogether(LoadFileScheduling):
        def _split_scope(self, nodeid: str) -> str:
            scope = super()._split_scope(nodeid)
            return "ray-modules" if scope.rsplit("/", 1)[-1] in RAY_MODULES else scope

    return RayModulesTogether(config, log)


def shared_root(tmp_path_factory) -> Path:
    """The run's temporary folder: under pytest-xdist each worker's basetemp is a folder of it
    (popen-gw0, ...), so this is the one place all workers share; without xdist, basetemp."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session", autouse=True)
def _session_cache(tmp_path_factory):
    """SOS_BENCH_CACHE for the whole run, set before any fixture (module fixtures included)."""
    folder = str(shared_root(tmp_path_factory) / "sos-bench-cache")
    before = os.environ.get("SOS_BENCH_CACHE")
    os.environ["SOS_BENCH_CACHE"] = folder
    yield folder
    if before is None:
        os.environ.pop("SOS_BENCH_CACHE", None)
    else:
        os.environ["SOS_BENCH_CACHE"] = before


@pytest.fixture(autouse=True)
def _private_cache(_session_cache, monkeypatch):
    monkeypatch.setenv("SOS_BENCH_CACHE", _session_cache)


@pytest.fixture(scope="session")
def episode_set(tmp_path_factory):
    """episode_set(scenes, episodes_per_scene, seed, split="custom", generator_info=None): the
    path of that generated episode file (default sampling rules, one worker), made once per run
    and shared by every module and xdist worker that asks for the same arguments. Read only:
    a test that changes an episode file copies it first."""
    from sos_bench.episodes.generate import generate_episode_set, scene_jobs
    from sos_bench.episodes.sampling import SamplingParameters

    root = shared_root(tmp_path_factory) / "episode-sets"

    def make(scenes, episodes_per_scene, seed, split="custom", generator_info=None):
        args = [list(scenes), episodes_per_scene, seed, split, generator_info]
        name = hashlib.sha256(json.dumps(args, sort_keys=True).encode()).hexdigest()[:16]
        path = root / f"{name}.parquet"
        if not path.exists():
            # made in this worker's own folder, then renamed into place: a worker that made
            # the same file meanwhile wrote the same bytes
            tmp = tmp_path_factory.mktemp("episode-set") / path.name
            jobs = scene_jobs(list(scenes), episodes_per_scene, seed, split, SamplingParameters())
            generate_episode_set(
                jobs, tmp, workers=1, progress=False, generator_info=generator_info
            )
            root.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, path)
        return path

    return make


@pytest.fixture(scope="session")
def committed_slice(tmp_path_factory):
    """committed_slice(dataset, scenes=3, per_scene=2): the first ``per_scene`` episodes of each
    of the first ``scenes`` scenes (file order) of the dataset's committed test split, as their
    own episode file (rows and metadata as committed), made once per run and worker."""
    from sos_bench.datasets import load_recipe
    from sos_bench.episodes import read_episodes
    from sos_bench.episodes.io import write_episodes
    from sos_bench.episodes.schema import EpisodeSetMetadata

    made = {}

    def make(dataset, scenes=3, per_scene=2):
        if (dataset, scenes, per_scene) not in made:
            episodes, meta = read_episodes(load_recipe(dataset).split("test").committed_path)
            ids = list(dict.fromkeys(e.scene_id for e in episodes))[:scenes]
            keep = [e for s in ids for e in [x for x in episodes if x.scene_id == s][:per_scene]]
            path = tmp_path_factory.mktemp("slice") / f"{dataset}-{scenes}x{per_scene}.parquet"
            write_episodes(
                path,
                keep,
                EpisodeSetMetadata(
                    spec=meta.spec,
                    generator=meta.generator,
                    scenes={s: meta.scenes[s] for s in ids},
                ),
            )
            made[dataset, scenes, per_scene] = path
        return made[dataset, scenes, per_scene]

    return make


@pytest.fixture
def docs_script():
    """docs_script(name): docs/<name>.py, loaded as a module (docs/ is not a package)."""

    def load(name):
        spec = importlib.util.spec_from_file_location(name, DOCS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if any scene is evaluated or sampled (an output checked before any work)."""
    import sos_bench.episodes.generate as generation
    import sos_bench.evaluate as evaluation

    def forbidden(*args, **kwargs):
        raise AssertionError("work started before the output was checked")

    monkeypatch.setattr(evaluation, "evaluate_scene", forbidden)
    monkeypatch.setattr(generation, "scene_part_bytes", forbidden)


_RAY_STARTED = []
"""Not empty while a runtime that ``ray_runtime`` started runs in this process."""


@pytest.fixture(scope="module")
def ray_runtime():
    """A local Ray runtime of 2 CPUs for the RAY_MODULES, or the one already running. The one it
    started stops after a module's last test when the next test does not use it
    (pytest_runtest_teardown), so the RAY_MODULES' Ray tests, run one after the other, share it."""
    import ray  # the test extra has it: without Ray these tests fail, never skip

    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        _RAY_STARTED.append(True)
    return ray


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item, nextitem):
    """After a module's last test (never within a module, whose fixture holds the runtime), stop
    the runtime ``ray_runtime`` started unless the next test uses it."""
    yield
    if not _RAY_STARTED or (nextitem is not None and nextitem.path == item.path):
        return
    if nextitem is None or "ray_runtime" not in nextitem.fixturenames:
        import ray

        ray.shutdown()
        _RAY_STARTED.clear()
