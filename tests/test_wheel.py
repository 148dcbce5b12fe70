"""The package as a new user gets it: build the sdist and, from it, the wheel; install the wheel
(no -e) into a fresh virtual environment; run the commands there from a folder outside the clone.

Everything a command needs (recipes, the committed split, the baselines and their weights) must
come from the installed package: PYTHONPATH is dropped and the working folder is a temporary
one, so nothing of this checkout can be found by accident.

The dependencies are the ones this test run's environment installed from the package registry
(`make` or .ci/run, under constraints.txt, from the same pyproject.toml): the fresh venv sees
them through a folder of links to every distribution of this environment except sos-bench
itself (neither its code nor its editable install nor its metadata), so the wheel is the only
sos-bench the venv can import. Installing torch and the rest a second time would add a minute
of unpacking and test nothing more: the wheel's declared requirements are checked to be
pyproject.toml's, and `pip check` in the venv checks that they are met.

Marked ``wheel`` (``pytest -m wheel`` runs only these; ``make test`` runs them with the rest).
It takes a few minutes: the build and install, then one or two scenes of the sos-procedural-v1
test split.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pyarrow as pa
import pytest

from sos_bench import __version__
from sos_bench.baselines.learned import IN_THE_WHEEL
from sos_bench.datasets import load_recipe
from sos_bench.episodes import file_sha256
from sos_bench.spec import SPEC_VERSION

pytestmark = pytest.mark.wheel

REPO = Path(__file__).resolve().parents[1]
COPY_IGNORE = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    "out",
    "results",
    "runs",
)


def run(args, cwd, env, timeout=1200) -> str:
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, (
        f"{' '.join(map(str, args))} failed ({done.returncode}):\n"
        f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    )
    return done.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(bin folder, environment, working folder) of a fresh venv holding only the built wheel
    and its dependencies."""
    root = tmp_path_factory.mktemp("wheel")
    source, dist, venv, work = root / "src", root / "dist", root / "venv", root / "work"
    # A copy, so that building writes nothing into the checkout (egg-info, build/); the link
    # sos_bench/data/datasets -> ../../datasets is copied as a link, as git checks it out.
    shutil.copytree(REPO, source, symlinks=True, ignore=COPY_IGNORE)
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "SOS_BENCH_DATASETS", "SOS_BENCH_SCENES_DIR", "VIRTUAL_ENV")
    }
    env["SOS_BENCH_CACHE"] = str(root / "cache")  # a new user's: empty
    base_python = getattr(sys, "_base_executable", sys.executable)
    run([base_python, "-m", "venv", "--without-pip", str(venv)], root, env)
    bin_dir = venv / "bin"
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    python = str(bin_dir / "python")
    fresh_site = Path(run([python, "-c", PURELIB], root, env).strip())
    (fresh_site / "test-dependencies.pth").write_text(f"{link_dependencies(root / 'deps')}\n")
    # the sdist, then the wheel from the sdist (so the sdist is checked to carry everything
    # too), with this environment's `build` and setuptools (the test extra's)
    run([python, "-m", "build", "--no-isolation", "--outdir", str(dist), str(source)], root, env)
    wheels, sdists = sorted(dist.glob("*.whl")), sorted(dist.glob("*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, sorted(dist.iterdir())
    with tarfile.open(sdists[0]) as sdist:
        names = {n.split("/", 1)[1] for n in sdist.getnames() if "/" in n}
    # the shipped buildings: every file (scene, license, SOURCE.txt) of the clone's scenes/
    buildings = {
        f"sos_bench/data/scenes/{p.relative_to(REPO / 'scenes').as_posix()}"
        for p in (REPO / "scenes").rglob("*")
        if p.is_file()
    }
    assert "sos_bench/data/scenes/nav2_depot/LICENSE" in buildings
    for needed in (
        "sos_bench/data/datasets/sos-procedural-v1.json",
        "sos_bench/data/datasets/sos-procedural-v1/test.parquet",
        "sos_bench/data/datasets/sos-real-v1/test.parquet",
        "sos_bench/baselines/weights/sos.pt",
        "sos_bench/baselines/learned.py",
        *sorted(buildings),
    ):
        assert needed in names, f"the sdist lacks {needed}"
    with zipfile.ZipFile(wheels[0]) as wheel:
        missing = buildings - set(wheel.namelist())
        weights = {n.rsplit("/", 1)[1] for n in wheel.namelist() if "/baselines/weights/" in n}
    assert not missing, f"the wheel lacks {sorted(missing)}"
    # the current weights and the paper reproduction's, each with its config and curve; the
    # superseded versions stay in the clone (sos_bench/baselines/learned.py, IN_THE_WHEEL)
    assert weights == {
        f"{alias}{suffix}"
        for alias in IN_THE_WHEEL
        for suffix in (".pt", "-config.json", "-learning_curve.csv")
    }, sorted(weights)
    pip = [python, "-m", "pip", "--disable-pip-version-check"]
    run([*pip, "install", "-q", "--no-deps", "--no-index", str(wheels[0])], root, env)
    run([*pip, "check"], root, env)
    work.mkdir()
    return bin_dir, env, work


PURELIB = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
BORROWED_ROOTS = ("sos-bench", "torch", "pip", "build", "setuptools")
"""What the venv is given, with all they require: sos-bench's own requirements, torch (the
learned baselines need torch alone; the learn extra's other packages are for training), and
the tools that build and install the wheel (the build-system's setuptools)."""


def dependency_closure(roots=BORROWED_ROOTS) -> list:
    """The installed distributions that ``roots`` require, transitively (markers evaluated
    for this interpreter, no extras but those a requirement names), the roots' own
    sos-bench excluded."""
    import importlib.metadata as metadata

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    seen: dict[str, metadata.Distribution] = {}
    todo = [(name, ()) for name in roots]
    while todo:
        name, extras = todo.pop()
        dist = metadata.distribution(name)
        key = canonicalize_name(dist.metadata["Name"])
        for req in map(Requirement, dist.requires or ()):
            wanted = [{"extra": e} for e in (extras or ("",))]
            applies = req.marker is None or any(req.marker.evaluate(env) for env in wanted)
            if applies and canonicalize_name(req.name) not in seen:
                todo.append((req.name, tuple(req.extras)))
        seen[key] = dist
    seen.pop("sos-bench", None)
    return list(seen.values())


def link_dependencies(folder: Path) -> Path:
    """A folder of links to the top-level entries (packages, modules, .dist-info, .libs) of the
    installed distributions of ``dependency_closure``: the fresh venv's dependencies on its
    sys.path. A folder named in a .pth file is added to sys.path as it is (its own .pth files
    are not run), and nothing of sos-bench's own install is in it."""
    import sysconfig

    site = Path(sysconfig.get_paths()["purelib"])
    folder.mkdir()
    for dist in dependency_closure():
        for name in {Path(str(f)).parts[0] for f in dist.files or ()}:
            entry = site / name
            wanted = name != ".." and not name.endswith(".pth") and entry.exists()
            if wanted and not (folder / name).exists():
                (folder / name).symlink_to(entry)
    return folder


def test_the_wheel_declares_the_dependencies_of_pyproject(installed):
    """What a user's pip would install with the wheel: its Requires-Dist are pyproject.toml's
    dependencies and extras (the venv of this module borrows them, see the module docstring)."""
    import tomllib

    bin_dir, env, work = installed
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    script = (
        "import importlib.metadata as m, json; "
        "print(json.dumps(m.distribution('sos-bench').requires))"
    )
    declared = json.loads(run([str(bin_dir / "python"), "-c", script], work, env))
    expected = list(project["dependencies"]) + [
        f'{req}; extra == "{extra}"'
        for extra, reqs in project["optional-dependencies"].items()
        for req in reqs
    ]

    def normal(requirement: str) -> str:
        return requirement.replace(" ", "").replace("'", '"')

    assert sorted(map(normal, declared)) == sorted(map(normal, expected))


def test_the_installed_package_is_the_wheel_not_this_checkout(installed):
    bin_dir, env, work = installed
    where = run(
        [str(bin_dir / "python"), "-c", "import sos_bench; print(sos_bench.__file__)"], work, env
    ).strip()
    assert Path(where).is_relative_to(bin_dir.parent) and "site-packages" in where
    version = run([str(bin_dir / "sos-bench"), "--version"], work, env)
    assert __version__ in version and f"spec {SPEC_VERSION}" in version


def test_demo_runs_from_the_installed_package(installed):
    bin_dir, env, work = installed
    # The demo (on 1 of the 14 scenes, in one process: the packaging is the property; worker
    # processes give the same rows: tests/test_evaluate.py, test_generate.py) reads and writes
    # this run's grid cache (tests/conftest.py), so that the grids are computed once in the suite.
    # Its keys hold the code and library versions that make a grid, so an entry of this
    # checkout is one of the wheel's only when it is the same grid. The other tests here start
    # from a new user's empty cache.
    env = {**env, "SOS_BENCH_CACHE": os.environ["SOS_BENCH_CACHE"]}
    out = run(
        [
            str(bin_dir / "sos-bench"),
            "demo",
            "--episodes-per-scene",
            "1",
            "--scenes",
            "1",
            "--workers",
            "1",
            "--out-dir",
            "demo",
        ],
        work,
        env,
    )
    assert "reusing the committed test split" in out
    assert "its first 1 scene(s)" in out
    assert (work / "demo" / "leaderboard.md").is_file()
    assert (work / "demo" / "episode.png").is_file()


def test_the_trained_policy_evaluates_from_the_installed_package(installed):
    bin_dir, env, work = installed
    cli = str(bin_dir / "sos-bench")
    run(
        [
            cli,
            "generate",
            "--scene",
            "procedural:3000",
            "--episodes-per-scene",
            "2",
            "--out",
            "two.parquet",
            "--workers",
            "1",
            "--quiet",
        ],
        work,
        env,
    )
    run(
        [
            cli,
            "evaluate",
            "--policy",
            "sos",
            "--episodes",
            "two.parquet",
            "--mode",
            "ncns",
            "--workers",
            "1",
            "--quiet",
            "--out",
            "sos.json",
        ],
        work,
        env,
    )
    results = json.loads((work / "sos.json").read_text())
    assert results["episodes_evaluated"] == 2
    assert results["sos_bench_version"] == __version__
    assert results["spec"]["version"] == SPEC_VERSION
    assert results["policy"]["sha256"], "the weights were not found and digested"
    assert results["git_hash"] is None, "an installed package is not a git checkout"


# One scene of the sos-procedural-v1 test split (the last: its own seed of the split's
# SeedSequence, not the first's), generated by the installed package from its own recipe.
# The whole split is regenerated byte for byte once in the suite, by tests/test_generate.py.
SLICE = (13,)
SLICE_SCRIPT = """
import json, sys
from sos_bench.datasets import load_recipe
from sos_bench.episodes import file_sha256
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters

split = load_recipe("sos-procedural-v1").split("test")
jobs = scene_jobs(
    list(split.scenes), split.episodes_per_scene, split.seed, "test", SamplingParameters()
)
generate_episode_set(
    [jobs[int(i)] for i in sys.argv[2:]],
    sys.argv[1],
    workers=1,
    progress=False,
    generator_info={"dataset": "sos-procedural-v1", "split": "test", "seed": split.seed},
)
shipped = split.committed_path
print(json.dumps({"committed": str(shipped), "sha256": file_sha256(shipped)}))
"""


def test_generate_reproduces_rows_of_the_committed_test_split(installed):
    """Packaging, not the generator (tests/test_generate.py regenerates the whole split): the
    installed package's recipe, code and shipped split give the committed rows of a scene."""
    import pyarrow.compute as pc

    from sos_bench.episodes import read_episodes_table

    bin_dir, env, work = installed
    (work / "slice.py").write_text(SLICE_SCRIPT)
    printed = run(
        [str(bin_dir / "python"), "slice.py", "slice.parquet", *map(str, SLICE)], work, env
    )
    shipped = json.loads(printed.strip().splitlines()[-1])
    committed_path = load_recipe("sos-procedural-v1").split("test").committed_path
    assert Path(shipped["committed"]).is_relative_to(bin_dir.parent)  # the wheel's own copy
    assert shipped["sha256"] == file_sha256(committed_path)
    mine, meta = read_episodes_table(work / "slice.parquet")
    committed, committed_meta = read_episodes_table(committed_path)
    split = load_recipe("sos-procedural-v1").split("test")
    wanted = [split.scenes[i].replace("procedural:", "procedural-") for i in SLICE]
    assert sorted(meta.scenes) == sorted(wanted)
    for scene_id in wanted:
        assert meta.scenes[scene_id] == committed_meta.scenes[scene_id]
    expected = committed.filter(pc.is_in(committed["scene_id"], pa.array(wanted)))
    assert expected.num_rows == len(SLICE) * split.episodes_per_scene
    assert mine.equals(expected)
