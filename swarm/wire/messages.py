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
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import msgpack
import numpy as np
from numpy.typing import NDArray

from swarm.control.params import DEFAULT_NEIGHBOUR_RADIUS
from swarm.wire.keys import NAME_PATTERN as _NAME

if TYPE_CHECKING:
    from swarm.core.grid import OccupancyGrid

__all__ = [
    "MAX_MESSAGE_BYTES",
    "PROTOCOL_VERSION",
    "Command",
    "Control",
    "Event",
    "EventKind",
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

AgentStatusWire = Literal["running", "arrived", "no_path", "gave_up"]
EventKind = Literal[
    "spawned", "refused", "arrived", "collision", "lost", "failed", "no_path", "schedule", "ended"
]
_EVENT_KINDS = frozenset(
    ["spawned", "refused", "arrived", "collision", "lost", "failed", "no_path", "schedule", "ended"]
)
_STATUSES = frozenset(["running", "arrived", "no_path", "gave_up"])


class MessageError(ValueError):
    """Bytes that are not a valid message. ``reason`` is a short category for counting:
    ``oversized``, ``malformed``, ``version``, ``type``, ``field``, ``nonfinite``."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


# -------------------------------------------------------------------------------- messages
def _f64(a: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    out = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(shape))
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class State:
    """The state of every body at one tick (world -> agents).

    ``positions`` / ``velocities`` (N, 2) [m, m/s, world frame], ``radii`` (N,) [m], ``flags``
    (N,) uint8 bit set of ``FLAG_ACTIVE`` / ``FLAG_PARKED``. ``time`` [s, simulated] of tick
    ``tick``: the instant the state describes. ``stamp`` [s, Unix epoch, the world host's wall
    clock] is when it was measured (0 = unknown); receivers with a synchronised clock use it to
    tell how old the data is. ``tile`` is ``""`` for the full state (reserved for per-region
    tiles).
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

    def __post_init__(self) -> None:
        n = len(self.ids)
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
    ``status`` (``running``, ``arrived``, ``no_path``, ``gave_up``) with a ``reason``."""

    TAG: ClassVar[str] = "cmd"
    id: str
    tick: int
    velocity: tuple[float, float]
    status: AgentStatusWire = "running"
    reason: str = ""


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
    neighbour radius of the world's agents (``swarm.control.neighbours``). A refusal says why in
    ``reason``; ``bad_input`` when the request itself is wrong (start or goal outside the map or
    in an inflated obstacle, a bad radius: the agent exits 2, as ``swarm plan`` does)."""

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
    bad_input: bool = False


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
    """An agent's Theta* path: ``waypoints`` (K, 2) [m, world frame], ``length`` [m]."""

    TAG: ClassVar[str] = "plan"
    id: str
    waypoints: NDArray[np.float64]
    length: float

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=np.float64)
        object.__setattr__(self, "waypoints", _f64(w, (w.size // 2, 2)))


@dataclass(frozen=True)
class Event:
    """Something the world saw at ``time`` [s, simulated] / ``tick``: ``kind`` (spawned,
    refused, arrived, collision, lost, failed, no_path, schedule, ended), about ``agent``
    (``""`` for none), with a free ``detail`` text. ``schedule`` events say ``detail`` =
    ``"spawn"`` or ``"fail"``: the launcher must start or kill ``agent`` now."""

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


Message = State | Command | SpawnRequest | SpawnReply | MapData | Plan | Event | Control | Stats
_TYPES: dict[str, type[Any]] = {
    c.TAG: c
    for c in (State, Command, SpawnRequest, SpawnReply, MapData, Plan, Event, Control, Stats)
}


# -------------------------------------------------------------------------------- encoding
def encode(msg: Message) -> bytes:
    """The wire bytes of ``msg`` (msgpack map with the protocol version and type tag)."""
    out: dict[str, Any] = {"v": PROTOCOL_VERSION, "t": msg.TAG}
    for f in fields(msg):
        value = getattr(msg, f.name)
        if isinstance(value, np.ndarray):
            dt = "<u1" if value.dtype == np.uint8 else "<f8"
            value = np.ascontiguousarray(value, dtype=dt).tobytes()
        elif isinstance(value, tuple) and f.name != "ids":
            value = [float(x) for x in value]
        elif f.name == "ids":
            value = list(value)
        out[f.name] = value
    data: bytes = msgpack.packb(out, use_bin_type=True)
    if len(data) > MAX_MESSAGE_BYTES:
        raise MessageError("oversized", f"{msg.TAG} message of {len(data)} bytes")
    return data


def _need(d: dict[str, Any], key: str, kinds: type | tuple[type, ...], tag: str) -> Any:
    if key not in d:
        raise MessageError("field", f"{tag}: missing field {key!r}")
    v = d[key]
    if isinstance(v, bool) and bool not in (kinds if isinstance(kinds, tuple) else (kinds,)):
        raise MessageError("field", f"{tag}: field {key!r} has type bool")
    if not isinstance(v, kinds):
        raise MessageError("field", f"{tag}: field {key!r} has type {type(v).__name__}")
    return v


def _finite(x: float, key: str, tag: str) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise MessageError("nonfinite", f"{tag}: field {key!r} is {x}")
    return x


def _num(d: dict[str, Any], key: str, tag: str) -> float:
    return _finite(_need(d, key, (int, float), tag), key, tag)


def _pair(d: dict[str, Any], key: str, tag: str) -> tuple[float, float]:
    v = _need(d, key, list, tag)
    if len(v) != 2 or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        raise MessageError("field", f"{tag}: field {key!r} must be two numbers")
    return (_finite(v[0], key, tag), _finite(v[1], key, tag))


def _array(d: dict[str, Any], key: str, tag: str, n: int, per: int) -> NDArray[np.float64]:
    raw = _need(d, key, bytes, tag)
    if len(raw) != n * per * 8:
        raise MessageError(
            "field", f"{tag}: field {key!r} has {len(raw)} bytes, want {n * per * 8}"
        )
    a = np.frombuffer(raw, dtype="<f8").astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise MessageError("nonfinite", f"{tag}: field {key!r} has NaN or inf")
    return a.reshape((n, per) if per > 1 else (n,))


def _str(d: dict[str, Any], key: str, tag: str, default: str | None = None) -> str:
    if default is not None and key not in d:
        return default
    return str(_need(d, key, str, tag))


def _id(d: dict[str, Any], key: str, tag: str) -> str:
    v = _str(d, key, tag)
    if not _NAME.match(v):
        raise MessageError("field", f"{tag}: field {key!r} is not a valid id: {v!r}")
    return v


def _int(d: dict[str, Any], key: str, tag: str) -> int:
    return int(_need(d, key, int, tag))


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


def _dec_state(d: dict[str, Any], tag: str) -> State:
    ids = _need(d, "ids", list, tag)
    if not all(isinstance(i, str) and _NAME.match(i) for i in ids):
        raise MessageError("field", f"{tag}: field 'ids' must be valid ids")
    n = len(ids)
    flags = _need(d, "flags", bytes, tag)
    if len(flags) != n:
        raise MessageError("field", f"{tag}: field 'flags' has {len(flags)} bytes, want {n}")
    tick = _int(d, "tick", tag)
    if tick < 0:
        raise MessageError("field", f"{tag}: negative tick")
    return State(
        tick=tick,
        time=_num(d, "time", tag),
        ids=tuple(ids),
        positions=_array(d, "positions", tag, n, 2),
        velocities=_array(d, "velocities", tag, n, 2),
        radii=_array(d, "radii", tag, n, 1),
        flags=np.frombuffer(flags, dtype=np.uint8).copy(),
        tile=_str(d, "tile", tag, ""),
        stamp=_num(d, "stamp", tag) if "stamp" in d else 0.0,
    )


def _dec_cmd(d: dict[str, Any], tag: str) -> Command:
    status = _str(d, "status", tag)
    if status not in _STATUSES:
        raise MessageError("field", f"{tag}: unknown status {status!r}")
    return Command(
        id=_id(d, "id", tag),
        tick=_int(d, "tick", tag),
        velocity=_pair(d, "velocity", tag),
        status=status,  # type: ignore[arg-type]
        reason=_str(d, "reason", tag, ""),
    )


def _dec_spawn(d: dict[str, Any], tag: str) -> SpawnRequest:
    pid = d.get("pid")
    if pid is not None and (not isinstance(pid, int) or isinstance(pid, bool)):
        raise MessageError("field", f"{tag}: field 'pid' must be an integer or nil")
    host = _str(d, "host", tag, "")
    if len(host) > MAX_HOST_CHARS:
        raise MessageError("field", f"{tag}: field 'host' is longer than {MAX_HOST_CHARS}")
    return SpawnRequest(
        id=_id(d, "id", tag),
        start=_pair(d, "start", tag),
        goal=_pair(d, "goal", tag),
        radius=_num(d, "radius", tag),
        max_speed=_num(d, "max_speed", tag),
        controller=_str(d, "controller", tag),
        pid=pid,
        host=host,
    )


def _dec_spawned(d: dict[str, Any], tag: str) -> SpawnReply:
    params_raw = _need(d, "params", dict, tag)
    params: dict[str, float] = {}
    for k, v in params_raw.items():
        if not isinstance(k, str) or not isinstance(v, int | float):
            raise MessageError(
                "field", f"{tag}: field 'params' must map names to numbers or booleans"
            )
        params[k] = v if isinstance(v, bool) else _finite(v, f"params.{k}", tag)
    return SpawnReply(
        id=_id(d, "id", tag),
        accepted=bool(_need(d, "accepted", bool, tag)),
        reason=_str(d, "reason", tag, ""),
        dt=_num(d, "dt", tag),
        rate=_num(d, "rate", tag),
        mode=_str(d, "mode", tag),
        tick=_int(d, "tick", tag),
        time=_num(d, "time", tag),
        seed=_int(d, "seed", tag),
        controller=_str(d, "controller", tag, ""),
        params=params,
        neighbour_radius=_num(d, "neighbour_radius", tag),
        realtime_factor=_num(d, "realtime_factor", tag) if "realtime_factor" in d else 1.0,
        bad_input=bool(_need(d, "bad_input", bool, tag)) if "bad_input" in d else False,
    )


def _dec_map(d: dict[str, Any], tag: str) -> MapData:
    w, h = _int(d, "width", tag), _int(d, "height", tag)
    bits = _need(d, "bits", bytes, tag)
    if w <= 0 or h <= 0 or len(bits) != (w * h + 7) // 8:
        raise MessageError("field", f"{tag}: {w}x{h} map with {len(bits)} bytes of bits")
    res = _num(d, "resolution", tag)
    if res <= 0:
        raise MessageError("field", f"{tag}: resolution {res} <= 0")
    return MapData(
        width=w,
        height=h,
        resolution=res,
        origin=_pair(d, "origin", tag),
        bits=bits,
        version=_int(d, "version", tag),
        source=_str(d, "source", tag, ""),
    )


def _dec_plan(d: dict[str, Any], tag: str) -> Plan:
    raw = _need(d, "waypoints", bytes, tag)
    if len(raw) % 16:
        raise MessageError("field", f"{tag}: waypoints of {len(raw)} bytes")
    return Plan(
        id=_id(d, "id", tag),
        waypoints=_array(d, "waypoints", tag, len(raw) // 16, 2),
        length=_num(d, "length", tag),
    )


def _dec_event(d: dict[str, Any], tag: str) -> Event:
    kind = _str(d, "kind", tag)
    if kind not in _EVENT_KINDS:
        raise MessageError("field", f"{tag}: unknown event kind {kind!r}")
    agent = _str(d, "agent", tag, "")
    if agent and not _NAME.match(agent):
        raise MessageError("field", f"{tag}: field 'agent' is not a valid id")
    return Event(
        kind=kind,  # type: ignore[arg-type]
        time=_num(d, "time", tag),
        tick=_int(d, "tick", tag),
        agent=agent,
        detail=_str(d, "detail", tag, ""),
    )


def _dec_control(d: dict[str, Any], tag: str) -> Control:
    command = _str(d, "command", tag)
    if command != "end":
        raise MessageError("field", f"{tag}: unknown command {command!r}")
    return Control(command="end", reason=_str(d, "reason", tag, ""))


def _dec_stats(d: dict[str, Any], tag: str) -> Stats:
    raw = _need(d, "dropped", dict, tag)
    dropped: dict[str, int] = {}
    for k, v in raw.items():
        if not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise MessageError("field", f"{tag}: field 'dropped' must map reasons to counts")
        dropped[k] = v
    return Stats(
        world=_str(d, "world", tag),
        dropped=dropped,
        agents=_int(d, "agents", tag),
        tick=_int(d, "tick", tag),
        time=_num(d, "time", tag),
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
}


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
