"""The ``swarm`` command line: one entry point, one sub-command module each.

Every sub-command lives in ``swarm/cli/<name>.py`` and provides
``register(subparsers) -> None``, which adds its parser and sets ``func`` (a callable taking the
parsed ``argparse.Namespace`` and returning the exit status). Heavy imports stay inside ``func``
so that ``swarm --help`` is fast.

Exit status (``docs/contract.md``): 0 done, 1 internal failure, 2 bad input, 3 agent could not
arrive.
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import os
import signal
import sys
from collections.abc import Sequence
from importlib import import_module

from swarm.core.errors import EXIT_BAD_INPUT, EXIT_INTERNAL, InputError

COMMANDS = (
    "run",
    "demo",
    "world",
    "agent",
    "agent-host",
    "router",
    "plan",
    "view",
    "edit",
    "bench",
)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dipole-swarm")
    except PackageNotFoundError:  # a source tree that was never installed
        return "unknown (not installed)"


def _every_parser(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """``parser`` and all its sub-command parsers, depth first."""
    out = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):
                out.extend(_every_parser(child))
    return out


def build_parser() -> argparse.ArgumentParser:
    from swarm.cli.helptext import finish_help
    from swarm.cli.logs import add_logging_arguments

    parser = argparse.ArgumentParser(
        prog="swarm",
        description="Decentralised, dependable path planning for many robots (dipole flow field).",
        epilog="exit status: 0 done; 1 internal failure; 2 bad input (file, field and fix on "
        "stderr); 3 an agent could not arrive (swarm agent) or no path (swarm plan); 130 "
        "interrupted (Ctrl-C). `swarm COMMAND --help` for each command.",
    )
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s (dipole-swarm) {_version()}"
    )
    add_logging_arguments(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        try:
            module = import_module(f"swarm.cli.{name.replace('-', '_')}")
        except ModuleNotFoundError as exc:
            if exc.name != f"swarm.cli.{name.replace('-', '_')}":
                raise
            continue  # command not built yet
        module.register(sub)
    for child in _every_parser(parser)[1:]:
        add_logging_arguments(child)
    for each in _every_parser(parser):
        finish_help(each)
    return parser


def _stacks_on_sigusr1() -> None:
    """A process that seems hung says where it is: ``kill -USR1 PID`` prints the stack of each
    of its Python threads on its stderr, and it goes on."""
    if not hasattr(signal, "SIGUSR1"):
        return
    # a stderr without a file descriptor (main() called in-process, captured): no dump
    with contextlib.suppress(OSError, ValueError):
        faulthandler.register(signal.SIGUSR1, all_threads=True)


def main(argv: Sequence[str] | None = None) -> int:
    # One BLAS thread per process: a swarm is many small processes on few cores, and OpenBLAS
    # starting a thread pool per core in each costs every agent ~0.1 s of CPU at import.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    _stacks_on_sigusr1()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: 2 for a bad option, 0 for --help
        return int(exc.code or 0)
    try:
        from swarm.cli.logs import setup_logging

        setup_logging(args.log_level, args.quiet, args.log_format)
        return int(args.func(args))
    except InputError as exc:
        print(f"swarm {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:  # a run says where it stopped and what it wrote
        if str(exc):
            print(f"swarm {args.command}: {exc}", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal failure: say what, exit 1
        import traceback

        traceback.print_exc()
        print(f"swarm {args.command}: internal error: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
