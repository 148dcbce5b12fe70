"""The resumable runner (parts keyed by the run, the run lock) and the results schema's owner."""

from __future__ import annotations

import json
import os
import re
import socket
from pathlib import Path

import pytest
from click.testing import CliRunner
from results_copies import committed_results_copies
from toy_runs import toy_run

from sos_bench import leaderboard as leaderboard_mod
from sos_bench.cli import main
from sos_bench.episodes import generate as generate_mod
from sos_bench.episodes.generate import generate_episode_set, scene_jobs
from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.errors import SosBenchError
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.executors import (
    Executor,
    LocalExecutor,
    RunLock,
    RunLockedError,
)
from sos_bench.leaderboard import leaderboard_markdown
from sos_bench.metrics import LEADERBOARD_METRICS, Metric
from sos_bench.results import ROW_KEYS, Results, ResultsError, load_results

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "leaderboards" / "sos-procedural-v1-test"


# --- run_resumable on toy work ---------------------------------------------------------------


class InProcessByValue(Executor):
    """An executor that, like Ray, does not share the driver's files (runs in this process)."""

    name = "by-value"
    shares_filesystem = False

    def map_unordered(self, fn, args_list):
        for index, args in enumerate(args_list):
            yield index, fn(*args)


@pytest.mark.parametrize(
    "executor", [LocalExecutor(1), InProcessByValue()], ids=["shared-filesystem", "by-value"]
)
def test_a_run_merges_its_parts_and_leaves_only_the_output(tmp_path, executor):
    out = tmp_path / "out.txt"
    assert toy_run(out, executor=executor)[0] == sum(n * n for n in range(6))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]  # no parts, no lock


def test_an_interrupted_run_resumes_with_the_finished_parts(tmp_path):
    out = tmp_path / "out.txt"

    def dies_at_3(numbers, emit):
        for n in numbers:
            if n == 3:
                raise KeyboardInterrupt
            emit(f"{n:03d}.txt", str(n * n).encode())

    with pytest.raises(KeyboardInterrupt):
        toy_run(out, compute=dies_at_3)
    assert not out.exists() and not (tmp_path / "out.txt.lock").exists()
    assert sorted(p.name for p in (tmp_path / "out.txt.parts").iterdir()) == [
        "000.txt",
        "001.txt",
        "002.txt",
        "run.json",
    ]
    result, todo = toy_run(out)
    assert todo == [3, 4, 5] and result == sum(n * n for n in range(6))


def test_the_parts_of_a_different_run_are_refused(tmp_path):
    out = tmp_path / "out.txt"

    def one_part_then_interrupted(numbers, emit):  # a folder without parts is taken over
        emit(f"{numbers[0]:03d}.txt", str(numbers[0] ** 2).encode())
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        toy_run(out, compute=one_part_then_interrupted)
    with pytest.raises(SosBenchError, match="different run"):
        toy_run(out, key="another")
    assert toy_run(out)[0] == 55


# --- the run lock --------------------------------------------------------------------------------


def test_a_second_run_on_a_locked_output_fails_at_once_naming_the_holder(tmp_path):
    out = tmp_path / "out.txt"
    with RunLock(out):
        with pytest.raises(RunLockedError) as err:
            toy_run(out)
        message = str(err.value)
        assert "\n" not in message and f"pid {os.getpid()}" in message
        assert socket.gethostname() in message and "started" in message
        assert not (tmp_path / "out.txt.parts").exists()  # refused before any work
    assert toy_run(out)[0] == 55
    assert not (tmp_path / "out.txt.lock").exists()


def test_a_stale_lock_of_a_dead_process_is_taken_over(tmp_path):
    out = tmp_path / "out.txt"
    lock = tmp_path / "out.txt.lock"
    # what a process killed with -9 leaves behind: the file, and no flock on it
    lock.write_text(
        json.dumps(
            {
                "pid": 2**22 + 12345,
                "host": socket.gethostname(),
                "started": "2026-01-01T00:00:00+00:00",
            }
        )
    )
    assert toy_run(out)[0] == 55
    assert not lock.exists()


def test_the_lock_records_its_holder_while_held(tmp_path):
    with RunLock(tmp_path / "x") as held:
        data = json.loads(held.path.read_text())
        assert data["pid"] == os.getpid() and data["host"] == socket.gethostname()
        with pytest.raises(RunLockedError):
            RunLock(tmp_path / "x").acquire()
    assert not held.path.exists()
    RunLock(tmp_path / "x").acquire()  # free again


