"""Every ``--help``: plain text, every default stated, units on every number, the controller
names listed, ``swarm --version``. Rendered from the real parsers, as a user sees them."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

import pytest

from swarm.cli import _every_parser, build_parser
from swarm.cli.helptext import plain_text, shows_default
from swarm.control.registry import available_controllers

PARSERS = _every_parser(build_parser())
MARKUP = re.compile(r"``|:(func|class|data|mod|meth|attr):`|\*\*\w")
UNIT = re.compile(r"\[[^\]]+\]|probability|seconds|\bS s\b")


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if a.option_strings and a.help is not argparse.SUPPRESS]


@pytest.mark.parametrize("parser", PARSERS, ids=[p.prog for p in PARSERS])
def test_help_is_plain_text_and_states_defaults_and_units(parser: argparse.ArgumentParser) -> None:
    text = parser.format_help()
    assert not MARKUP.search(text), (parser.prog, MARKUP.search(text))
    for action in _options(parser):
        name = "/".join(action.option_strings)
        assert shows_default(action), (parser.prog, name, action.help)
        if action.type is float:
            assert UNIT.search(action.help or ""), (parser.prog, name, "no unit", action.help)
        if action.dest == "controller":  # every name the registry knows
            assert all(c in (action.help or "") for c in available_controllers()), action.help


def test_plain_text_removes_rest_markup_and_keeps_bullets() -> None:
    assert plain_text("see :func:`swarm.runtime.run.run_scenario`") == (
        "see swarm.runtime.run.run_scenario"
    )
    assert plain_text("``--queries`` of **every** map, *as processes*") == (
        "--queries of every map, as processes"
    )
    assert (
        plain_text("* latency [ms]\n* CPU [% of one core]")
        == "* latency [ms]\n* CPU [% of one core]"
    )
    assert plain_text("N x M runs, 2 * r apart") == "N x M runs, 2 * r apart"


def test_version() -> None:
    from importlib.metadata import version

    out = subprocess.run([sys.executable, "-m", "swarm", "--version"], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0
    assert out.stdout.strip() == f"swarm (dipole-swarm) {version('dipole-swarm')}"
