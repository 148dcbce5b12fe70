"""The HTML report (sos-bench report) in a real headless browser, and episode videos.

The browser is Debian's chromium with its chromedriver, driven through Selenium; .ci/run installs
both, so a missing browser fails these tests (it does not skip them). Screenshots of the pages
go to the test's temporary folder.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest
from click.testing import CliRunner

from sos_bench.cli import main
from sos_bench.errors import SosBenchError
from sos_bench.evaluate import EvaluationRequest, evaluate
from sos_bench.leaderboard import leaderboard_markdown
from sos_bench.report import build_report
from sos_bench.report.model import group_results, select_episodes, worst_rows

MODES = ("cs", "cns", "ncns")
POLICIES = ("oracle-inspection", "random", "sos")
"""A privileged baseline and two plain ones, one failing and one succeeding in every run here
(the sorting test needs different values); sos rather than obstacle-avoider, whose distance
field per step made its runs five times as costly (7.8 against 1.5 s of CPU)."""
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1000",
)


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory, episode_set):
    """(episode file, [results files]) of three baselines on 2 scenes x 2 episodes, all modes,
    with trajectories, at most 50 steps (a report draws any run; random's run to the limit);
    random without trajectories in a copy evaluated with another seed."""
    folder = tmp_path_factory.mktemp("report")
    episodes = episode_set(["procedural:3", "procedural:11"], 2, seed=5)
    paths = []
    for policy in POLICIES:
        out = folder / "results" / f"{policy}.json"
        evaluate(
            EvaluationRequest(
                policy=policy,
                policy_args={},
                episodes=episodes,
                modes=MODES,
                trajectories=True,
                max_steps=50,
            ),
            out,
            workers=1,
            progress=False,
        )
        paths.append(out)
    return episodes, paths


@pytest.fixture(scope="module")
def site(evaluated, tmp_path_factory):
    _episodes, paths = evaluated
    return build_report(paths, tmp_path_factory.mktemp("site") / "site", worst=1)


def _find_binary(*names):
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    pytest.fail(
        f"none of {', '.join(names)} is installed; the report's browser tests need "
        "Debian's chromium and chromium-driver (.ci/run installs them: apt-get install "
        "chromium chromium-driver)"
    )


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = _find_binary("chromium", "chromium-browser")
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(_find_binary("chromedriver")), options=options)
    driver.set_page_load_timeout(30)
    yield driver
    driver.quit()


def _open(browser, path: Path):
    browser.get(path.resolve().as_uri())
    _wait(lambda: browser.execute_script("return document.readyState") == "complete")
    return browser


def _wait(condition, timeout=10.0, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _console_errors(browser) -> list:
    return [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]


def _visible_panel(browser, selector_root="section.episode-set"):
    return browser.execute_script(
        "return Array.from(document.querySelectorAll(arguments[0] + ' [data-panel]'))"
        ".filter(p => !p.hidden).map(p => p.dataset.panel)",
        selector_root,
    )


def _table_rows(table):
    """[(name, [cell texts], [data-value])] of a table element's body rows."""
    out = []
    for tr in table.find_elements("css selector", "tbody tr"):
        name = tr.find_element("css selector", "th").text
        tds = tr.find_elements("css selector", "td")
        out.append((name, [td.text for td in tds], [td.get_attribute("data-value") for td in tds]))
    return out


def _expected_cell(block, metric_key: str) -> str:
    """A cell formatted from the results file's numbers, independently of the report code."""
    stat = block[metric_key]
    if metric_key == "sr":
        return (
            f"{100 * stat['mean']:.1f} % [{100 * stat['ci_low']:.1f}, {100 * stat['ci_high']:.1f}]"
        )
    digits = 2 if metric_key == "collisions" else 3
    return f"{stat['mean']:.{digits}f} [{stat['ci_low']:.{digits}f}, {stat['ci_high']:.{digits}f}]"


VOID = {"img", "input", "meta", "link", "br", "polyline", "line", "circle"}


def _unbalanced_tags(text: str) -> list:
    """Tags closed out of order or never closed (the pages are written by hand)."""
    from html.parser import HTMLParser

    class Check(HTMLParser):
        def __init__(self):
            super().__init__()
            self.stack, self.bad = [], []

        def handle_starttag(self, tag, attrs):
            if tag not in VOID:
                self.stack.append(tag)

        def handle_endtag(self, tag):
            if tag in VOID:
                return
            if self.stack and self.stack[-1] == tag:
                self.stack.pop()
            else:
                self.bad.append((tag, self.stack[-3:]))

    check = Check()
    check.feed(text)
    return check.bad + check.stack


def _markdown_rows(markdown: str) -> dict:
    rows = {}
    for line in markdown.splitlines():
        if line.startswith("| ") and not line.startswith("| Method"):
            cells = [c.strip().replace("**", "") for c in line.strip("|").split(" | ")]
            rows[cells[0]] = cells[1:]
    return rows


# --------------------------------------------------------------------------------------------
# the site's files (no browser)


def test_site_layout_and_episode_rule(site, evaluated):
    _episodes, _paths = evaluated
    assert site.index.name == "index.html" and site.index.exists()
    assert (site.out / "assets" / "report.js").exists()
    (entry,) = site.sets
    folder = site.out / entry.key
    for policy in entry.policies:
        assert (folder / f"policy-{policy.slug}.html").exists()
    chosen = select_episodes(entry, 1)
    assert site.episode_pages == len(chosen) > 0
    for policy in entry.policies:
        for mode in MODES:
            (worst,) = worst_rows(policy.rows(mode), 1)
            assert worst["episode_id"] in chosen
            # failures first, then the lowest SPL
            assert all(
                (worst["success"], worst["spl"]) <= (r["success"], r["spl"])
                for r in policy.rows(mode)
            )
    html = (folder / "episodes.html").read_text()
    assert html.count("<tr>") >= 4 * len(MODES)
    text = site.index.read_text()
    assert "http://" not in text and "https://" not in text
    for page in site.out.rglob("*.html"):
        assert _unbalanced_tags(page.read_text()) == [], page


def test_same_results_build_the_same_bytes(evaluated, site, tmp_path):
    _episodes, paths = evaluated
    again = build_report(list(reversed(paths)), tmp_path / "again", worst=1)
    files = sorted(p.relative_to(site.out) for p in site.out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again.out) for p in again.out.rglob("*") if p.is_file())
    for rel in files:
        if rel.suffix == ".html":
            assert (site.out / rel).read_bytes() == (again.out / rel).read_bytes(), rel