def test_cli_generate_on_a_locked_output_exits_2_with_one_line(tmp_path):
    out = tmp_path / "e.parquet"
    with RunLock(out):
        r = CliRunner().invoke(
            main,
            [
                "generate",
                "--scene",
                "procedural:3",
                "--episodes-per-scene",
                "1",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
            ],
        )
    assert r.exit_code == 2, r.output
    assert "is being written by another run" in r.output and "Traceback" not in r.output
    assert not out.exists()


# --- parts of another run inside a run's folder -----------------------------------------------


def jobs(seed=7):
    return scene_jobs(
        ["procedural:3", "procedural:11"], 2, seed=seed, split="custom", params=SamplingParameters()
    )


def test_generate_refuses_a_part_written_by_another_run(tmp_path, monkeypatch):
    foreign = generate_mod.scene_part_bytes(jobs(seed=8)[1])  # another run's scene 1
    real = generate_mod.scene_part_bytes
    monkeypatch.setattr(
        generate_mod, "scene_part_bytes", lambda job: foreign if job.index == 1 else real(job)
    )
    with pytest.raises(SosBenchError, match=r"00001\.parquet was written by a different run"):
        generate_episode_set(jobs(), tmp_path / "e.parquet", workers=1, progress=False)
    assert not (tmp_path / "e.parquet").exists()


@pytest.fixture(scope="module")
def episodes_file(episode_set):
    """2 episodes of procedural:3 and :11 (the run's shared file, tests/conftest.py)."""
    return episode_set(["procedural:3", "procedural:11"], 2, seed=5)


STEPS = 30
"""max_steps of the runs below: resuming, refusing another run's rows and loading rows do not
need whole episodes (random's run to the default 100 steps)."""


def test_evaluate_refuses_a_row_written_by_another_run(episodes_file, tmp_path, monkeypatch):
    from sos_bench import evaluate as evaluate_mod

    request = EvaluationRequest(
        policy="random",
        policy_args={},
        episodes=episodes_file,
        modes=("cs",),
        seed=1,
        max_steps=STEPS,
    )
    real = evaluate_mod.run_episode
    calls = []

    def interrupted(*args, **kw):
        calls.append(1)
        if len(calls) > 2:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(evaluate_mod, "run_episode", interrupted)
    with pytest.raises(KeyboardInterrupt):
        evaluate(request, tmp_path / "r.json", workers=1, progress=False)
    monkeypatch.setattr(evaluate_mod, "run_episode", real)
    part = tmp_path / "r.json.parts" / "cs-000001.json"
    data = json.loads(part.read_text())
    assert set(data) == {"run_key", "row"} and set(data["row"]) == set(ROW_KEYS)
    part.write_text(json.dumps({**data, "run_key": "someone else"}))
    with pytest.raises(SosBenchError, match=r"cs-000001\.json was written by a different run"):
        evaluate(request, tmp_path / "r.json", workers=1, progress=False)
    part.write_text(json.dumps(data))
    resumed = evaluate(request, tmp_path / "r.json", workers=1, progress=False)
    fresh = evaluate(request, tmp_path / "fresh.json", workers=1, progress=False)
    assert resumed["episodes"] == fresh["episodes"]


# --- the results schema -------------------------------------------------------------------------


def test_results_load_gives_rows_and_trajectories(episodes_file, tmp_path):
    res = evaluate(
        EvaluationRequest(
            policy="random",
            policy_args={},
            episodes=episodes_file,
            modes=("ncns",),
            seed=2,
            trajectories=True,
            max_steps=STEPS,
        ),
        tmp_path / "r.json",
        workers=1,
        progress=False,
    )
    loaded = Results.load(tmp_path / "r.json")
    assert loaded.data == json.loads(json.dumps(res)) and loaded.method_name == "Random"
    eid = res["episodes"][0]["episode_id"]
    assert loaded.row(eid, "ncns") == res["episodes"][0] and loaded.row(eid, "cs") is None
    assert loaded.trajectories_path == tmp_path / "r.trajectories.parquet"
    assert (eid, "ncns") in loaded.trajectories()
    for row in res["episodes"]:
        assert tuple(row) == ROW_KEYS


