"""Map files -> :class:`~swarm.core.grid.OccupancyGrid`.

One validating loader, :func:`load_map`, chooses the format by the file suffix:

* **Images** (``.png``, ``.pgm``, ``.pbm``, ``.bmp``, ... anything Pillow reads): white is free,
  black is an obstacle. The intensity of a pixel is the mean of its colour channels scaled to
  ``[0, 1]`` (16-bit images are scaled by 65535); a pixel with an alpha channel is first
  composited onto a *white* background, so a fully transparent pixel is **free**. A pixel is
  occupied when its intensity is **below 50 %** (8-bit: value <= 127 occupied, >= 128 free).
  ``resolution`` defaults to 1.0 m/cell and ``origin`` to ``(0, 0)``.
* **ROS map_server YAML** (``.yaml``, ``.yml``): ``image`` (relative to the yaml file),
  ``resolution``, ``origin: [x, y, yaw]`` (yaw must be 0: rotated maps are not supported),
  optional ``negate`` (default 0), ``occupied_thresh`` (default 0.65), ``free_thresh``
  (default 0.196) and ``mode`` (``trinary`` default, ``scale`` or ``raw``). The pixel semantics are
  map_server's: the shade ``v`` is the mean of the colour channels (in ``trinary`` mode an alpha
  channel is averaged in as one more channel, as map_server does), ``p = (255 - v) / 255``
  (``v / 255`` when ``negate``), a cell is occupied when ``p > occupied_thresh`` and free when
  ``p < free_thresh``. Everything else is *unknown*, and **unknown counts as occupied** (a robot
  must not plan through space nobody has seen). In ``scale`` mode a pixel that is not fully
  opaque is unknown; in ``raw`` mode the shade itself is the occupancy in percent (``p = v/100``,
  values above 100 unknown). Unknown keys are rejected with a did-you-mean hint, and
  ``resolution`` / ``origin`` must not be passed to :func:`load_map` (the yaml has its own).
* **MovingAI** ``.map``: header ``type octile``, ``height H``, ``width W``, ``map``, then ``H`` rows
  of ``W`` characters; a cell is free iff its character is one of ``.GS``. LF and CRLF line
  endings are accepted. MovingAI cell (column ``c``, row ``r``), row 0 at the top, becomes
  ``occupied[H - 1 - r, c]``; with ``resolution=1`` and no origin it is the square
  ``[c, c+1] x [H-r-1, H-r]`` (``docs/contract.md``). ``resolution`` defaults to 1.0 m/cell.

Every failure raises :class:`~swarm.core.grid.MapError` (an
:class:`~swarm.core.errors.InputError`) whose message names the file, the field where there is
one, and the problem. A map without a single free cell is an error.

Pure: numpy, Pillow and PyYAML only.
"""

from __future__ import annotations

import difflib
import logging
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError

from swarm.core.grid import MapError, OccupancyGrid

__all__ = [
    "IMAGE_THRESHOLD",
    "ROS_YAML_KEYS",
    "SUPPORTED_SUFFIXES",
    "load_map",
    "save_map_png",
]

IMAGE_THRESHOLD = 0.5
"""A plain image pixel is occupied when its intensity (0 black .. 1 white) is below this."""

ROS_YAML_KEYS = (
    "image",
    "resolution",
    "origin",
    "negate",
    "occupied_thresh",
    "free_thresh",
    "mode",
)
"""The keys of a ROS map_server map yaml; any other key is an error."""

_ROS_MODES = ("trinary", "scale", "raw")
_MOVINGAI_FREE = frozenset(".GS")
_MOVINGAI_CHARS = frozenset(".G@OTSW")
_YAML_SUFFIXES = (".yaml", ".yml")
_PRIMARY_IMAGE_SUFFIXES = (".png", ".pgm", ".pbm", ".ppm", ".bmp", ".tif", ".tiff", ".gif")

