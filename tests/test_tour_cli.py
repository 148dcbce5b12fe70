"""Tours through the command line (issue 29): `sos-bench evaluate` prints a tour set's progress,
tour SPL, PPL and order regret with their CIs (a single-target set's summary is as before), tours
are refused under the depth visibility rules in one line, and the simulator imports without
pyarrow.

Episodes: 2 tours of K = 2 on procedural:3, generated here through `sos-bench generate`."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from cli_checks import one_line_error
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.cli.evaluation import summary_lines

_CI = r"\[\d+\.\d{3}, \d+\.\d{3}\]"


def _invoke(*args):
    return CliRunner().invoke(main, [*args, "--quiet", "--workers", "1"])


@pytest.fixture(scope="module")
def tours(tmp_path_factory):
    out = tmp_path_factory.mktemp("tour-cli") / "tours.parquet"
    result = _invoke(
        "generate",
        "--scene",
        "procedural:3",
        "--targets",
        "2",
        "--episodes-per-scene",
        "2",
        "--seed",
        "1",
        "--out",
        str(out),
    )
    assert result.exit_code == 0, result.output
    return out


def _summary(result):
    """The lines printed after `wrote ...`."""
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    (start,) = [i for i, line in enumerate(lines) if line.startswith("wrote ")]
    return lines[start + 1 :]


def test_evaluate_prints_the_tour_metrics(tours, tmp_path):
    result = _invoke(
        "evaluate",
        "--policy",
        "oracle-tour",
        "--episodes",
        str(tours),
        "--mode",
        "all",
        "--out",
        str(tmp_path / "oracle.json"),
    )
    lines = _summary(result)
    assert len(lines) == 6, result.output
    for mode, first, second in zip(("cs", "cns", "ncns"), lines[::2], lines[1::2], strict=True):
        assert first == (
            f"  {mode:5s} SR 100.0 % [100.0, 100.0]  tour SPL 1.000 [1.000, 1.000]  collisions 0.00"
        ), result.output
        assert second == (
            "        progress 1.000 [1.000, 1.000]  PPL 1.000 [1.000, 1.000]  "
            "order regret 0.000 [0.000, 0.000]"
        ), result.output


def test_evaluate_prints_the_tour_metrics_of_a_partial_run(tours, tmp_path):
    result = _invoke(
        "evaluate",
        "--policy",
        "random",
        "--episodes",
        str(tours),
        "--mode",
        "ncns",
        "--max-episodes-per-scene",
        "1",
        "--out",
        str(tmp_path / "random.json"),
    )
    first, second = _summary(result)
    assert re.fullmatch(
        rf"  ncns  SR +\d+\.\d % \[\d+\.\d, \d+\.\d\]  tour SPL \d\.\d{{3}} {_CI}  "
        r"collisions \d+\.\d\d",
        first,
    ), first
    # one episode: order regret is a number after a success, n/a otherwise
    assert re.fullmatch(
        rf"        progress \d\.\d{{3}} {_CI}  PPL \d\.\d{{3}} {_CI}  "
        rf"order regret (n/a|\d\.\d{{3}} {_CI})",
        second,
    ), second
    assert ("n/a" in second) == first.startswith("  ncns  SR   0.0 %")


def _block(mean, low, high):
    return {"mean": mean, "ci_low": low, "ci_high": high}


def test_single_target_summary_is_unchanged():
    """A single-target results file (schema 1) gets the one line per mode it always got."""
    agg = {
        "sr": _block(0.5, 0.25, 0.75),
        "spl": _block(0.4321, 0.2, 0.61),
        "soft_spl": _block(0.6, 0.5, 0.7),
        "collisions": _block(1.234, 0.5, 2.0),
        "episodes": 4,
    }
    results = {"results_schema_version": "1", "modes": {"cs": agg, "ncns": agg}}
    old = [
        f"  {m:5s} SR {100 * agg['sr']['mean']:5.1f} % [{100 * agg['sr']['ci_low']:.1f}, "
        f"{100 * agg['sr']['ci_high']:.1f}]  SPL {agg['spl']['mean']:.3f} "
        f"[{agg['spl']['ci_low']:.3f}, {agg['spl']['ci_high']:.3f}]  "
        f"collisions {agg['collisions']['mean']:.2f}"
        for m in ("cs", "ncns")
    ]
    assert summary_lines(results) == old
    assert old[0] == "  cs    SR  50.0 % [25.0, 75.0]  SPL 0.432 [0.200, 0.610]  collisions 1.23"


def test_tour_summary_order_regret_without_successes():
    agg = {
        "sr": _block(0.0, 0.0, 0.0),
        "spl": _block(0.0, 0.0, 0.0),
        "collisions": _block(2.0, 1.0, 3.0),
        "progress": _block(0.25, 0.0, 0.5),
        "tour_spl": _block(0.0, 0.0, 0.0),
        "ppl": _block(0.0397, 0.0, 0.0794),
        "order_regret": _block(None, None, None),
        "episodes": 2,
    }
    assert summary_lines({"results_schema_version": "2", "modes": {"cns": agg}}) == [
        "  cns   SR   0.0 % [0.0, 0.0]  tour SPL 0.000 [0.000, 0.000]  collisions 2.00",
        "        progress 0.250 [0.000, 0.500]  PPL 0.040 [0.000, 0.079]  order regret n/a",
    ]


@pytest.mark.parametrize("rule", ["depth", "depth5x5"])
def test_tours_under_a_depth_visibility_rule_are_one_line_errors(tours, tmp_path, rule):
    out = tmp_path / "depth.json"
    result = _invoke(
        "evaluate",
        "--policy",
        "random",
        "--episodes",
        str(tours),
        "--mode",
        "ncns",
        "--visibility",
        rule,
        "--out",
        str(out),
    )
    one_line_error(result, "tour episode", "geometric visibility rule only", rule)
    assert not out.exists()


def test_importing_the_simulator_does_not_import_pyarrow():
    """sos_bench.sim (and the observation contract) run without pyarrow: the tour slots' K_max
    lives in observation.py, not in the episode schema."""
    code = (
        "import sys, sos_bench.sim, sos_bench.observation; "
        "print('pyarrow' in sys.modules, sos_bench.observation.MAX_TOUR_TARGETS)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "5"]
