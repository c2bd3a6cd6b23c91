"""Colours shared by every view of a run: the replay, the live view, the Foxglove scene.

One colour per agent status (``docs/contract.md``: running, arrived, failed, lost, ...), so that a
disc means the same in ``replay.html``, in ``swarm view`` and in Foxglove.
"""

from __future__ import annotations

__all__ = ["CONTACT_COLOUR", "STATUS_COLOURS", "rgba"]

STATUS_COLOURS: dict[str, str] = {
    "running": "#1f77b4",  # blue: driving
    "arrived": "#2ca02c",  # green
    "failed": "#ff7f0e",  # orange: killed on purpose (fail_at)
    "lost": "#d62728",  # red: its process died or went silent
    "no_path": "#9467bd",  # purple
    "timeout": "#7f7f7f",  # grey: still driving when the run ended
    "refused": "#8c564b",  # brown: the world refused its spawn
    "parked": "#adb5bd",  # light grey: a parked body whose status the live view never heard
}
"""Status -> colour (``#rrggbb``)."""

CONTACT_COLOUR = "#e41a1c"
"""Where a contact began."""


def rgba(hex_colour: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """``#rrggbb`` as ``(r, g, b, a)`` in [0, 1]."""
    h = hex_colour.lstrip("#")
    return (int(h[0:2], 16) / 255, int(h[2:4], 16) / 255, int(h[4:6], 16) / 255, alpha)
