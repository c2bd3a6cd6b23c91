"""The pages in a real headless Chromium: replay.html from disk, and a live `swarm view` while a
world and agents run (screenshots at two times drawn and different, no script errors, a newly
injected agent shown). Skipped with the reason when no Chromium is installed (`make
test-browser` and `.ci/run` install Debian's)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from browser import Browser, chromium_or_skip, png_difference, png_stats
from conftest import OPEN_MAP, ROOT, Procs

pytestmark = pytest.mark.browser


@pytest.fixture
def browser() -> Iterator[Browser]:
    b = Browser(chromium_or_skip())
    try:
        yield b
    finally:
        b.close()


def _drawn(png: bytes) -> None:
    colours, top = png_stats(png)
    assert colours > 50 and top < 0.9, f"a blank page: {colours} colours, top share {top:.2f}"


def test_replay_from_disk_plays(tmp_path: Path, browser: Browser) -> None:
    from swarm.runtime.run import run_scenario
    from swarm.scenario.loader import load_scenario

    result = run_scenario(load_scenario(ROOT / "scenarios" / "paper_fig2.toml"),
                          out=tmp_path / "run", transport="inproc", progress=False)  # fmt: skip
    assert result.folder is not None
    page = result.folder / "replay.html"
    browser.open(page.as_uri())  # from disk: nothing to fetch
    browser.wait_until("Number(document.body.dataset.time) > 1.0", 30, "the replay to play")
    first = browser.screenshot(tmp_path / "replay-1.png")
    browser.wait_until("Number(document.body.dataset.time) > 4.0", 30, "4 s of replay")
    second = browser.screenshot(tmp_path / "replay-2.png")
    _drawn(first)
    _drawn(second)
    assert png_difference(first, second) > 0.001, "the discs did not move"
    # pause holds the time; the slider jumps
    browser.eval("document.getElementById('play').click()")
    t0 = browser.eval("window.swarmReplay.time")
    time.sleep(0.5)
    assert browser.eval("window.swarmReplay.time") == t0
    assert browser.eval("document.body.dataset.playing") == "false"
    browser.eval(
        "(() => { const s = document.getElementById('slider'); s.value = s.max;"
        " s.dispatchEvent(new Event('input')); })()"
    )
    browser.wait_until("document.getElementById('legend').textContent.includes('arrived 3')",
                       10, "every agent arrived at the end")  # fmt: skip
    assert browser.eval("window.swarmReplay.agents()") == ["a1", "a2", "a3"]
    assert browser.script_errors() == []


def test_live_view_shows_the_running_world_and_an_injected_agent(
    tmp_path: Path, procs: Procs, port: int, browser: Browser
) -> None:
    endpoint = f"tcp/127.0.0.1:{port}"
    world = procs.swarm("world", "--map", str(OPEN_MAP), "--resolution", "0.1",
                        "--name", "live", "--listen", endpoint)  # fmt: skip
    view = procs.swarm("view", "--name", "live", "--connect", endpoint, "--port", "0")
    assert view.stdout is not None
    line = view.stdout.readline()
    assert line.startswith("swarm view: http://127.0.0.1:"), line
    url = line.split()[2]
    procs.swarm("agent", "--id", "first", "--name", "live", "--connect", endpoint,
                "--start", "3,3", "--goal", "20,20", "--max-speed", "0.6")  # fmt: skip
    browser.open(url)
    browser.wait_until("window.swarmLive.agents().includes('first')", 60, "the first agent")
    tick0 = browser.wait_until("window.swarmLive.frame().tick", 10, "a tick")
    first = browser.screenshot(tmp_path / "live-1.png")
    procs.swarm("agent", "--id", "late", "--name", "live", "--connect", endpoint,
                "--start", "20,3", "--goal", "3,20", "--max-speed", "0.6")  # fmt: skip
    browser.wait_until("window.swarmLive.agents().includes('late')", 60, "the injected agent")
    browser.wait_until("document.body.dataset.agents.split(',').includes('late')", 10,
                       "the injected agent in the page")  # fmt: skip
    browser.wait_until(f"window.swarmLive.frame().tick > {tick0} + 40", 30, "2 s of world")
    browser.wait_until("document.getElementById('events').textContent.includes('late')", 10,
                       "its spawn in the event log")  # fmt: skip
    second = browser.screenshot(tmp_path / "live-2.png")
    _drawn(first)
    _drawn(second)
    assert png_difference(first, second) > 0.001
    frame = browser.eval("window.swarmLive.frame()")
    assert frame["alive"] is True and frame["rate"] > 5  # the world's tick rate is shown
    assert all(0 <= a[5] < 5000 for a in frame["agents"])  # each agent's data age [ms]
    assert "ticks/s" in browser.eval("document.getElementById('status').textContent")
    assert browser.script_errors() == []
    assert world.poll() is None and view.poll() is None