def test_refusals(evaluated, tmp_path):
    _episodes, paths = evaluated
    with pytest.raises(SosBenchError, match="no results row has this episode id"):
        build_report(paths, tmp_path / "s", episode_ids=["procedural-3:9999"])
    r = CliRunner().invoke(
        main, ["report", str(tmp_path / "missing.json"), "--out", str(tmp_path / "s")]
    )
    assert r.exit_code == 2 and "results file not found" in r.output


def test_set_without_its_episode_file_gets_no_episode_pages(evaluated, tmp_path, browser):
    _episodes, paths = evaluated
    moved = []
    for p in paths:
        data = json.loads(p.read_text())
        data["episodes_file"] = str(tmp_path / "gone.parquet")
        data.pop("trajectories_file")
        (tmp_path / p.name).write_text(json.dumps(data))
        moved.append(tmp_path / p.name)
    lines = []
    result = build_report(moved, tmp_path / "site", log=lines.append)
    assert result.episode_pages == 0 and result.skipped_sets == (result.sets[0].key,)
    assert any("--episodes FILE" in line for line in lines)
    again = build_report(moved, tmp_path / "site2", episodes_files=[_episodes])
    assert again.episode_pages > 0 and not again.skipped_sets
    path = next((again.out / again.sets[0].key).glob("episode-*.html"))
    page = path.read_text()
    assert "No trajectories: evaluate with --trajectories" in page and "depth-frame" not in page
    assert _unbalanced_tags(page) == []
    _open(browser, path)  # a page without players still runs its tabs, without errors
    browser.find_element("css selector", "#episode-modes button[data-tab=ncns]").click()
    assert _visible_panel(browser, "#episode-modes") == ["ncns"]
    assert _console_errors(browser) == []


