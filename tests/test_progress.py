"""The progress helper of long jobs: plain lines off a terminal, time left, throttling."""

from __future__ import annotations

import io

from swarm.runtime.progress import Progress, format_duration


def test_plain_lines_with_count_share_and_time_left() -> None:
    out = io.StringIO()
    now = [0.0]
    with Progress(4, "bench x", unit="runs", stream=out, clock=lambda: now[0]) as bar:
        for k in range(4):
            now[0] += 30.0
            bar.advance(note=f"run {k}")
    lines = out.getvalue().splitlines()
    assert lines[0] == "bench x: 1/4 runs (25%), 30s elapsed, about 1m30s left: run 0"
    assert lines[-1] == "bench x: 4/4 runs (100%), 2m00s elapsed: run 3"


def test_every_throttles_but_the_last_line_always_comes() -> None:
    out = io.StringIO()
    now = [0.0]
    bar = Progress(100, "sim", unit="s simulated", every=10.0, stream=out, clock=lambda: now[0])
    with bar:
        for k in range(100):
            now[0] += 1.0
            bar.update(k + 1)
    lines = out.getvalue().splitlines()
    assert len(lines) == 11 and lines[-1].startswith("sim: 100/100 s simulated (100%)")


def test_disabled_prints_nothing_and_durations() -> None:
    out = io.StringIO()
    with Progress(2, "x", enabled=False, stream=out) as bar:
        bar.advance()
    assert out.getvalue() == ""
    assert [format_duration(s) for s in (5, 65, 3720)] == ["5s", "1m05s", "1h02m"]
