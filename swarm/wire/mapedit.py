"""The messages of a changing map (part of the wire format of :mod:`swarm.wire.messages`,
which registers them: ``decode`` knows their tags).

* :class:`MapChange` (world -> all, ``swarm/<w>/map/changes``): map version ``version`` came
  from version ``version - 1`` by the rectangles ``add`` / ``remove`` (a diff: a few bytes
  whatever the size of the grid), applied at simulated ``time``. ``full`` = the whole map was
  replaced: ask the map queryable for it.
* :class:`EditRequest` (anyone -> world, query ``swarm/<w>/edit``): rectangles to add and to
  remove. A :class:`~swarm.wire.messages.MapData` sent to the same queryable replaces the map.
* :class:`EditReply`: ``accepted`` with the new ``version``, or the ``reason`` it was not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from swarm.core.edits import MapEdit
from swarm.wire import fields as f

__all__ = ["DECODERS", "TYPES", "EditReply", "EditRequest", "MapChange"]


def _rects(a: Any) -> NDArray[np.float64]:
    out = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 4))
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class MapChange:
    """Map version ``version`` = version ``version - 1`` with ``remove`` (K, 4) cleared, then
    ``add`` (K, 4) blocked; rectangles ``(x0, y0, x1, y1)`` [m, world frame]; ``time``
    [s, simulated]; ``full``: the map was replaced as a whole (rectangles empty)."""

    TAG: ClassVar[str] = "mapchange"
    version: int
    time: float
    add: NDArray[np.float64]
    remove: NDArray[np.float64]
    full: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "add", _rects(self.add))
        object.__setattr__(self, "remove", _rects(self.remove))

    @property
    def edit(self) -> MapEdit:
        """The rectangles as a :class:`~swarm.core.edits.MapEdit`."""
        return MapEdit.of(self.add.tolist(), self.remove.tolist())


@dataclass(frozen=True, eq=False)
class EditRequest:
    """Rectangles (K, 4) [m, world frame] that become obstacles (``add``) or free (``remove``);
    ``origin`` names who asks (for the world's log)."""

    TAG: ClassVar[str] = "edit"
    add: NDArray[np.float64]
    remove: NDArray[np.float64]
    origin: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "add", _rects(self.add))
        object.__setattr__(self, "remove", _rects(self.remove))

    @classmethod
    def of(cls, edit: MapEdit, origin: str = "") -> EditRequest:
        """The request for ``edit``."""
        return cls(np.array(edit.add).reshape(-1, 4), np.array(edit.remove).reshape(-1, 4), origin)

    @property
    def edit(self) -> MapEdit:
        """The rectangles as a :class:`~swarm.core.edits.MapEdit`."""
        return MapEdit.of(self.add.tolist(), self.remove.tolist())


@dataclass(frozen=True)
class EditReply:
    """The world's answer to an edit: ``accepted`` and the map ``version`` now, or the
    ``reason`` it was refused."""

    TAG: ClassVar[str] = "edited"
    accepted: bool
    version: int
    reason: str = ""


def _dec_rects(d: dict[str, Any], key: str, tag: str) -> NDArray[np.float64]:
    raw = f.need(d, key, bytes, tag)
    if len(raw) % 32:
        raise f.MessageError("field", f"{tag}: field {key!r} of {len(raw)} bytes is not K x 4")
    return f.float_array(d, key, tag, len(raw) // 32, 4)


def _dec_change(d: dict[str, Any], tag: str) -> MapChange:
    version = f.integer(d, "version", tag)
    if version < 1:
        raise f.MessageError("field", f"{tag}: version {version} < 1")
    return MapChange(
        version=version,
        time=f.number(d, "time", tag),
        add=_dec_rects(d, "add", tag),
        remove=_dec_rects(d, "remove", tag),
        full=bool(f.need(d, "full", bool, tag)),
    )


def _dec_edit(d: dict[str, Any], tag: str) -> EditRequest:
    return EditRequest(
        add=_dec_rects(d, "add", tag),
        remove=_dec_rects(d, "remove", tag),
        origin=f.text(d, "origin", tag, ""),
    )


def _dec_edited(d: dict[str, Any], tag: str) -> EditReply:
    return EditReply(
        accepted=bool(f.need(d, "accepted", bool, tag)),
        version=f.integer(d, "version", tag),
        reason=f.text(d, "reason", tag, ""),
    )


TYPES: tuple[type[Any], ...] = (MapChange, EditRequest, EditReply)
DECODERS: dict[str, Any] = {"mapchange": _dec_change, "edit": _dec_edit, "edited": _dec_edited}
