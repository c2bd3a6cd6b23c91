"""The one library function that runs a scenario: :func:`run_scenario`.

``swarm run``, ``swarm demo`` and every benchmark go through it, so a benchmark measures exactly
what a user runs. Two transports:

* ``"zenoh"`` (default): a world process plus one OS process per agent over Zenoh on this host
  (:func:`swarm.runtime.launcher.launch`); the world process reads the scenario's TOML file
  again, so the scenario must come from a file (its controller is passed on by name).
* ``"inproc"``: the same world and agent code in this process over the in-memory bus
  (:func:`swarm.runtime.inproc.run_inproc`); any :class:`~swarm.scenario.spec.Scenario`,
  also one made in Python (:func:`swarm.scenario.spec.make_scenario`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm.core.errors import InputError
from swarm.results.record import RunRecord
from swarm.scenario.spec import Scenario

__all__ = ["TRANSPORTS", "RunInterrupted", "RunResult", "default_run_folder", "run_scenario"]

TRANSPORTS = ("zenoh", "inproc")
"""``--transport``: real processes over Zenoh, or everything in this process."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C or SIGTERM after its processes were ended: ``time`` [s,
    simulated] it had reached, ``folder`` the run folder written up to then (``None`` when
    nothing was written); ``record`` the record so far of an in-process run."""

    def __init__(self, time: float, folder: Path | None, record: RunRecord | None = None) -> None:
        super().__init__(time, folder)
        self.time = time
        self.folder = folder
        self.record = record

    def __str__(self) -> str:
        where = f"partial run folder: {self.folder}" if self.folder else "no run folder written"
        return f"interrupted at t = {self.time:.1f} s; {where}"


@dataclass
class RunResult:
    """What :func:`run_scenario` produced: the run folder (``None`` when nothing was written),
    the report (the content of ``report.json``) and the record (loaded from the folder on first
    use after a process run)."""

    folder: Path | None
    report: dict[str, Any]
    _record: RunRecord | None = field(default=None, repr=False)

    @property
    def record(self) -> RunRecord:
        """The :class:`~swarm.results.record.RunRecord` of the run."""
        if self._record is None:
            from swarm.results.folder import load_record

            assert self.folder is not None
            self._record = load_record(self.folder)
        return self._record


def default_run_folder(scenario: Scenario) -> Path:
    """``runs/<scenario name>-<local time>``."""
    return Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"


def run_scenario(
    scenario: Scenario,
    *,
    out: Path | None = None,
    seed: int = 0,
    transport: str = "zenoh",
    progress: bool = True,
    compensation: bool = True,
    write: bool = True,
    plot: bool = True,
    video: bool = False,
) -> RunResult:
    """Run ``scenario`` (overrides already applied) to its end.

    Args:
        scenario: what to run.
        out: the run folder (default :func:`default_run_folder`).
        seed: the run's seed (the impairment's, ORCA's nudge; lockstep runs are deterministic).
        transport: ``"zenoh"`` or ``"inproc"`` (module docstring).
        progress: a progress bar on a terminal (process runs).
        compensation: agents compensate the age of their data (off only for the fault bench).
        write: write the run folder (in-process runs only; a process run always writes it).
        plot: draw ``trajectories.png`` in the folder (in-process runs only; the world process
            always draws it).
        video: also write ``trajectories.gif`` (and ``.mp4`` with imageio-ffmpeg).

    Raises:
        InputError: an unknown transport, or a process run of a scenario without a file.
        RuntimeError: the world process failed.
    """
    if transport not in TRANSPORTS:
        raise InputError(
            f"unknown transport {transport!r}",
            field="--transport",
            fix=f"use one of {', '.join(TRANSPORTS)}",
        )
    folder = Path(out) if out is not None else default_run_folder(scenario)
    if transport == "inproc":
        from swarm.results.folder import write_run_folder
        from swarm.results.report import annotate_from_scenario, load_report, report_dict
        from swarm.runtime.inproc import run_inproc

        try:
            record = run_inproc(scenario, seed=seed, compensation=compensation)
        except RunInterrupted as exc:  # write what there is, then pass the interruption on
            if write and exc.record is not None:
                annotate_from_scenario(exc.record, scenario)
                write_run_folder(folder, exc.record, scenario.load_grid(), plot=plot)
                exc.folder = folder
            raise
        annotate_from_scenario(record, scenario)
        if not write:
            return RunResult(None, report_dict(record), record)
        write_run_folder(folder, record, scenario.load_grid(), plot=plot, video=video)
        return RunResult(folder, load_report(folder), record)
    if not scenario.source.is_file():
        raise InputError(
            f"scenario {scenario.name!r} has no file, so it cannot run as processes",
            field="--transport",
            fix="run it with transport 'inproc', or write it to a .toml file",
        )
    from swarm.runtime.launcher import LaunchOptions, launch

    report = launch(
        scenario,
        LaunchOptions(
            out=folder,
            seed=seed,
            controller=scenario.controller.name,
            progress=progress,
            compensation=compensation,
            video=video,
        ),
    )
    return RunResult(folder, report)
