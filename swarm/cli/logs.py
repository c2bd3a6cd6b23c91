"""What the processes say while they run: the standard :mod:`logging` set up once per command.

Every module logs through its own ``logging.getLogger(__name__)``; only this module configures
handlers, so the library stays silent unless a program sets logging up (Python's last-resort
handler still shows warnings). The ``swarm`` command calls :func:`setup_logging` before running
a sub-command.

Levels (``debug``, ``info``, ``warning``, ``error``), resolved in this order, first match wins:

1. ``--log-level LEVEL`` (on ``swarm`` or on any sub-command),
2. ``--quiet`` (= ``warning``: only problems; the command's own output, tables, paths, the
   reason an agent did not arrive, is still printed),
3. ``SWARM_LOG_LEVEL`` from the environment,
4. ``info``.

The project's loggers (``swarm.*``, ``world.*``) log at that level; other libraries' loggers
only from ``warning`` on. Format: ``--log-format text|json`` or ``SWARM_LOG_FORMAT`` (``text``):
``text`` is one line ``HH:MM:SS.mmm LEVEL logger: message``; ``json`` is one JSON object per
line (``time`` ISO 8601 UTC, ``level``, ``logger``, ``pid``, ``message``, ``exc`` when there is
a traceback) for containers and log collectors. Everything goes to stderr, so stdout keeps only
a command's results.

The child processes of ``swarm run`` (world and agents, whose output goes to the run folder's
``logs/``) inherit the environment: an explicit ``--log-level`` and the format are exported to
them as ``SWARM_LOG_LEVEL`` and ``SWARM_LOG_FORMAT``; ``--quiet`` quiets only the terminal, so
the files in ``logs/`` still hold every ``info`` line.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from typing import Any, TextIO

__all__ = [
    "LEVELS",
    "LOG_FORMATS",
    "JsonFormatter",
    "add_logging_arguments",
    "resolve_level",
    "setup_logging",
]

LEVELS = ("debug", "info", "warning", "error")
"""The accepted ``--log-level`` / ``SWARM_LOG_LEVEL`` values."""
LOG_FORMATS = ("text", "json")
"""The accepted ``--log-format`` / ``SWARM_LOG_FORMAT`` values."""
DEFAULT_LEVEL = "info"
PROJECT_LOGGERS = ("swarm", "world")


def add_logging_arguments(parser: argparse.ArgumentParser, *, top: bool = False) -> None:
    """Add ``--log-level``, ``--quiet`` and ``--log-format`` to ``parser``. On a sub-command
    (``top=False``) their defaults are suppressed, so a value given before the sub-command
    (``swarm --quiet run ...``) is not overwritten by the sub-command's default."""
    default: Any = None if top else argparse.SUPPRESS
    g = parser.add_argument_group("logging (environment: SWARM_LOG_LEVEL, SWARM_LOG_FORMAT)")
    g.add_argument(
        "--log-level",
        choices=LEVELS,
        type=str.lower,
        default=default,
        help="how much the processes say on stderr (default info, or SWARM_LOG_LEVEL); "
        "wins over --quiet",
    )
    g.add_argument(
        "--quiet",
        "-q",
        action="store_true",
        default=False if top else argparse.SUPPRESS,
        help="only warnings and errors on stderr (the results are still printed)",
    )
    g.add_argument(
        "--log-format",
        choices=LOG_FORMATS,
        default=default,
        help="text lines (default, or SWARM_LOG_FORMAT) or one JSON object per line",
    )


def resolve_level(
    log_level: str | None, quiet: bool, environ: dict[str, str] | os._Environ[str] | None = None
) -> str:
    """The level by the rule of the module docstring. A bad ``SWARM_LOG_LEVEL`` raises
    :class:`~swarm.core.errors.InputError` (exit 2) naming the variable."""
    if log_level:
        return log_level.lower()
    if quiet:
        return "warning"
    env = os.environ if environ is None else environ
    raw = (env.get("SWARM_LOG_LEVEL") or "").strip().lower()
    if not raw:
        return DEFAULT_LEVEL
    if raw not in LEVELS:
        from swarm.core.errors import InputError

        raise InputError(
            f"unknown log level {raw!r}",
            field="SWARM_LOG_LEVEL",
            fix=f"use one of {', '.join(LEVELS)}",
        )
    return raw


def _resolve_format(log_format: str | None) -> str:
    if log_format:
        return log_format
    raw = (os.environ.get("SWARM_LOG_FORMAT") or "").strip().lower()
    if not raw:
        return "text"
    if raw not in LOG_FORMATS:
        from swarm.core.errors import InputError

        raise InputError(
            f"unknown log format {raw!r}",
            field="SWARM_LOG_FORMAT",
            fix=f"use one of {', '.join(LOG_FORMATS)}",
        )
    return raw


class _StderrHandler(logging.StreamHandler[TextIO]):
    """A handler that writes to whatever ``sys.stderr`` is at the time of each record (a
    progress bar that redirects stderr, pytest's capture), not the one of its creation."""

    @property
    def stream(self) -> TextIO:
        return sys.stderr

    @stream.setter
    def stream(self, value: TextIO) -> None:
        pass


class TextFormatter(logging.Formatter):
    """``HH:MM:SS.mmm LEVEL logger: message``."""

    def __init__(self) -> None:
        super().__init__("%(asctime)s.%(msecs)03d %(levelname)s %(name)s: %(message)s", "%H:%M:%S")


class JsonFormatter(logging.Formatter):
    """One JSON object per record: ``time`` (ISO 8601 UTC, ms), ``level``, ``logger``, ``pid``,
    ``message`` and ``exc`` (the traceback, when there is one)."""

    def format(self, record: logging.LogRecord) -> str:
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
        out: dict[str, Any] = {
            "time": f"{stamp}.{int(record.msecs):03d}Z",
            "level": record.levelname,
            "logger": record.name,
            "pid": record.process,
            "message": record.getMessage(),
        }
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, ensure_ascii=False)


def setup_logging(
    log_level: str | None = None, quiet: bool = False, log_format: str | None = None
) -> str:
    """Configure the root logger once for this process (replacing any handler set before);
    returns the level used. Exports an explicit ``log_level`` and the format to the
    environment of child processes (module docstring)."""
    level = resolve_level(log_level, quiet)
    fmt = _resolve_format(log_format)
    handler = _StderrHandler()
    handler.setFormatter(JsonFormatter() if fmt == "json" else TextFormatter())
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(logging.WARNING)  # other libraries: only their warnings
    for name in PROJECT_LOGGERS:
        logging.getLogger(name).setLevel(level.upper())
    if log_level:
        os.environ["SWARM_LOG_LEVEL"] = level
    os.environ["SWARM_LOG_FORMAT"] = fmt
    logging.captureWarnings(True)
    return level
