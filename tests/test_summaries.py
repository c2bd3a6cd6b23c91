"""What a user reads after a run: the verdict says why a run is not a success, units in the
table headers, long reasons below the table, a legend in the figure, the served world's report
names the controllers its agents ran, a realtime run says how it kept time."""

from __future__ import annotations

from typing import Any

import numpy as np
from conftest import OPEN_MAP
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from rich.console import Console
from test_plotting import _grid
from test_plotting import _record as _plot_record
from test_report import _record

from swarm.agent.process import AgentConfig, AgentProcess
from swarm.core.errors import EXIT_OK
from swarm.core.maps import load_map
from swarm.results.plotting import plot_run
from swarm.results.report import report_dict, summary_table, timeliness, verdict
from swarm.transport.inproc import InProcBus
from world.process import WorldConfig, WorldProcess


def _text(rep: dict[str, Any], width: int = 100) -> str:
    console = Console(record=True, width=width)
    console.print(summary_table(rep))
    return console.export_text()


def test_the_verdict_says_why_a_run_is_not_a_success() -> None:
    rep = report_dict(_record())
    assert verdict(rep) == "success"  # a3 was made to fail: that is not a failure
    rep |= {"success": False, "collisions": {"agent_agent": 3, "agent_obstacle": 2}}
    assert verdict(rep) == "no success: 5 contacts (3 agent-agent, 2 agent-obstacle)"
    rep["agents"][1] |= {"status": "timeout", "reason": "time limit"}
    rep["collisions"] = {"agent_agent": 1, "agent_obstacle": 0}
    assert verdict(rep) == (
        "no success: 1 contact (1 agent-agent); 1 of 2 agents did not arrive (a2 timeout)"
    )
    rep |= {"complete": False, "incomplete_reason": "the world process was killed by SIGKILL"}
    assert verdict(rep).endswith("; incomplete: the world process was killed by SIGKILL")


def test_the_table_has_units_and_long_reasons_go_below_it() -> None:
    rep = report_dict(_record())
    long = "no path from (19.0, 9.0) to (1.0, 11.0) on maps/paper_fig2.png for radius 0.3 m " * 2
    rep["agents"][1] |= {"status": "no_path", "reason": long.strip()}
    rep["success"] = False
    text = _text(rep)
    for header in ("time to goal [s]", "driven [m]", "planned [m]", "contacts"):
        assert header in text, text  # rich markup would eat "[s]": escaped
    table, _, below = text.partition("└")
    assert "no path from" not in table  # not wrapped in a cell ...
    assert "no success: 1 of 2 agents did not arrive (a2 no_path)" in below
    assert "a2 (no_path): no path from (19.0, 9.0)" in below  # ... but one line below
    assert "a3 (failed): fail_at 0.3 s" in below
    assert "success" in _text(report_dict(_record())).split("└")[1]


def test_the_figure_has_a_legend() -> None:
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    plot_run(ax, _grid(), _plot_record("flow"))
    legend = ax.get_legend()
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["planned path", "driven", "start", "goal", "body at the end", "contact began"]


def test_a_served_world_names_the_controllers_its_agents_ran() -> None:
    t = [0.0]
    bus = InProcBus()
    cfg = WorldConfig(load_map(OPEN_MAP, resolution=0.1), name="srv", mode="realtime",
                      time_limit=None, end_when_done=False)  # fmt: skip
    world = WorldProcess(cfg, bus.endpoint(), clock=lambda: t[0])
    agents = [
        AgentProcess(AgentConfig("f", (3.0, 3.0), (4.0, 3.0), controller="flow", world="srv"),
                     bus.endpoint(), clock=lambda: t[0]),
        AgentProcess(AgentConfig("d", (3.0, 6.0), (4.0, 6.0), world="srv"), bus.endpoint(),
                     clock=lambda: t[0]),
    ]  # fmt: skip
    try:
        codes: dict[str, int | None] = {}
        while len(codes) < 2 and t[0] < 60:
            world.poll()
            for a in agents:
                if a.config.id not in codes and (code := a.poll()) is not None:
                    codes[a.config.id] = code
            t[0] += 0.01
        assert codes == {"f": EXIT_OK, "d": EXIT_OK}
        rec = world.record()
        assert rec.extra["controllers"] == {"f": "flow", "d": "dipole-flow"}
        assert rec.controller == "dipole-flow, flow"  # not "" as before
        assert np.isfinite(rec.sim_time)
    finally:
        for a in agents:
            a.close()
        world.close()


def test_a_realtime_run_says_how_it_kept_time_and_when_the_machine_was_overloaded() -> None:
    rep = report_dict(_record())
    assert timeliness(rep) is None  # lockstep: the world waits, nothing to say
    counts = {"ticks_answered": {"fraction": 0.99}, "world_ticks": 800, "world_late_ticks": 3,
              "latency_ms": {"median": 9.0, "p99": 31.0, "count": 7900}}  # fmt: skip
    rep |= {"mode": "realtime", "extra": dict(rep["extra"]) | counts}
    said = timeliness(rep)
    assert said == ("realtime: 99% of the ticks answered in time (p99 31 ms); the world late on "
                    "3 of its 800 ticks", False)  # fmt: skip
    assert said[0] in _text(rep, width=200).split("└")[1]
    rep["extra"] |= {"ticks_answered": {"fraction": 0.45}, "world_late_ticks": 176,
                     "link_flaps": 100}  # fmt: skip
    text, overloaded = timeliness(rep) or ("", False)
    assert overloaded and "45% of the ticks" in text and "176 of its 800" in text
    assert "100 tokens went and came back" in text and "--agents-per-process" in text
    rep["extra"] |= {"ticks_answered": {"fraction": 0.99}, "world_late_ticks": 41}
    assert (timeliness(rep) or ("", False))[1]  # the world itself late on 1 tick in 20
