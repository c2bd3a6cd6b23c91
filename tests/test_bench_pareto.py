"""``swarm bench pareto``: a sweep point per setting, the figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.bench import pareto
from swarm.cli import main as cli_main

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.timeout(300)
def test_one_point_per_setting_and_the_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(pareto.SWEEPS, "orca-ideal", ("radius_margin", (0.0, 0.3)))
    out = tmp_path / "p"
    code = cli_main(["bench", "pareto", "--scenarios", str(ROOT / "scenarios/circle8.toml"),
                     "--controllers", "orca-ideal", "--seeds", "1", "--out", str(out)])  # fmt: skip
    assert code == 0
    points = json.loads((out / "pareto.json").read_text())["points"]
    assert [(p["controller"], p["value"]) for p in points] == [
        ("orca-ideal", 0.0),
        ("orca-ideal", 0.3),
    ]
    # a 0.3 m margin on every radius keeps a gap of about 0.6 m and takes longer
    assert points[1]["min_separation"] > points[0]["min_separation"] + 0.4
    assert points[1]["makespan"] > points[0]["makespan"]
    assert (out / "pareto.png").stat().st_size > 0
