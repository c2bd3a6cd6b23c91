"""Child processes that end when their launcher dies, however it dies.

``swarm run`` ends its children itself when it ends normally, on Ctrl-C or SIGTERM
(:class:`swarm.runtime.launcher.Children`). A launcher killed by SIGKILL (``kill -9``, the OOM
killer) runs no code at all, so the children are told by the kernel instead: on Linux each child
asks, between ``fork`` and ``exec``, for SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)``;
the setting survives ``exec`` of a program that is not set-user-ID). If the parent is already
gone by then, the child exits at once. The kernel sends the signal when the *thread* that started
the child ends: the launcher starts its children from the thread that runs the scenario, which
lives as long as the run.

Elsewhere (no ``prctl``) :func:`parent_death_hook` returns ``None`` and children outlive a killed
launcher, as any process does.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Callable

__all__ = ["PR_SET_PDEATHSIG", "parent_death_hook"]

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def parent_death_hook(sig: int = signal.SIGKILL) -> Callable[[], None] | None:
    """A ``preexec_fn`` for :class:`subprocess.Popen` that makes the child receive ``sig`` when
    the calling process dies, or ``None`` where the kernel has no such request (not Linux).

    Everything is looked up here, in the parent: the hook itself only calls ``prctl`` and
    ``getppid`` (no import, no allocation to speak of), which is what may run between ``fork``
    and ``exec`` in a process with threads."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl  # this process's own libc
    except (OSError, AttributeError):
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    parent = os.getpid()
    getppid = os.getppid
    exit_now = os._exit

    def hook() -> None:
        if prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0) != 0:
            return  # no lifeline: the child still runs, as it would without this hook
        if getppid() != parent:  # the launcher died before the request took effect
            exit_now(1)

    return hook