def test_cli_report_prints_the_index(evaluated, tmp_path):
    _episodes, paths = evaluated
    r = CliRunner().invoke(
        main,
        [
            "report",
            *map(str, paths),
            "--out",
            str(tmp_path / "s"),
            "--worst",
            "0",
            "--episode",
            "procedural-3:0000",
        ],
    )
    assert r.exit_code == 0, r.output
    assert f"wrote {tmp_path / 's' / 'index.html'}" in r.output
    assert "1 episode page(s)" in r.output


# --------------------------------------------------------------------------------------------
# in the browser


def test_leaderboard_rows_and_numbers_match_the_results(browser, site, evaluated, tmp_path):
    _episodes, paths = evaluated
    results = {
        json.loads(p.read_text())["policy"]["name"]: json.loads(p.read_text()) for p in paths
    }
    markdown = _markdown_rows(leaderboard_markdown(list(results.values())))
    _open(browser, site.index)
    browser.save_screenshot(str(tmp_path / "index.png"))
    assert _visible_panel(browser) == ["all"]
    tables = browser.find_elements("css selector", "[data-panel=all] table.leaderboard")
    seen = set()
    for table in tables:
        heads = [th.text for th in table.find_elements("css selector", "thead th")][1:]
        assert heads == [
            "SR (C&S)",
            "SPL (C&S)",
            "SR (C&NS)",
            "SPL (C&NS)",
            "SR (NC&NS)",
            "SPL (NC&NS)",
        ]
        for name, cells, _values in _table_rows(table):
            seen.add(name)
            assert cells == markdown[name]
            expected = [
                _expected_cell(results[name]["modes"][m], k) for m in MODES for k in ("sr", "spl")
            ]
            assert cells == expected
    assert seen == set(results)
    privileged = browser.find_elements(
        "css selector", "[data-panel=all] table[data-kind=privileged] tbody tr"
    )
    assert [tr.find_element("css selector", "th").text for tr in privileged] == [
        "Oracle (shortest inspection path)"
    ]
    assert _console_errors(browser) == []


def test_sorting_and_mode_tabs(browser, site, evaluated, tmp_path):
    _episodes, paths = evaluated
    results = {
        json.loads(p.read_text())["policy"]["name"]: json.loads(p.read_text()) for p in paths
    }
    _open(browser, site.index)
    table = browser.find_element("css selector", "[data-panel=all] table[data-kind=plain]")
    before = [name for name, _c, _v in _table_rows(table)]
    header = table.find_element("css selector", "th[data-col='cs:sr']")
    column = 1  # SR (C&S), after the method
    header.click()
    values = [float(v[column - 1]) for _n, _c, v in _table_rows(table)]
    assert (
        values == sorted(values, reverse=True) and header.get_attribute("aria-sort") == "descending"
    )
    header.click()
    values = [float(v[column - 1]) for _n, _c, v in _table_rows(table)]
    assert values == sorted(values) and header.get_attribute("aria-sort") == "ascending"
    method = table.find_element("css selector", "thead th")
    method.click()
    names = [name for name, _c, _v in _table_rows(table)]
    assert names == sorted(names, key=str.lower) and sorted(names) == sorted(before)

    for mode, label in (("cns", "C&NS"), ("ncns", "NC&NS")):
        browser.find_element("css selector", f"section.episode-set button[data-tab={mode}]").click()
        assert _visible_panel(browser) == [mode]
        panel = browser.find_element("css selector", f"[data-panel={mode}]")
        table = panel.find_element("css selector", "table[data-kind=plain]")
        heads = [th.text for th in table.find_elements("css selector", "thead th")][1:]
        assert heads == [f"{m} ({label})" for m in ("SR", "SPL", "SoftSPL", "Collisions")]
        for name, cells, _values in _table_rows(table):
            assert cells == [
                _expected_cell(results[name]["modes"][mode], k)
                for k in ("sr", "spl", "soft_spl", "collisions")
            ]
    browser.save_screenshot(str(tmp_path / "index-ncns.png"))
    assert _console_errors(browser) == []


