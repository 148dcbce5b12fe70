"""A second training on the same run folder stops at once, naming the first (issue 13)."""

import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.datasets import load_recipe
from sos_bench.executors import RunLock, RunLockedError
from sos_bench.learn.train import train

TEST_SPLIT = str(load_recipe("sos-procedural-v1").split("test").committed_path)


def test_a_locked_run_folder_is_refused_before_any_work(tmp_path):
    out = tmp_path / "run"
    with RunLock(out):
        with pytest.raises(RunLockedError, match="being written by another run"):
            train("inspection", 64, 1, 0, out, episodes=TEST_SPLIT, depth_resolution=(36, 36))
        r = CliRunner().invoke(
            main,
            [
                "train",
                "--task",
                "inspection",
                "--steps",
                "64",
                "--envs",
                "1",
                "--depth-size",
                "36",
                "--out",
                str(out),
                "--episodes",
                TEST_SPLIT,
            ],
        )
        assert r.exit_code == 2 and "being written by another run" in r.output
    assert not (out / "config.json").exists()  # nothing written by the refused runs