SUPPORTED_SUFFIXES = (".map", *_YAML_SUFFIXES, *_PRIMARY_IMAGE_SUFFIXES)
"""The main supported suffixes; any other image suffix Pillow registers is accepted as well."""


_warned: set[str] = set()


def _warn_no_resolution(p: Path, grid: OccupancyGrid) -> None:
    """An image says nothing about its scale: 1 m per pixel is almost never meant (a 240 px
    image becomes 240 m). Warn loudly, once per file and process, with the fix."""
    key = str(p.resolve())
    if key in _warned:
        return
    _warned.add(key)
    beside = [y.name for y in (p.with_suffix(".yaml"), p.with_suffix(".yml")) if y.is_file()]
    also = f"; or load {beside[0]} beside it, which sets one" if beside else ""
    logging.getLogger(__name__).warning(
        f"{p}: no resolution given for an image map, so 1 pixel = 1 m and the map is "
        f"{grid.width:g} x {grid.height:g} m; give one (--resolution R, or [map] resolution = R "
        f"in a scenario, R in m/pixel){also}"
    )


# --------------------------------------------------------------------------------- public API
def load_map(
    path: str | os.PathLike[str],
    resolution: float | None = None,
    origin: tuple[float, float] | None = None,
) -> OccupancyGrid:
    """Load a map file as an occupancy grid in the world frame.

    Args:
        path: the map file: an image, a ROS map_server ``.yaml`` or a MovingAI ``.map``.
        resolution: cell edge [m/cell] for images and ``.map`` files; default 1.0 (the
            MovingAI convention; for an image a warning is logged, since an image has no scale
            of its own). Must not be given for a ``.yaml`` (it has its own).
        origin: world position [m] of the lower-left corner of the map for images and ``.map``
            files; default ``(0, 0)``. Must not be given for a ``.yaml``.

    Returns:
        The grid, ``occupied[iy, ix]`` with row 0 at the bottom (y up), ``source`` = ``path``.

    Raises:
        MapError: the file is missing, unreadable or malformed, the suffix is unknown, an
            argument or field is invalid, or the map has no free cell.
    """
    p = Path(path)
    name = str(path)
    suffix = p.suffix.lower()
    if suffix in _YAML_SUFFIXES:
        for arg, value in (("resolution", resolution), ("origin", origin)):
            if value is not None:
                raise MapError(
                    f"the yaml has its own {arg}; remove `{arg}`",
                    file=name,
                    field=arg,
                    fix="set it in the yaml file instead",
                )
        grid = _load_ros_yaml(p, name)
    elif suffix == ".map":
        occupied = _read_movingai(p, name)
        grid = _make_grid(
            occupied, _check_resolution(resolution, name), _check_origin(origin, name), name
        )
    elif suffix in _image_suffixes():
        occupied = _read_plain_image(p, name)
        grid = _make_grid(
            occupied, _check_resolution(resolution, name), _check_origin(origin, name), name
        )
        if resolution is None:
            _warn_no_resolution(p, grid)
    else:
        raise MapError(
            f"unknown map suffix {p.suffix!r}",
            file=name,
            fix="supported: .map (MovingAI), .yaml/.yml (ROS map_server), images "
            + " ".join(_PRIMARY_IMAGE_SUFFIXES)
            + " and other image formats Pillow reads",
        )
    if bool(grid.occupied.all()):
        raise MapError("the map has no free cell", file=name, fix="check the colours/threshold")
    return grid


def save_map_png(grid: OccupancyGrid, path: str | os.PathLike[str]) -> None:
    """Write ``grid`` as an 8-bit grayscale PNG: free 255 (white), occupied 0 (black), top row
    of the image = top of the map (largest y). Resolution and origin are not stored; loading it
    back with the same ``resolution``/``origin`` reproduces the grid exactly."""
    pixels = np.where(np.flipud(grid.occupied), 0, 255).astype(np.uint8)
    Image.fromarray(pixels, mode="L").save(os.fspath(path), format="PNG")


