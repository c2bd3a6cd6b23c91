"""Every message of the runtime and its msgpack encoding.

This package owns the wire format (this module and :mod:`swarm.wire.keys`). Each message is a
frozen dataclass; :func:`encode` turns it into bytes and :func:`decode` turns bytes back into a
message or raises :class:`MessageError`, the one error for anything a receiver must drop
(malformed, truncated, oversized, wrong protocol version, unknown type, missing or mistyped
field, NaN/inf).

Wire layout: one msgpack map ``{"v": PROTOCOL_VERSION, "t": <type tag>, ...fields}``. Numeric
arrays travel as raw little-endian bytes (``float64`` for positions, velocities, radii and
waypoints; ``uint8`` for flags), so a state broadcast of N bodies costs one ``frombuffer`` per
array, not N Python objects.

The key expressions live in :mod:`swarm.wire.keys`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Union

import msgpack
import numpy as np
from numpy.typing import NDArray

from swarm.control.params import DEFAULT_NEIGHBOUR_RADIUS
from swarm.wire import fields as f
from swarm.wire.fields import MessageError
from swarm.wire.keys import NAME_PATTERN as _NAME

if TYPE_CHECKING:
    from swarm.core.grid import OccupancyGrid

__all__ = [
    "MAX_MESSAGE_BYTES",
    "PROTOCOL_VERSION",
    "Clock",
    "Command",
    "Control",
    "EditReply",
    "EditRequest",
    "Event",
    "EventKind",
    "MapChange",
    "MapData",
    "Message",
    "MessageError",
    "Plan",
    "SpawnReply",
    "SpawnRequest",
    "State",
    "Stats",
    "decode",
    "encode",
]

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 8 * 1024 * 1024  # a 2000 x 2000 map packs to 0.5 MB; states are a few kB
MAX_HOST_CHARS = 255  # a host name (RFC 1035: at most 253 characters)

FLAG_ACTIVE = 1  # body driven by a live agent
FLAG_PARKED = 2  # body fixed where it stopped (arrived, lost, failed): an obstacle
FLAG_MOVER = 4  # a non-cooperative mover (a person): it follows its script and yields to no one

AgentStatusWire = Literal["running", "arrived", "no_path", "gave_up"]
EventKind = Literal[
    "spawned", "refused", "arrived", "collision", "lost", "failed", "no_path", "schedule",
    "started", "ended", "map_changed",
]  # fmt: skip
_EVENT_KINDS = frozenset(
    ["spawned", "refused", "arrived", "collision", "lost", "failed", "no_path", "schedule",
     "started", "ended", "map_changed"]
)  # fmt: skip
_STATUSES = frozenset(["running", "arrived", "no_path", "gave_up"])


# -------------------------------------------------------------------------------- messages
def _f64(a: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    out = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(shape))
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class State:
    """The state of bodies at one tick (world -> agents): every body (the full state), or
    those of one tile of the spatial key space (:mod:`swarm.wire.tiles`).

    ``positions`` / ``velocities`` (N, 2) [m, m/s, world frame], ``radii`` (N,) [m], ``flags``
    (N,) uint8 bit set of ``FLAG_ACTIVE`` / ``FLAG_PARKED``. ``time`` [s, simulated] of tick
    ``tick``: the instant the state describes. ``stamp`` [s, Unix epoch, the world host's wall
    clock] is when it was measured (0 = unknown); receivers with a synchronised clock use it to
    tell how old the data is. ``order`` (N,) uint32: each body's place in the world's body order
    (default ``0..N-1``), so that the bodies of several tiles merge into the full state's order.
    ``vmax`` [m/s]: the largest body speed in the whole world at this tick.

    Per tile: ``tile`` is ``"tx/ty"`` (``""`` = the full state), ``tiles`` the number of tile
    messages of this tick (an observer holding that many distinct tiles of one tick has every
    body) and ``near`` the bit mask of the non-empty tiles around this one (bit
    :func:`swarm.wire.tiles.near_bit` of each offset): what an agent waits for.
    """

    TAG: ClassVar[str] = "state"
    tick: int
    time: float
    ids: tuple[str, ...]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    radii: NDArray[np.float64]
    flags: NDArray[np.uint8]
    tile: str = ""
    stamp: float = 0.0
    tiles: int = 0
    near: int = 0
    order: NDArray[np.uint32] = field(default_factory=lambda: np.zeros(0, dtype=np.uint32))
    vmax: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.ids)
        order = np.asarray(self.order, dtype=np.uint32)
        order = np.ascontiguousarray(np.arange(n, dtype=np.uint32) if order.size == 0 else order)
        order = order.reshape(n)
        order.setflags(write=False)
        object.__setattr__(self, "order", order)
        object.__setattr__(self, "ids", tuple(self.ids))
        object.__setattr__(self, "positions", _f64(self.positions, (n, 2)))
        object.__setattr__(self, "velocities", _f64(self.velocities, (n, 2)))
        object.__setattr__(self, "radii", _f64(self.radii, (n,)))
        fl = np.ascontiguousarray(np.asarray(self.flags, dtype=np.uint8).reshape(n))
        fl.setflags(write=False)
        object.__setattr__(self, "flags", fl)


@dataclass(frozen=True)
class Command:
    """An agent's answer to state tick ``tick``: target ``velocity`` [m/s, world frame] and its
    ``status`` (``running``, ``arrived``, ``no_path``, ``gave_up``) with a ``reason``.

    ``hold`` [s, simulated]: how long the world may apply the velocity from the tick it first
    applies it (the hold the agent's safety filter assumed: a command is safe for its control
    period, then the robot must be able to brake); a realtime world brakes the robot after that
    until a newer command comes. 0: no bound (the world's own ``stale_after`` alone)."""

    TAG: ClassVar[str] = "cmd"
    id: str
    tick: int
    velocity: tuple[float, float]
    status: AgentStatusWire = "running"
    reason: str = ""
    hold: float = 0.0


@dataclass(frozen=True)
class SpawnRequest:
    """An agent asks for a body. Positions [m, world frame], ``radius`` [m], ``max_speed``
    [m/s]; ``pid`` is the OS process id of the asking process (``None`` in-process), ``host``
    the name of the host it runs on (``""`` = unknown: a sender older than the field; decoders
    older than it ignore it, so the protocol version stays 1)."""

    TAG: ClassVar[str] = "spawn"
    id: str
    start: tuple[float, float]
    goal: tuple[float, float]
    radius: float
    max_speed: float
    controller: str
    pid: int | None = None
    host: str = ""


@dataclass(frozen=True)
class SpawnReply:
    """The world's answer. When ``accepted``, the world parameters follow: ``dt`` [s], ``rate``
    [Hz], ``mode``, ``tick``/``time`` of the spawn, ``seed``, and the scenario's controller name
    and parameters (``controller`` empty = the agent's own choice); ``realtime_factor``
    [simulated s per wall s] of a realtime world; ``neighbour_radius`` [m] the default
    neighbour radius of the world's agents (``swarm.control.neighbours``); ``tile_size`` [m]
    and ``tile_origin`` [m, world frame] of the spatial key space (:mod:`swarm.wire.tiles`;
    ``tile_size`` 0: the world publishes only the full state); ``near_size`` [m] of its
    neighbourhood tiles (:mod:`swarm.wire.near`; 0: none, follow the tiles). A refusal says
    why in ``reason``; ``bad_input`` when the request itself is wrong (start or goal outside the
    map or in an inflated obstacle, a bad radius: the agent exits 2, as ``swarm plan`` does)."""

    TAG: ClassVar[str] = "spawned"
    id: str
    accepted: bool
    reason: str = ""
    dt: float = 0.01
    rate: float = 20.0
    mode: str = "lockstep"
    tick: int = 0
    time: float = 0.0
    seed: int = 0
    controller: str = ""
    params: dict[str, float] = field(default_factory=dict)
    neighbour_radius: float = DEFAULT_NEIGHBOUR_RADIUS
    realtime_factor: float = 1.0
    tile_size: float = 0.0
    tile_origin: tuple[float, float] = (0.0, 0.0)
    bad_input: bool = False
    near_size: float = 0.0


@dataclass(frozen=True, eq=False)
class MapData:
    """The occupancy grid: ``bits`` is ``np.packbits`` of ``occupied`` (H, W) row-major, row 0 at
    the bottom; ``resolution`` [m/cell]; ``origin`` [m, world frame]; ``version`` counts map
    changes."""

    TAG: ClassVar[str] = "map"
    width: int
    height: int
    resolution: float
    origin: tuple[float, float]
    bits: bytes
    version: int = 0
    source: str = ""

    @classmethod
    def from_grid(cls, grid: OccupancyGrid, version: int = 0) -> MapData:
        """The message carrying ``grid``."""
        bits = np.packbits(grid.occupied.reshape(-1)).tobytes()
        return cls(
            grid.width, grid.height, grid.resolution, grid.origin, bits, version, grid.source
        )

    def to_grid(self) -> OccupancyGrid:
        """The :class:`~swarm.core.grid.OccupancyGrid` this message carries."""
        from swarm.core.grid import OccupancyGrid

        n = self.width * self.height
        occ = np.unpackbits(np.frombuffer(self.bits, dtype=np.uint8), count=n).astype(bool)
        return OccupancyGrid(
            occ.reshape(self.height, self.width),
            self.resolution,
            self.origin,
            self.source or "<world map>",
        )


@dataclass(frozen=True, eq=False)
class Plan:
    """An agent's Theta* path: ``waypoints`` (K, 2) [m, world frame], ``length`` [m];
    ``map_version`` of the map it was planned on, ``planning_s`` [s, CPU of the agent] the
    planning took, ``replan`` = not the agent's first plan (a map change made it plan again)."""

    TAG: ClassVar[str] = "plan"
    id: str
    waypoints: NDArray[np.float64]
    length: float
    map_version: int = 0
    planning_s: float = 0.0
    replan: bool = False

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=np.float64)
        object.__setattr__(self, "waypoints", _f64(w, (w.size // 2, 2)))


@dataclass(frozen=True)
class Event:
    """Something the world saw at ``time`` [s, simulated] / ``tick``: ``kind`` (spawned,
    refused, arrived, collision, lost, failed, no_path, schedule, started, ended, map_changed),
    about ``agent`` (``""`` for none), with a free ``detail`` text. ``schedule`` events say
    ``detail`` = ``"spawn"`` or ``"fail"``: the launcher must start or kill ``agent`` now
    (``"requested"``: the world has its spawn request, its process is up). ``started``: the
    clock runs (``detail``: how many agents were ready after how many seconds)."""

    TAG: ClassVar[str] = "event"
    kind: EventKind
    time: float
    tick: int
    agent: str = ""
    detail: str = ""


@dataclass(frozen=True)
class Control:
    """Run control: ``command`` is ``"end"`` (finish the run and write the record)."""

    TAG: ClassVar[str] = "control"
    command: Literal["end"]
    reason: str = ""


@dataclass(frozen=True)
class Stats:
    """The world's counters (reply of ``swarm/<w>/stats``): ``dropped`` bad messages per reason
    (see :class:`MessageError`), ``agents`` bodies in the world, the current ``tick`` and
    ``time`` [s, simulated]."""

    TAG: ClassVar[str] = "stats"
    world: str
    dropped: dict[str, int]
    agents: int
    tick: int
    time: float


@dataclass(frozen=True)
class Clock:
    """The world's tick, once per tick after its states (``swarm/<w>/clock``): ``tick``,
    ``time`` [s, simulated], ``stamp`` [s, Unix epoch], ``bodies`` in the world and ``tiles``
    state tiles published for it. Cheap to follow (progress bars, observers' tick marker)."""

    TAG: ClassVar[str] = "clock"
    tick: int
    time: float
    stamp: float
    bodies: int
    tiles: int


Message = Union[
    State, Command, SpawnRequest, SpawnReply, MapData, Plan, Event, Control, Stats, Clock,
    "MapChange", "EditRequest", "EditReply",
]  # fmt: skip
_TYPES: dict[str, type[Any]] = {
    c.TAG: c
    for c in (State, Command, SpawnRequest, SpawnReply, MapData, Plan, Event, Control, Stats, Clock)
}


# -------------------------------------------------------------------------------- encoding
_WIRE_DTYPE = {np.dtype(np.uint8).char: "<u1", np.dtype(np.uint32).char: "<u4"}


def encode(msg: Message) -> bytes:
    """The wire bytes of ``msg`` (msgpack map with the protocol version and type tag)."""
    if type(msg) is Command:  # every agent sends one a tick: the fields written out
        v = msg.velocity
        return msgpack.packb(
            {"v": PROTOCOL_VERSION, "t": Command.TAG, "id": msg.id, "tick": msg.tick,
             "velocity": [float(v[0]), float(v[1])], "status": msg.status,
             "reason": msg.reason, "hold": float(msg.hold)},
            use_bin_type=True,
        )  # fmt: skip
    out: dict[str, Any] = {"v": PROTOCOL_VERSION, "t": msg.TAG}
    for fld in fields(msg):
        value = getattr(msg, fld.name)
        if isinstance(value, np.ndarray):
            dt = _WIRE_DTYPE.get(value.dtype.char, "<f8")
            value = np.ascontiguousarray(value, dtype=dt).tobytes()
        elif isinstance(value, tuple) and fld.name != "ids":
            value = [float(x) for x in value]
        elif fld.name == "ids":
            value = list(value)
        out[fld.name] = value
    data: bytes = msgpack.packb(out, use_bin_type=True)
    if len(data) > MAX_MESSAGE_BYTES:
        raise MessageError("oversized", f"{msg.TAG} message of {len(data)} bytes")
    return data


def decode(data: bytes) -> Message:
    """The message in ``data``; raises :class:`MessageError` for anything else."""
    if len(data) > MAX_MESSAGE_BYTES:
        raise MessageError("oversized", f"{len(data)} bytes > {MAX_MESSAGE_BYTES}")
    try:
        d = msgpack.unpackb(data, raw=False, strict_map_key=True, max_bin_len=MAX_MESSAGE_BYTES)
    except Exception as exc:  # msgpack raises several unrelated types for bad bytes
        raise MessageError("malformed", f"not msgpack: {exc}") from None
    if not isinstance(d, dict):
        raise MessageError("malformed", f"top level is {type(d).__name__}, not a map")
    if d.get("v") != PROTOCOL_VERSION or isinstance(d.get("v"), bool):
        raise MessageError("version", f"protocol version {d.get('v')!r}, want {PROTOCOL_VERSION}")
    tag = d.get("t")
    if not isinstance(tag, str) or tag not in _TYPES:
        raise MessageError("type", f"unknown message type {tag!r}")
    try:
        msg: Message = _DECODERS[tag](d, tag)
        return msg
    except MessageError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:
        raise MessageError("field", f"{tag}: {exc}") from None


_LITTLE = sys.byteorder == "little"  # the wire's floats are little-endian (``<f8``)
_PY_SUM_BODIES = 200  # up to this many bodies a state's floats are checked by a Python sum


def _dec_state(d: dict[str, Any], tag: str) -> State:
    """A state, decoded the fast way (it is the one message every agent reads many times a
    tick): the three float fields are checked for NaN/inf together, and the arrays go into the
    message as the read-only views they already are."""
    ids = f.need(d, "ids", list, tag)
    n = len(ids)
    if not f.valid_ids(ids):
        raise MessageError("field", f"{tag}: field 'ids' must be valid ids")
    flags = f.need(d, "flags", bytes, tag)
    if len(flags) != n:
        raise MessageError("field", f"{tag}: field 'flags' has {len(flags)} bytes, want {n}")
    tick = f.integer(d, "tick", tag)
    if tick < 0:
        raise MessageError("field", f"{tag}: negative tick")
    raw = []
    for key, per in (("positions", 2), ("velocities", 2), ("radii", 1)):
        b = f.need(d, key, bytes, tag)
        if len(b) != 8 * per * n:
            raise MessageError(
                "field", f"{tag}: field {key!r} has {len(b)} bytes, want {8 * per * n}"
            )
        raw.append(b)
    joined = b"".join(raw)
    floats = np.frombuffer(joined, dtype="<f8")
    # NaN or inf makes the floats' sum NaN or inf. A neighbourhood's few hundred floats are
    # summed in Python: an agent decodes it after sleeping, when numpy's check costs 68 us of
    # cold caches and this 28 (docs/runtime.md); numpy is faster beyond that. A sum that
    # overflows is checked exactly.
    small = _LITTLE and n <= _PY_SUM_BODIES
    if not (
        math.isfinite(sum(memoryview(joined).cast("d"))) if small else np.isfinite(floats).all()
    ):
        bad = [k for k, b in zip(("positions", "velocities", "radii"), raw, strict=True)
               if not np.isfinite(np.frombuffer(b, dtype="<f8")).all()]  # fmt: skip
        if bad:
            raise MessageError("nonfinite", f"{tag}: field {bad[0]!r} has NaN or inf")
    order = _order(d, tag, n)
    msg = object.__new__(State)
    fields_ = {
        "tick": tick, "time": f.number(d, "time", tag), "ids": tuple(ids),
        "positions": floats[: 2 * n].reshape(n, 2),
        "velocities": floats[2 * n : 4 * n].reshape(n, 2),
        "radii": floats[4 * n :], "flags": np.frombuffer(flags, dtype=np.uint8),
        "tile": f.text(d, "tile", tag, ""),
        "stamp": f.number(d, "stamp", tag) if "stamp" in d else 0.0,
        "tiles": f.count(d, "tiles", tag), "near": f.count(d, "near", tag),
        "order": order if len(order) == n else np.arange(n, dtype=np.uint32),
        "vmax": f.number(d, "vmax", tag) if "vmax" in d else 0.0,
    }  # fmt: skip
    for key, value in fields_.items():  # every array is read-only, contiguous, of its shape
        object.__setattr__(msg, key, value)
    return msg


def _order(d: dict[str, Any], tag: str, n: int) -> NDArray[np.uint32]:
    if "order" not in d:
        return np.zeros(0, dtype=np.uint32)
    raw = f.need(d, "order", bytes, tag)
    if len(raw) != 4 * n:
        raise MessageError("field", f"{tag}: field 'order' has {len(raw)} bytes, want {4 * n}")
    out: NDArray[np.uint32] = np.frombuffer(raw, dtype="<u4")  # read-only, no copy
    return out


def _dec_cmd(d: dict[str, Any], tag: str) -> Command:
    status = f.text(d, "status", tag)
    if status not in _STATUSES:
        raise MessageError("field", f"{tag}: unknown status {status!r}")
    return Command(
        id=f.ident(d, "id", tag),
        tick=f.integer(d, "tick", tag),
        velocity=f.pair(d, "velocity", tag),
        status=status,  # type: ignore[arg-type]
        reason=f.text(d, "reason", tag, ""),
        hold=max(0.0, f.number(d, "hold", tag)) if "hold" in d else 0.0,
    )


def _dec_spawn(d: dict[str, Any], tag: str) -> SpawnRequest:
    pid = d.get("pid")
    if pid is not None and (not isinstance(pid, int) or isinstance(pid, bool)):
        raise MessageError("field", f"{tag}: field 'pid' must be an integer or nil")
    host = f.text(d, "host", tag, "")
    if len(host) > MAX_HOST_CHARS:
        raise MessageError("field", f"{tag}: field 'host' is longer than {MAX_HOST_CHARS}")
    return SpawnRequest(
        id=f.ident(d, "id", tag),
        start=f.pair(d, "start", tag),
        goal=f.pair(d, "goal", tag),
        radius=f.number(d, "radius", tag),
        max_speed=f.number(d, "max_speed", tag),
        controller=f.text(d, "controller", tag),
        pid=pid,
        host=host,
    )


def _dec_spawned(d: dict[str, Any], tag: str) -> SpawnReply:
    params_raw = f.need(d, "params", dict, tag)
    params: dict[str, float] = {}
    for k, v in params_raw.items():
        if not isinstance(k, str) or not isinstance(v, int | float):
            raise MessageError(
                "field", f"{tag}: field 'params' must map names to numbers or booleans"
            )
        params[k] = v if isinstance(v, bool) else f.finite(v, f"params.{k}", tag)
    return SpawnReply(
        id=f.ident(d, "id", tag),
        accepted=bool(f.need(d, "accepted", bool, tag)),
        reason=f.text(d, "reason", tag, ""),
        dt=f.number(d, "dt", tag),
        rate=f.number(d, "rate", tag),
        mode=f.text(d, "mode", tag),
        tick=f.integer(d, "tick", tag),
        time=f.number(d, "time", tag),
        seed=f.integer(d, "seed", tag),
        controller=f.text(d, "controller", tag, ""),
        params=params,
        neighbour_radius=f.number(d, "neighbour_radius", tag),
        realtime_factor=f.number(d, "realtime_factor", tag) if "realtime_factor" in d else 1.0,
        tile_size=f.number(d, "tile_size", tag) if "tile_size" in d else 0.0,
        tile_origin=f.pair(d, "tile_origin", tag) if "tile_origin" in d else (0.0, 0.0),
        bad_input=bool(f.need(d, "bad_input", bool, tag)) if "bad_input" in d else False,
        near_size=f.number(d, "near_size", tag) if "near_size" in d else 0.0,
    )


def _dec_map(d: dict[str, Any], tag: str) -> MapData:
    w, h = f.integer(d, "width", tag), f.integer(d, "height", tag)
    bits = f.need(d, "bits", bytes, tag)
    if w <= 0 or h <= 0 or len(bits) != (w * h + 7) // 8:
        raise MessageError("field", f"{tag}: {w}x{h} map with {len(bits)} bytes of bits")
    res = f.number(d, "resolution", tag)
    if res <= 0:
        raise MessageError("field", f"{tag}: resolution {res} <= 0")
    return MapData(
        width=w,
        height=h,
        resolution=res,
        origin=f.pair(d, "origin", tag),
        bits=bits,
        version=f.integer(d, "version", tag),
        source=f.text(d, "source", tag, ""),
    )


def _dec_plan(d: dict[str, Any], tag: str) -> Plan:
    raw = f.need(d, "waypoints", bytes, tag)
    if len(raw) % 16:
        raise MessageError("field", f"{tag}: waypoints of {len(raw)} bytes")
    return Plan(
        id=f.ident(d, "id", tag),
        waypoints=f.float_array(d, "waypoints", tag, len(raw) // 16, 2),
        length=f.number(d, "length", tag),
        map_version=f.integer(d, "map_version", tag) if "map_version" in d else 0,
        planning_s=f.number(d, "planning_s", tag) if "planning_s" in d else 0.0,
        replan=bool(f.need(d, "replan", bool, tag)) if "replan" in d else False,
    )


def _dec_event(d: dict[str, Any], tag: str) -> Event:
    kind = f.text(d, "kind", tag)
    if kind not in _EVENT_KINDS:
        raise MessageError("field", f"{tag}: unknown event kind {kind!r}")
    agent = f.text(d, "agent", tag, "")
    if agent and not _NAME.match(agent):
        raise MessageError("field", f"{tag}: field 'agent' is not a valid id")
    return Event(
        kind=kind,  # type: ignore[arg-type]
        time=f.number(d, "time", tag),
        tick=f.integer(d, "tick", tag),
        agent=agent,
        detail=f.text(d, "detail", tag, ""),
    )


def _dec_control(d: dict[str, Any], tag: str) -> Control:
    command = f.text(d, "command", tag)
    if command != "end":
        raise MessageError("field", f"{tag}: unknown command {command!r}")
    return Control(command="end", reason=f.text(d, "reason", tag, ""))


def _dec_stats(d: dict[str, Any], tag: str) -> Stats:
    raw = f.need(d, "dropped", dict, tag)
    dropped: dict[str, int] = {}
    for k, v in raw.items():
        if not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise MessageError("field", f"{tag}: field 'dropped' must map reasons to counts")
        dropped[k] = v
    return Stats(
        world=f.text(d, "world", tag),
        dropped=dropped,
        agents=f.integer(d, "agents", tag),
        tick=f.integer(d, "tick", tag),
        time=f.number(d, "time", tag),
    )


def _dec_clock(d: dict[str, Any], tag: str) -> Clock:
    return Clock(
        tick=f.count(d, "tick", tag),
        time=f.number(d, "time", tag),
        stamp=f.number(d, "stamp", tag),
        bodies=f.count(d, "bodies", tag),
        tiles=f.count(d, "tiles", tag),
    )


_DECODERS: dict[str, Any] = {
    "state": _dec_state,
    "cmd": _dec_cmd,
    "spawn": _dec_spawn,
    "spawned": _dec_spawned,
    "map": _dec_map,
    "plan": _dec_plan,
    "event": _dec_event,
    "control": _dec_control,
    "stats": _dec_stats,
    "clock": _dec_clock,
}

# The map-change messages live beside this module; they use its field readers.
from swarm.wire import mapedit as _mapedit  # noqa: E402
from swarm.wire.mapedit import EditReply, EditRequest, MapChange  # noqa: E402

_TYPES.update({c.TAG: c for c in _mapedit.TYPES})
_DECODERS.update(_mapedit.DECODERS)


class DropCounter:
    """Counts dropped messages per reason and logs the first of each reason once."""

    def __init__(self, owner: str) -> None:
        self.owner = owner
        self.counts: dict[str, int] = {}

    def drop(self, err: MessageError, key: str = "") -> None:
        """Count ``err``; log it (warning) the first time its reason occurs."""
        import logging

        n = self.counts.get(err.reason, 0)
        self.counts[err.reason] = n + 1
        if n == 0:
            logging.getLogger(__name__).warning(
                "%s: dropped a bad message on %s: %s", self.owner, key or "?", err
            )

    @property
    def total(self) -> int:
        """Messages dropped so far."""
        return sum(self.counts.values())