def test_episode_page_shows_its_picture_and_plays_its_frames(browser, site, tmp_path):
    (entry,) = site.sets
    folder = site.out / entry.key
    page = min(folder.glob("episode-*.html"))
    _open(browser, page)
    img = browser.find_element("css selector", ".topdown img")
    _wait(
        lambda: browser.execute_script(
            "return arguments[0].complete && arguments[0].naturalWidth > 0", img
        ),
        what="picture",
    )
    selected = browser.find_element("id", "episode-modes").get_attribute("data-selected")
    shown = browser.execute_script(
        "return Array.from(document.querySelectorAll('.topdown polyline'))"
        ".filter(l => l.style.display !== 'none')"
        ".map(l => l.dataset.mode + ':' + l.dataset.policy)"
    )
    assert sorted(shown) == sorted(f"{selected}:{p.slug}" for p in entry.policies)
    # toggling a policy hides its line
    first = entry.policies[0].slug
    browser.find_element("css selector", f"input[data-toggle-policy='{first}']").click()
    shown = browser.execute_script(
        "return Array.from(document.querySelectorAll('.topdown polyline'))"
        ".filter(l => l.style.display !== 'none').map(l => l.dataset.policy)"
    )
    assert first not in shown and len(shown) == len(entry.policies) - 1

    player = browser.find_element("css selector", ".player")
    _wait(lambda: player.get_attribute("data-loaded") == "1", what="depth frames")
    depth = browser.find_element("id", "depth-frame")
    start = depth.value_of_css_property("background-position")
    browser.find_element("id", "play").click()
    _wait(lambda: int(player.get_attribute("data-frame")) >= 2, what="the player to play")
    assert depth.value_of_css_property("background-position") != start
    browser.save_screenshot(str(tmp_path / "episode-playing.png"))

    # the oracle's run ends with the target visible, marked on the timeline
    from selenium.webdriver.support.ui import Select

    oracle = next(p for p in entry.policies if p.data["policy"]["id"] == "oracle-inspection")
    Select(browser.find_element("id", "player-policy")).select_by_value(oracle.slug)
    _wait(lambda: player.get_attribute("data-loaded") == "1", what="oracle frames")
    frames = int(browser.find_element("id", "frame-slider").get_attribute("max"))
    browser.execute_script(
        "var s = document.getElementById('frame-slider'); s.value = s.max;"
        "s.dispatchEvent(new Event('input'));"
    )
    assert int(player.get_attribute("data-frame")) == frames
    status = browser.find_element("id", "player-status")
    assert "target visible" in status.text and "visible" in status.get_attribute("class")
    assert browser.find_element("css selector", ".visible-mark").is_displayed()
    browser.save_screenshot(str(tmp_path / "episode-visible.png"))
    assert _console_errors(browser) == []


