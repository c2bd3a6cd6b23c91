"""The layers hold: the import contracts of pyproject.toml, and what an agent process loads."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# An agent's whole life up to its first command, in a fresh interpreter, for one controller: the
# script answers the spawn and map queries and publishes a state as a world would (over the
# in-process bus, so that nothing of the world package is needed), then reports which modules the
# agent loaded.
_AGENT_LIFE = r"""
import json, sys
import numpy as np
from swarm.agent.process import AgentConfig, AgentProcess
from swarm.core.grid import OccupancyGrid
from swarm.transport.inproc import InProcBus
from swarm.wire import keys, messages as m

controller = sys.argv[1]
bus = InProcBus()
world = bus.endpoint()
spawn = world.serve(keys.spawn_key("w"))
maps = world.serve(keys.map_key("w"))
cmds = world.subscribe(keys.cmd_wildcard("w"))
grid = OccupancyGrid(np.zeros((40, 60), dtype=bool), resolution=0.1, source="open")
agent = AgentProcess(AgentConfig("a1", (1.0, 2.0), (5.0, 2.0), world="w"), bus.endpoint())
answered = []
for _ in range(20):
    agent.poll()
    for q in spawn.drain():
        reply = m.SpawnReply("a1", True, controller=controller)
        q.reply(m.encode(reply))
    for q in maps.drain():
        q.reply(m.encode(m.MapData.from_grid(grid)))
    st = m.State(0, 0.0, ("a1", "b1"), [[1.0, 2.0], [3.0, 2.5]], [[0, 0], [0, 0]], [0.3, 0.3],
                 [m.FLAG_ACTIVE, m.FLAG_ACTIVE])
    world.publish(keys.state_key("w"), m.encode(st))
    answered += [m.decode(c.payload) for c in cmds.drain()]
    if answered:
        break
from swarm.core.native import backend
heavy = {"pymunk", "world", "matplotlib", "PIL"}
if backend() == "native":  # the native kernels: no numba, no LLVM, no scipy in an agent
    heavy |= {"numba", "llvmlite", "scipy"}
loaded = sorted({n.split(".")[0] for n in sys.modules} & heavy)
print(json.dumps({"commands": len(answered), "loaded": loaded, "backend": backend(),
                  "controller": type(agent._controller).__name__}))
"""


@pytest.mark.parametrize("controller", ["dipole-flow", "dipole-flow-paper", "flow", "orca"])
def test_an_agent_loads_neither_the_world_nor_pymunk(controller: str) -> None:
    """With the native build (``make .venv`` builds it), not numba or scipy either."""
    from swarm.runtime.native_build import build_native

    assert build_native() is not None, "the native kernels could not be built"
    out = subprocess.run(
        [sys.executable, "-c", _AGENT_LIFE, controller],
        capture_output=True, text=True, cwd=ROOT, timeout=120, check=True,
    )  # fmt: skip
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["commands"] >= 1, out.stderr  # it planned, made its controller and answered
    assert got["backend"] == "native"
    assert got["loaded"] == [], f"{controller}: the agent loaded {got['loaded']}"


def test_import_contracts_hold() -> None:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("import-linter is not installed (it comes with the dev extra)")
    out = subprocess.run([exe], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:]
    assert "broken" in out.stdout and "0 broken" in out.stdout


def test_no_module_is_over_650_lines() -> None:
    long = {
        str(p.relative_to(ROOT)): n
        for pkg in ("swarm", "world")
        for p in (ROOT / pkg).rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 650
    }
    assert long == {}
