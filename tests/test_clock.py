"""Ages against the world's clock when the hosts' clocks disagree (swarm/agent/clock.py).

Unit tests of the offset estimator on made-up stamps, then the case that broke: two agents
head-on in a corridor with 50 ms injected delay, realtime, whose host clocks run S seconds ahead
and behind the world's (libfaketime, Debian's ``faketime``; only the wall clock is shifted, as on
a robot with a wrong clock: ``FAKETIME_DONT_FAKE_MONOTONIC=1``). With the local wall clock taken
as the world's, the agent 2 s ahead saw every state as 2 s old and stopped, and neither arrived;
measured against the world's clock both arrive without a contact.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, Procs

from swarm.agent.clock import ClockOffset, WindowMin

HEADON = ROOT / "scenarios" / "headon_corridor.toml"
TIMEOUT = 120


def _feed(clock: ClockOffset, *, skew: float, delay: float, rtt: float | None, n: int = 50) -> None:
    """``n`` states 0.05 s apart, sent by a world whose clock is ``skew`` behind ours, each
    delayed by ``delay`` plus up to 20 ms of jitter; one round trip of ``rtt`` when given."""
    for k in range(n):
        sent = 1000.0 + 0.05 * k  # the world's clock
        jitter = 0.02 * ((k * 7) % 5) / 4
        clock.observe(sent, sent + skew + delay + jitter, now=0.05 * k)
    if rtt is not None:
        clock.observe_round_trip(rtt, now=0.05 * n)


def test_synchronised_clocks_give_the_true_age() -> None:
    c = ClockOffset()
    _feed(c, skew=0.0, delay=0.05, rtt=0.11)
    assert c.synchronised and c.offset == 0.0
    assert c.age(2000.0, 2000.05) == pytest.approx(0.05)  # all of the difference is delay
    c2 = ClockOffset()
    _feed(c2, skew=0.0, delay=0.4, rtt=0.81)  # a slow link with synchronised clocks
    assert c2.offset == 0.0 and c2.age(2000.0, 2000.4) == pytest.approx(0.4)


@pytest.mark.parametrize("skew", [2.0, -2.0, 60.0, -60.0, 3600.0])
def test_skewed_clocks_are_measured_to_within_half_a_round_trip(skew: float) -> None:
    c = ClockOffset()
    _feed(c, skew=skew, delay=0.05, rtt=0.06)
    lo, hi = c.bounds()
    assert lo <= skew <= hi and hi - lo == pytest.approx(0.06)
    assert not c.synchronised
    age = c.age(2000.0, 2000.0 + skew + 0.05)  # a state 50 ms old
    assert abs(age - 0.05) <= 0.03 + 1e-9


def test_before_any_round_trip_only_a_clock_behind_is_corrected() -> None:
    behind, ahead = ClockOffset(), ClockOffset()
    _feed(behind, skew=-2.0, delay=0.05, rtt=None)
    _feed(ahead, skew=2.0, delay=0.05, rtt=None)
    assert behind.offset == pytest.approx(-1.95)  # d < 0 is impossible for a delay alone
    assert ahead.offset == 0.0  # 2.05 s could still be delay
    assert behind.age(1000.0, 998.0) >= 0.0
    assert ClockOffset().offset == 0.0  # nothing seen


def test_the_window_follows_a_clock_that_moves_and_reset_forgets() -> None:
    w = WindowMin(window=6.0, buckets=3)
    w.add(5.0, 0.0)
    w.add(1.0, 1.0)
    assert w.value == 1.0
    for t in range(2, 20):
        w.add(3.0, float(t))
    assert w.value == 3.0  # the minimum of long ago has expired
    c = ClockOffset(window=6.0)
    _feed(c, skew=2.0, delay=0.05, rtt=0.06)
    c.reset()
    assert c.bounds() == (-float("inf"), float("inf")) and c.offset == 0.0


def _faketime_reason() -> str | None:
    if shutil.which("faketime") is None:
        return "needs faketime (Debian: apt-get install faketime; .ci/run installs it)"
    probe = subprocess.run(
        ["faketime", "-f", "+100s", sys.executable, "-c",
         "import time; print(time.time() - time.clock_gettime(time.CLOCK_BOOTTIME))"],
        capture_output=True, text=True, env=dict(os.environ, FAKETIME_DONT_FAKE_MONOTONIC="1"),
        timeout=60,
    )  # fmt: skip
    plain = subprocess.run(
        [sys.executable, "-c",
         "import time; print(time.time() - time.clock_gettime(time.CLOCK_BOOTTIME))"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    try:
        shift = float(probe.stdout) - float(plain.stdout)
    except ValueError:
        return f"faketime does not run here: {probe.stderr.strip()[:200]}"
    if not 90 < shift < 110:
        return f"faketime did not shift the clock here (by {shift:.1f} s, not 100 s)"
    return None


@pytest.mark.parametrize("skew", [2, 60])
def test_head_on_with_skewed_clocks_and_delay_arrives_without_contact(
    tmp_path: Path, procs: Procs, port: int, skew: int
) -> None:
    reason = _faketime_reason()
    if reason:
        pytest.skip(reason)
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    world = procs.swarm("world", "--scenario", str(HEADON), "--clock", "realtime",
                        "--name", "skew", "--listen", ep, "--out", str(out))  # fmt: skip
    agents = {}
    for slot, shift in (("a1", f"+{skew}s"), ("a2", f"-{skew}s")):
        agents[slot] = procs.start(
            ["faketime", "-f", shift, sys.executable, "-m", "swarm", "agent",
             "--scenario", str(HEADON), "--slot", slot, "--name", "skew", "--connect", ep,
             "--net-delay", "50"],
            env={"FAKETIME_DONT_FAKE_MONOTONIC": "1"},
        )  # fmt: skip
    for slot, p in agents.items():
        _, err = p.communicate(timeout=TIMEOUT)  # drains both pipes while it waits
        assert p.returncode == 0, (slot, err)
        # The ages were measured (the compensation ran) and were far below the 2 s or 60 s
        # that the local wall clock says: each agent prints their median at the end.
        ages = re.search(r"data age median (\d+) ms", err)
        assert ages is not None and 0 < int(ages.group(1)) < 1000, (slot, err)
    assert world.wait(TIMEOUT) == 0
    rep = json.loads((out / "report.json").read_text())
    assert {a["id"]: a["status"] for a in rep["agents"]} == {"a1": "arrived", "a2": "arrived"}
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0, "agent_mover": 0}, rep[
        "collisions"
    ]