def test_every_page_opens_without_errors_and_its_links_exist(browser, site, tmp_path):
    pages = sorted(site.out.rglob("*.html"))
    assert len(pages) >= 1 + 3 + 1 + site.episode_pages
    for k, page in enumerate(pages):
        _open(browser, page)
        _wait(
            lambda: browser.execute_script(
                "return Array.from(document.images).every(i => i.complete)"
            ),
            what="images",
        )
        broken = browser.execute_script(
            "return Array.from(document.images).filter(i => !i.naturalWidth).map(i => i.src)"
        )
        assert broken == [], page
        for href in browser.execute_script(
            "return Array.from(document.querySelectorAll('a[href]')).map(a => a.href)"
        ):
            url = urlparse(href)
            assert url.scheme == "file", (page, href)
            assert Path(unquote(url.path)).exists(), (page, href)
        if "policy-" in page.name and k % 2 == 0:
            browser.save_screenshot(str(tmp_path / f"{page.stem}.png"))
        assert _console_errors(browser) == [], page


# --------------------------------------------------------------------------------------------
# videos


def _show(episodes, paths, *extra):
    from sos_bench.episodes import read_episodes

    eid = read_episodes(episodes)[0][0].episode_id
    return CliRunner().invoke(
        main,
        [
            "show",
            str(episodes),
            "--episode",
            eid,
            *[a for p in paths for a in ("--results", str(p))],
            *map(str, extra),
        ],
    )


def test_show_video_gif(evaluated, tmp_path):
    from PIL import Image

    episodes, paths = evaluated
    r = _show(episodes, paths[:2], "--video", tmp_path / "run.gif", "--out", tmp_path / "p.png")
    assert r.exit_code == 0, r.output
    assert f"wrote {tmp_path / 'run.gif'}" in r.output and (tmp_path / "p.png").exists()
    with Image.open(tmp_path / "run.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames >= 2
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    assert first.shape[1] > first.shape[0]  # two panels side by side
    assert (first != last).any()
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_show_video_mp4(evaluated, tmp_path):
    episodes, paths = evaluated
    assert shutil.which("ffmpeg"), ".ci/run installs ffmpeg (apt-get install ffmpeg)"
    # the oracle's run: its short episode is a short video (random's run to the 50-step limit)
    r = _show(episodes, paths[:1], "--video", tmp_path / "run.mp4", "--mode", "cs")
    assert r.exit_code == 0, r.output
    data = (tmp_path / "run.mp4").read_bytes()
    assert data[4:8] == b"ftyp" and len(data) > 1000


def test_show_video_refusals(evaluated, tmp_path, monkeypatch):
    from matplotlib import animation

    episodes, paths = evaluated
    r = _show(episodes, [], "--video", tmp_path / "run.gif")
    assert r.exit_code == 2 and "--video needs --results" in r.output
    r = _show(episodes, paths[:1], "--video", tmp_path / "run.avi")
    assert r.exit_code == 2 and ".gif or .mp4" in r.output
    r = _show(episodes, paths[:1])
    assert r.exit_code == 2 and "give --out" in r.output
    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    r = _show(episodes, paths[:1], "--video", tmp_path / "run.mp4")
    assert r.exit_code == 2
    (line,) = r.output.strip().splitlines()
    assert "ffmpeg" in line and "apt-get install ffmpeg" in line and ".gif" in line
    assert not (tmp_path / "run.mp4").exists()


def test_model_groups_sets_like_the_leaderboard(evaluated, tmp_path):
    _episodes, paths = evaluated
    partial = json.loads(paths[1].read_text())
    partial["episodes_evaluated"] = 1
    (tmp_path / "partial.json").write_text(json.dumps(partial))
    sets = group_results([*paths, tmp_path / "partial.json"])
    assert [len(s.policies) for s in sets] == [3, 1]
    assert sets[0].key != sets[1].key
    assert re.fullmatch(r"[a-z0-9_-]+", sets[0].key)


def test_the_seen_moment_is_the_runs_own_verdict():
    from sos_bench.report.frames import seen_at

    poses = np.zeros((7, 3))
    # the simulator ends an episode at the first pose that sees the target, by the run's rule
    assert seen_at({"success": True, "outcome": "success"}, poses) == 6
    assert seen_at({"success": False, "outcome": "timeout"}, poses) is None