# ---------------------------------------------------------------------------- shared helpers
def _image_suffixes() -> frozenset[str]:
    return frozenset(Image.registered_extensions()) | frozenset(_PRIMARY_IMAGE_SUFFIXES)


def _make_grid(
    occupied: NDArray[np.bool_], resolution: float, origin: tuple[float, float], name: str
) -> OccupancyGrid:
    return OccupancyGrid(occupied, resolution=resolution, origin=origin, source=name)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_resolution(value: object, name: str) -> float:
    if value is None:
        return 1.0
    if isinstance(value, int | float) and not isinstance(value, bool):
        res = float(value)
        if math.isfinite(res) and res > 0:
            return res
    raise MapError(
        f"must be a positive number of metres per cell, got {value!r}",
        file=name,
        field="resolution",
    )


def _check_origin(value: object, name: str) -> tuple[float, float]:
    if value is None:
        return (0.0, 0.0)
    if (
        not isinstance(value, tuple | list)
        or len(value) != 2
        or not all(_is_number(v) and math.isfinite(float(v)) for v in value)
    ):
        raise MapError(
            f"must be two finite numbers (x, y) [m], got {value!r}", file=name, field="origin"
        )
    return (float(value[0]), float(value[1]))


def _open_image(path: Path, name: str) -> Image.Image:
    """Open and fully decode an image, mapping every failure to a MapError."""
    try:
        img = Image.open(path)
        img.load()
    except FileNotFoundError:
        raise MapError("no such file", file=name) from None
    except IsADirectoryError:
        raise MapError("is a directory, not a map file", file=name) from None
    except PermissionError:
        raise MapError("cannot read the file (permission denied)", file=name) from None
    except UnidentifiedImageError:
        raise MapError(
            "not an image Pillow can read (corrupt or wrong suffix)", file=name
        ) from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise MapError(f"corrupt image: {exc}", file=name) from None
    if img.width == 0 or img.height == 0:
        raise MapError(f"empty image ({img.width}x{img.height} px)", file=name)
    return img