def test_a_row_missing_a_schema_key_is_refused_naming_the_episode(tmp_path):
    data = json.loads((COMMITTED / "random.json").read_text())
    del data["episodes"][5]["outcome"]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ResultsError, match=r"bad.json: episodes\[5\] .*lacks outcome"):
        load_results(path)


def test_results_without_trajectories_say_so(tmp_path):
    path = tmp_path / "r.json"
    path.write_text((COMMITTED / "random.json").read_text())
    with pytest.raises(ResultsError, match="has no trajectories; evaluate with --trajectories"):
        Results.load(path).trajectories()


# --- the leaderboard's columns come from the metric definitions ---------------------------------


def test_a_metric_added_to_the_definitions_becomes_a_column(monkeypatch):
    results = load_results(sorted(COMMITTED.glob("*.json")))
    collisions = Metric(
        "collisions",
        "collisions",
        "Coll.",
        2,
        higher_is_better=False,
        leaderboard=True,
        description="collisions per episode.",
    )
    monkeypatch.setattr(leaderboard_mod, "LEADERBOARD_METRICS", (*LEADERBOARD_METRICS, collisions))
    md = leaderboard_markdown(results)
    header = next(line for line in md.splitlines() if line.startswith("| Method"))
    assert header.count("| Coll. (") == 3 and header.index("SPL (C&S)") < header.index(
        "Coll. (C&S)"
    ) < header.index("SR (C&NS)")
    # lower is better: the bold value of the column is the smallest printed one
    plain = md.split("### ")[0]
    rows = [line.split(" | ") for line in plain.splitlines() if line.startswith("| ")][1:]
    column = [cells[3] for cells in rows]  # Method, SR, SPL, Coll. (C&S)
    values = [float(re.match(r"\**([-\d.]+)", c).group(1)) for c in column]
    assert [c.startswith("**") for c in column] == [v == min(values) for v in values]


def test_cli_leaderboard_check_uses_the_library(tmp_path):
    """The CLI's table and --check are the library's (write_leaderboard, check_leaderboard), on
    the six committed results files cut to two scenes (tests/results_copies.py; the committed
    table against the whole files: tests/test_leaderboard.py)."""
    names = sorted(p.stem for p in COMMITTED.glob("*.json"))
    results = [str(p) for p in committed_results_copies(tmp_path, names)]
    table = tmp_path / "table.md"
    text = leaderboard_mod.write_leaderboard(table, results)
    r = CliRunner().invoke(main, ["leaderboard", *results, "--out", str(table), "--check"])
    assert r.exit_code == 0 and "matches its 6 results file(s)" in r.output, r.output
    spl = re.search(r"\d\.\d{3}", text)  # the first SPL of the table, 0.001 more
    copy = tmp_path / "lb.md"
    copy.write_text(f"{text[: spl.start()]}{float(spl[0]) + 0.001:.3f}{text[spl.end() :]}")
    r = CliRunner().invoke(main, ["leaderboard", *results, "--out", str(copy), "--check"])
    assert r.exit_code == 1 and "does not match" in r.output
    r = CliRunner().invoke(main, ["leaderboard", *results, "--out", str(tmp_path / "new.md")])
    assert r.exit_code == 0 and (tmp_path / "new.md").read_text() == text


def test_adding_trajectories_is_another_run(episodes_file, tmp_path, monkeypatch):
    from sos_bench import evaluate as evaluate_mod

    real = evaluate_mod.run_episode
    calls = []

    def interrupted(*args, **kw):  # one finished row (a folder without any is taken over)
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(*args, **kw)

    request = EvaluationRequest(
        policy="random",
        policy_args={},
        episodes=episodes_file,
        modes=("cs",),
        seed=1,
        max_steps=STEPS,
    )
    monkeypatch.setattr(evaluate_mod, "run_episode", interrupted)
    with pytest.raises(KeyboardInterrupt):
        evaluate(request, tmp_path / "r.json", workers=1, progress=False)
    monkeypatch.undo()
    with_trajectories = EvaluationRequest(
        policy="random",
        policy_args={},
        episodes=episodes_file,
        modes=("cs",),
        seed=1,
        trajectories=True,
        max_steps=STEPS,
    )
    with pytest.raises(SosBenchError, match="different run"):
        evaluate(with_trajectories, tmp_path / "r.json", workers=1, progress=False)
