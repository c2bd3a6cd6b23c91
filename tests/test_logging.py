"""What the processes say: the level rule, the JSON format for containers, --quiet, and the loud
warning for an image map without a resolution. Real commands in subprocesses."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import OPEN_MAP, ROOT

from swarm.cli.logs import resolve_level
from swarm.core.errors import InputError


def _swarm(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    full = {k: v for k, v in os.environ.items() if not k.startswith("SWARM_LOG")}
    return subprocess.run([sys.executable, "-m", "swarm", *args], capture_output=True, text=True,
                          cwd=ROOT, env=full | (env or {}), timeout=120)  # fmt: skip


def test_the_level_rule() -> None:
    """--log-level, then --quiet, then SWARM_LOG_LEVEL, then info."""
    env = {"SWARM_LOG_LEVEL": "error"}
    assert resolve_level("debug", True, env) == "debug"  # --log-level wins over --quiet
    assert resolve_level(None, True, env) == "warning"  # --quiet wins over the environment
    assert resolve_level(None, False, env) == "error"
    assert resolve_level(None, False, {"SWARM_LOG_LEVEL": " Debug "}) == "debug"
    assert resolve_level(None, False, {}) == "info"
    with pytest.raises(InputError, match="SWARM_LOG_LEVEL"):
        resolve_level(None, False, {"SWARM_LOG_LEVEL": "loud"})


def _agent_alone(
    *extra: str, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """An agent with no world: it says it waits (info) and why it gives up (warning), exit 3."""
    return _swarm(*extra, "agent", "--start", "1,1", "--goal", "2,2", "--name", "nobody",
                  "--connect", "tcp/127.0.0.1:9", "--connect-timeout", "0.5", env=env)  # fmt: skip


def test_levels_on_a_real_command() -> None:
    talk = _agent_alone()
    assert talk.returncode == 3
    assert (
        "INFO swarm.cli.agent: agent agent-" in talk.stderr
        and "waiting for world 'nobody'" in talk.stderr
    )
    assert "up to 0.5 s" in talk.stderr and "not found" in talk.stderr
    for quiet in (_agent_alone("--quiet"), _agent_alone(env={"SWARM_LOG_LEVEL": "warning"})):
        assert quiet.returncode == 3
        assert "waiting for world" not in quiet.stderr  # no info ...
        assert "WARNING" in quiet.stderr and "not found" in quiet.stderr  # ... the reason stays
    loud = _agent_alone("--log-level", "info", env={"SWARM_LOG_LEVEL": "error"})
    assert "waiting for world" in loud.stderr  # the option wins over the environment
    bad = _agent_alone(env={"SWARM_LOG_LEVEL": "loud"})
    assert bad.returncode == 2 and "SWARM_LOG_LEVEL" in bad.stderr


def test_json_lines_for_containers() -> None:
    for out in (_agent_alone("--log-format", "json"),
                _agent_alone(env={"SWARM_LOG_FORMAT": "json"})):  # fmt: skip
        lines = [json.loads(line) for line in out.stderr.splitlines()]  # every line is JSON
        assert {r["level"] for r in lines} == {"INFO", "WARNING"}
        assert {"time", "level", "logger", "pid", "message"} <= set(lines[0])
        assert lines[0]["time"].endswith("Z") and lines[0]["logger"] == "swarm.cli.agent"
        assert any("not found" in r["message"] for r in lines)


def test_an_image_map_without_a_resolution_is_a_loud_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = _swarm("plan", str(OPEN_MAP), "--start", "10,10", "--goal", "20,20")
    assert out.returncode == 0
    assert "WARNING" in out.stderr and "no resolution given" in out.stderr
    assert "240 x 240 m" in out.stderr and "--resolution" in out.stderr
    given = _swarm("plan", str(OPEN_MAP), "--start", "1,1", "--goal", "2,2", "--resolution", "0.1")
    assert given.returncode == 0 and given.stderr == ""
    # a ROS yaml beside the image is named as the other way out; a MovingAI .map is silent
    from swarm.core.maps import load_map

    (tmp_path / "m.png").write_bytes(OPEN_MAP.read_bytes())
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with caplog.at_level(logging.WARNING):
        load_map(tmp_path / "m.png")
        load_map(tmp_path / "m.png")  # once per file and process
        load_map(ROOT / "maps" / "den312d.map")
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 1 and "m.yaml beside it" in said[0], said
