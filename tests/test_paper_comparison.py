"""docs/paper-comparison.md shows sos_bench.paper's table of the committed v1 results."""

from __future__ import annotations

from pathlib import Path

from sos_bench.paper import PAPER_TABLE_I, paper_comparison_markdown, paper_comparison_rows
from sos_bench.results import load_results

ROOT = Path(__file__).resolve().parents[1]


def test_the_page_shows_the_table_of_the_committed_results():
    files = sorted((ROOT / "leaderboards" / "sos-procedural-v1-test").glob("*.json"))
    table = paper_comparison_markdown(paper_comparison_rows(load_results(files)))
    page = (ROOT / "docs" / "paper-comparison.md").read_text()
    begin, end = "<!-- paper-comparison table: begin -->\n", "<!-- paper-comparison table: end -->"
    assert page[page.index(begin) + len(begin) : page.index(end)] == table


def test_the_paper_values_are_table_one_as_printed():
    """Every value is in the paper's table (the paper's source is in ../shared/paper beside the
    repository, with the real scenes: the test fails, never skips, without it)."""
    tex = ROOT.parent / "shared" / "paper" / "sight-over-site.tex"
    assert tex.is_file(), f"{tex} is missing: this test needs the paper's source beside the clone"
    text = tex.read_text()
    rows = {r.method: r for r in PAPER_TABLE_I}
    assert rows["Ours"].sr["ncns"] == 81.49 and rows["DD-PPO"].spl["cns"] == 0.3351
    for row in PAPER_TABLE_I:
        for mode in ("cs", "cns", "ncns"):
            assert f"{row.sr[mode]:g}\\%" in text and f"{row.spl[mode]:g}" in text


def test_a_missing_policy_shows_dashes():
    table = paper_comparison_markdown(paper_comparison_rows([]))
    assert table.count("\u2013") == 4 * 7  # 6 values and the name of each of the 4 rows
