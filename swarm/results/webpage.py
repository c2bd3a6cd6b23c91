"""Self-contained web pages of a swarm: the shared drawing (``swarm/results/web/``) inlined.

``replay.html`` (:mod:`swarm.results.replay`) and the page of ``swarm view`` (:mod:`swarm.view`)
are one HTML file each, with the stylesheet, the scripts and (for the replay) the data inlined:
nothing is fetched from the network and the replay opens from disk. The drawing itself is
``web/view.js`` (canvas: map, planned paths, trails, discs coloured by status, contacts).
"""

from __future__ import annotations

import base64
import io
import json
from importlib import resources

import numpy as np

from swarm.core.grid import OccupancyGrid

__all__ = ["asset", "map_info", "render_page"]


def asset(name: str) -> str:
    """The text of ``swarm/results/web/<name>``."""
    return resources.files("swarm.results").joinpath("web", name).read_text(encoding="utf-8")


def map_info(grid: OccupancyGrid) -> dict[str, object]:
    """The map for the page: ``png`` (a data URL, one pixel per cell, blocked black, the image's
    top row the map's top), ``x0``, ``y0`` (its lower-left corner) and ``w``, ``h`` [m]."""
    from PIL import Image

    img = np.where(grid.occupied[::-1], 0, 255).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img, mode="L").save(buf, format="PNG", optimize=True)
    x0, x1, y0, y1 = grid.extent
    return {
        "png": "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii"),
        "x0": x0,
        "y0": y0,
        "w": x1 - x0,
        "h": y1 - y0,
    }


def _json_for_script(data: object) -> str:
    """``data`` as JSON that is safe inside ``<script>`` (no ``</`` sequence)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def render_page(template: str, title: str, scripts: list[str], data: object = None) -> str:
    """The page ``web/<template>`` with ``title``, the stylesheet, the scripts ``web/<name>``
    in order and ``data`` (JSON) inlined."""
    from html import escape

    page = asset(template)
    js = "\n".join(asset(name) for name in scripts)
    return (
        page.replace("{{TITLE}}", escape(title))
        .replace("{{CSS}}", asset("view.css"))
        .replace("{{DATA}}", _json_for_script(data) if data is not None else "null")
        .replace("{{SCRIPTS}}", js.replace("</script", "<\\/script"))
    )