def _image_channels(
    img: Image.Image, name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Colour channels ``(h, w, c)`` in [0, 255] and alpha ``(h, w)`` in [0, 255] (or ``None``),
    image row 0 = top."""
    mode = img.mode
    if mode.startswith("I;16"):
        gray = np.asarray(img, dtype=np.float64) * (255.0 / 65535.0)
        return gray[..., None], None
    if mode in ("I", "F"):
        raise MapError(
            f"unsupported pixel mode {mode!r} (32-bit)", file=name, fix="save it as 8-bit grayscale"
        )
    if mode == "1":
        return np.asarray(img.convert("L"), dtype=np.float64)[..., None], None
    if mode in ("L", "RGB"):
        if "transparency" in img.info:
            img = img.convert("RGBA")
        else:
            arr = np.asarray(img, dtype=np.float64)
            return (arr[..., None] if arr.ndim == 2 else arr), None
    if mode == "LA":
        arr = np.asarray(img, dtype=np.float64)
        return arr[..., :1], arr[..., 1]
    if img.mode != "RGBA":
        try:
            img = img.convert("RGBA")  # palette (with tRNS), CMYK, YCbCr, ...
        except (ValueError, OSError) as exc:
            raise MapError(f"cannot convert pixel mode {mode!r}: {exc}", file=name) from None
    arr = np.asarray(img, dtype=np.float64)
    return arr[..., :3], arr[..., 3]


def _read_plain_image(path: Path, name: str) -> NDArray[np.bool_]:
    with _open_image(path, name) as img:
        colour, alpha = _image_channels(img, name)
    shade = colour.mean(axis=-1)
    if alpha is not None:
        a = alpha / 255.0
        shade = a * shade + (1.0 - a) * 255.0  # composite onto white: transparent = free
    occupied = shade / 255.0 < IMAGE_THRESHOLD
    return np.flipud(occupied)


# ------------------------------------------------------------------------------ ROS map yaml
def _load_ros_yaml(path: Path, name: str) -> OccupancyGrid:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError("no such file", file=name) from None
    except IsADirectoryError:
        raise MapError("is a directory, not a map file", file=name) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"cannot read the file: {exc}", file=name) from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{name}:{mark.line + 1}" if mark is not None else name
        problem = getattr(exc, "problem", None) or str(exc)
        raise MapError(f"invalid YAML: {problem}", file=where) from None
    if doc is None:
        raise MapError("empty map yaml", file=name, fix="give at least image, resolution, origin")
    if not isinstance(doc, dict):
        raise MapError(f"a map yaml must be a mapping of keys, got {type(doc).__name__}", file=name)

    for key in doc:
        if key not in ROS_YAML_KEYS:
            close = difflib.get_close_matches(str(key), ROS_YAML_KEYS, n=1)
            hint = (
                f"did you mean {close[0]!r}?"
                if close
                else "known keys: " + ", ".join(ROS_YAML_KEYS)
            )
            raise MapError("unknown key", file=name, field=str(key), fix=hint)
    for key in ("image", "resolution", "origin"):
        if key not in doc:
            raise MapError("missing required key", file=name, field=key)

    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"must be a file name, got {image!r}", file=name, field="image")
    resolution = _check_resolution(doc["resolution"], name)
    origin_raw = doc["origin"]
    if (
        not isinstance(origin_raw, list)
        or len(origin_raw) != 3
        or not all(_is_number(v) and math.isfinite(float(v)) for v in origin_raw)
    ):
        raise MapError(
            f"must be [x, y, yaw] (three finite numbers), got {origin_raw!r}",
            file=name,
            field="origin",
        )
    if float(origin_raw[2]) != 0.0:
        raise MapError(
            f"yaw {origin_raw[2]!r} rad: rotated maps are not supported",
            file=name,
            field="origin",
            fix="rotate the image instead and set yaw to 0",
        )
    negate_raw = doc.get("negate", 0)
    if isinstance(negate_raw, bool):
        negate = negate_raw
    elif isinstance(negate_raw, int) and negate_raw in (0, 1):
        negate = bool(negate_raw)
    else:
        raise MapError(f"must be 0 or 1, got {negate_raw!r}", file=name, field="negate")
    occ_th = _check_unit(doc.get("occupied_thresh", 0.65), name, "occupied_thresh")
    free_th = _check_unit(doc.get("free_thresh", 0.196), name, "free_thresh")
    if free_th > occ_th:
        raise MapError(
            f"free_thresh {free_th} is above occupied_thresh {occ_th}",
            file=name,
            field="free_thresh",
            fix="free_thresh must be <= occupied_thresh",
        )
    mode = doc.get("mode", "trinary")
    if mode not in _ROS_MODES:
        close = difflib.get_close_matches(str(mode), _ROS_MODES, n=1)
        hint = f"did you mean {close[0]!r}?" if close else "one of " + ", ".join(_ROS_MODES)
        raise MapError(f"unknown mode {mode!r}", file=name, field="mode", fix=hint)

    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    image_name = f"{image_path} (image of {name})"
    with _open_image(image_path, image_name) as img:
        colour, alpha = _image_channels(img, image_name)
    occupied = _ros_occupied(
        colour, alpha, negate=negate, occupied_thresh=occ_th, free_thresh=free_th, mode=mode
    )
    return _make_grid(
        np.flipud(occupied), resolution, (float(origin_raw[0]), float(origin_raw[1])), name
    )


def _check_unit(value: Any, name: str, field: str) -> float:
    if not _is_number(value) or not 0.0 <= float(value) <= 1.0:
        raise MapError(f"must be a number in [0, 1], got {value!r}", file=name, field=field)
    return float(value)


def _ros_occupied(
    colour: NDArray[np.float64],
    alpha: NDArray[np.float64] | None,
    *,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
    mode: str,
) -> NDArray[np.bool_]:
    """map_server's pixel rule, reduced to blocked/free (unknown counts as blocked).

    Args:
        colour: ``(h, w, c)`` colour channels in [0, 255].
        alpha: ``(h, w)`` alpha in [0, 255], or ``None`` for an opaque image.
        negate, occupied_thresh, free_thresh, mode: the yaml fields.

    Returns:
        ``(h, w)`` bool, ``True`` where the cell is not free, in image row order.
    """
    if mode == "trinary" and alpha is not None:
        shade = np.concatenate([colour, alpha[..., None]], axis=-1).mean(axis=-1)
    else:
        shade = colour.mean(axis=-1)
    if negate:
        shade = 255.0 - shade
    if mode == "raw":
        p = shade / 100.0
        free = (shade <= 100.0) & (p < free_thresh)
    else:
        p = (255.0 - shade) / 255.0
        free = p < free_thresh  # p > occupied_thresh is occupied, in between unknown
        if mode == "scale" and alpha is not None:
            free &= alpha >= 255.0
    return np.asarray(~free)


# ---------------------------------------------------------------------------- MovingAI .map
def _read_movingai(path: Path, name: str) -> NDArray[np.bool_]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise MapError("no such file", file=name) from None
    except IsADirectoryError:
        raise MapError("is a directory, not a map file", file=name) from None
    except OSError as exc:
        raise MapError(f"cannot read the file: {exc}", file=name) from None
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise MapError("non-ASCII byte in a MovingAI map", file=f"{name}:{line}") from None
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in text.split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MapError("empty file", file=name, fix="a MovingAI map starts with `type octile`")

    def header(index: int, expected: str) -> str:
        if index >= len(lines):
            raise MapError(
                f"file ends before the header line `{expected}`", file=f"{name}:{index + 1}"
            )
        return lines[index].strip()

    if header(0, "type octile").split() != ["type", "octile"]:
        raise MapError(
            f"expected `type octile`, got {lines[0].strip()!r}", file=f"{name}:1", field="type"
        )
    dims: dict[str, int] = {}
    for index in (1, 2):
        parts = header(index, "height H / width W").split()
        if len(parts) != 2 or parts[0] not in ("height", "width") or parts[0] in dims:
            raise MapError(
                f"expected `height H` and `width W` on lines 2-3, got {lines[index].strip()!r}",
                file=f"{name}:{index + 1}",
            )
        try:
            value = int(parts[1])
        except ValueError:
            value = 0
        if value <= 0:
            raise MapError(
                f"must be a positive integer, got {parts[1]!r}",
                file=f"{name}:{index + 1}",
                field=parts[0],
            )
        dims[parts[0]] = value
    if header(3, "map") != "map":
        raise MapError(f"expected `map`, got {lines[3].strip()!r}", file=f"{name}:4")
    h, w = dims["height"], dims["width"]
    rows = lines[4:]
    if len(rows) < h:
        raise MapError(
            f"height is {h} but the file has only {len(rows)} map rows",
            file=f"{name}:{4 + len(rows)}",
        )
    if len(rows) > h and any(r.strip() for r in rows[h:]):
        raise MapError(
            f"height is {h} but there are more map rows", file=f"{name}:{5 + h}", field="height"
        )
    for r in range(h):
        row = rows[r]
        line_no = 5 + r
        if len(row) != w:
            raise MapError(
                f"map row {r} has {len(row)} characters, expected width {w}",
                file=f"{name}:{line_no}",
            )
        bad = set(row) - _MOVINGAI_CHARS
        if bad:
            ch = sorted(bad)[0]
            raise MapError(
                f"unknown terrain character {ch!r} in column {row.index(ch)}",
                file=f"{name}:{line_no}",
                fix="MovingAI terrain is one of . G S (free) @ O T W (blocked)",
            )
    chars = np.frombuffer("".join(rows[:h]).encode("ascii"), dtype=np.uint8).reshape(h, w)
    free = np.isin(chars, np.frombuffer("".join(sorted(_MOVINGAI_FREE)).encode(), dtype=np.uint8))
    return np.flipud(~free)
