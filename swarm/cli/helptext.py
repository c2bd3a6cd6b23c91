"""The ``--help`` of every command, finished in one place: plain text, and every default stated.

Sub-command modules (``swarm/cli/*.py``, ``swarm/bench/*.py``) write their descriptions as
docstrings (reST markup, for the docs) and their option helps as short phrases with units.
:func:`finish_help` is applied by :func:`swarm.cli.build_parser` to every parser, so that a new
command or option gets the same treatment without anyone remembering it:

* reST markup becomes plain text (````x```` -> ``x``, ``:func:`a.b``` -> ``a.b``, ``**x**`` and
  ``*x*`` -> ``x``), in descriptions, epilogs and option helps;
* an option whose default is a value (not ``None``, not a flag) and whose help does not show it
  gets `` (default X)`` appended; an option without help gets ``default X`` as its help.

``tests/test_cli_help.py`` renders every ``--help`` and checks both, and the units.
"""

from __future__ import annotations

import argparse
import re

__all__ = ["RESOLUTION_HELP", "controller_help", "finish_help", "plain_text", "shows_default"]

RESOLUTION_HELP = (
    "map resolution [m/cell] of an image or MovingAI .map (a ROS .yaml sets its own; default 1, "
    "which for an image is logged as a warning: 1 pixel = 1 m is rarely meant)"
)


def controller_help(default: str) -> str:
    """The help of a ``--controller`` option: what it does when omitted, and every name."""
    from swarm.control.registry import available_controllers

    return f"controller: {', '.join(available_controllers())} (default: {default})"


_ROLE = re.compile(r":(?:func|class|data|mod|meth|attr|obj|exc|const):`~?([^`]+)`")
_LITERAL = re.compile(r"``(.+?)``")
_STRONG = re.compile(r"\*\*(.+?)\*\*")
_EMPHASIS = re.compile(r"(?<![\w*])\*(?=\S)([^*\n]+?)(?<=\S)\*(?![\w*])")


def plain_text(text: str) -> str:
    """``text`` with its reST markup removed (module docstring); bullets (``* item``) stay."""
    text = _ROLE.sub(r"\1", text)
    text = _LITERAL.sub(r"\1", text)
    text = _STRONG.sub(r"\1", text)
    return _EMPHASIS.sub(r"\1", text)


def _default_text(default: object) -> str:
    if isinstance(default, list | tuple):
        return " ".join(_default_text(v) for v in default)
    if isinstance(default, float):
        return f"{default:g}"
    return str(default)


def shows_default(action: argparse.Action) -> bool:
    """Whether the help of ``action`` states its default (or it has none worth stating)."""
    d = action.default
    if d is None or d is argparse.SUPPRESS or isinstance(d, bool) or d == []:
        return True
    if action.help is argparse.SUPPRESS:
        return True
    h = action.help or ""
    text = _default_text(d)
    spaced = text.replace(" ", ", ")
    return "%(default)" in h or text in h or spaced in h or str(d) in h


def finish_help(parser: argparse.ArgumentParser) -> None:
    """Make ``parser``'s help plain text with every default stated (module docstring)."""
    if parser.description:
        parser.description = plain_text(parser.description)
    if parser.epilog:
        parser.epilog = plain_text(parser.epilog)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:  # the one-line help of each sub-command
                choice.help = plain_text(choice.help or "")
            continue
        if action.help is argparse.SUPPRESS:
            continue
        if action.help:
            action.help = plain_text(action.help)
        if not shows_default(action):
            shown = _default_text(action.default).replace("%", "%%")
            action.help = f"{action.help} (default {shown})" if action.help else f"default {shown}"
