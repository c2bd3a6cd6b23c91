"""Round trips of every message type and rejection of bad bytes."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from swarm.wire import keys
from swarm.wire import messages as m


def _state() -> m.State:
    rng = np.random.default_rng(1)
    return m.State(7, 0.35, ("a1", "a2", "b-3"), rng.normal(size=(3, 2)),
                   rng.normal(size=(3, 2)), np.array([0.3, 0.25, 0.5]),
                   np.array([1, 3, 0], dtype=np.uint8))  # fmt: skip


SAMPLES: list[m.Message] = [
    m.Command("a1", 12, (0.5, -0.25), "running"),
    m.Command("a1", 13, (0.0, 0.0), "no_path", "start blocked"),
    m.SpawnRequest("a1", (1.0, 2.0), (3.0, 4.0), 0.3, 1.0, "flow", 4242),
    m.SpawnRequest("a1", (1.0, 2.0), (3.0, 4.0), 0.3, 1.0, "", None),
    m.SpawnRequest("a1", (1.0, 2.0), (3.0, 4.0), 0.3, 1.0, "", 7, "robot-7.local"),
    m.SpawnReply("a1", True, "", 0.01, 20.0, "lockstep", 3, 0.15, 9, "flow", {"k1": 2.0}, 4.0),
    m.SpawnReply("a1", True, controller="dipole-flow", params={"rho": 0.5, "pass_on_right": False}),
    m.SpawnReply("a1", False, "overlaps an obstacle"),
    m.Event("arrived", 12.5, 250, "a1", ""),
    m.Event("ended", 60.0, 1200),
    m.Control("end", "test"),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda x: type(x).__name__)
def test_round_trip_plain(msg: m.Message) -> None:
    assert m.decode(m.encode(msg)) == msg


def test_spawn_request_host_is_optional_both_ways() -> None:
    """``host`` came later: a request without it (an older agent) decodes with ``""``, and a
    decoder ignores fields it does not know (so an older world takes a newer agent's request);
    the protocol version did not change."""
    d = msgpack.unpackb(m.encode(SAMPLES[2]))
    del d["host"]
    old = m.decode(bytes(msgpack.packb(d, use_bin_type=True)))
    assert isinstance(old, m.SpawnRequest) and old.host == "" and old.pid == 4242
    d["later_field"] = [1, 2]
    assert m.decode(bytes(msgpack.packb(d, use_bin_type=True))) == old
    d["host"] = "h" * (m.MAX_HOST_CHARS + 1)
    with pytest.raises(m.MessageError, match="host"):
        m.decode(bytes(msgpack.packb(d, use_bin_type=True)))
    d["host"] = 12
    with pytest.raises(m.MessageError, match="host"):
        m.decode(bytes(msgpack.packb(d, use_bin_type=True)))


def test_round_trip_state() -> None:
    s = _state()
    r = m.decode(m.encode(s))
    assert isinstance(r, m.State)
    assert (r.tick, r.time, r.ids, r.tile) == (s.tick, s.time, s.ids, s.tile)
    for name in ("positions", "velocities", "radii", "flags"):
        np.testing.assert_array_equal(getattr(r, name), getattr(s, name))


def test_round_trip_map_and_plan() -> None:
    occ = np.random.default_rng(0).random((5, 7)) < 0.3
    bits = np.packbits(occ.reshape(-1)).tobytes()
    mp = m.MapData(7, 5, 0.1, (1.0, -2.0), bits, 3, "x.png")
    r = m.decode(m.encode(mp))
    assert isinstance(r, m.MapData)
    assert (r.width, r.height, r.resolution, r.origin, r.bits, r.version) == (
        7,
        5,
        0.1,
        (1.0, -2.0),
        bits,
        3,
    )
    back = np.unpackbits(np.frombuffer(r.bits, np.uint8), count=35).reshape(5, 7).astype(bool)
    np.testing.assert_array_equal(back, occ)
    pl = m.Plan("a1", np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.5]]), 4.5)
    r2 = m.decode(m.encode(pl))
    assert isinstance(r2, m.Plan)
    np.testing.assert_array_equal(r2.waypoints, pl.waypoints)
    assert r2.length == 4.5


def _raw(**over: object) -> bytes:
    d = msgpack.unpackb(m.encode(SAMPLES[0]))
    d.update(over)
    return bytes(msgpack.packb(d, use_bin_type=True))


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "malformed"),
        (b"\xc1\xff\x00", "malformed"),
        (m.encode(SAMPLES[0])[:-3], "malformed"),
        (msgpack.packb([1, 2, 3]), "malformed"),
        (_raw(v=2), "version"),
        (_raw(v=True), "version"),
        (_raw(t="bogus"), "type"),
        (_raw(velocity=[math.nan, 0.0]), "nonfinite"),
        (_raw(velocity=[math.inf, 0.0]), "nonfinite"),
        (_raw(velocity=[1.0]), "field"),
        (_raw(velocity="fast"), "field"),
        (_raw(tick="7"), "field"),
        (_raw(status="flying"), "field"),
        (_raw(id="a/b"), "field"),
        (b"\x00" * (m.MAX_MESSAGE_BYTES + 1), "oversized"),
    ],
)
def test_bad_bytes_rejected(data: bytes, reason: str) -> None:
    with pytest.raises(m.MessageError) as err:
        m.decode(data)
    assert err.value.reason == reason


@pytest.mark.parametrize("n", [3, 200, 201, 1000])  # both ways of checking the floats
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_state_floats_are_checked_at_any_size(n: int, bad: float) -> None:
    rng = np.random.default_rng(n)
    ids = tuple(f"a{i}" for i in range(n))
    st = m.State(1, 0.1, ids, rng.normal(size=(n, 2)), rng.normal(size=(n, 2)),
                 np.full(n, 0.3), np.ones(n, dtype=np.uint8))  # fmt: skip
    assert len(m.decode(m.encode(st)).ids) == n
    d = msgpack.unpackb(m.encode(st))
    for key in ("positions", "velocities", "radii"):
        arr = np.frombuffer(d[key], "<f8").copy()
        arr[int(rng.integers(0, len(arr)))] = bad
        with pytest.raises(m.MessageError, match=f"nonfinite.*{key}"):
            m.decode(msgpack.packb(dict(d, **{key: arr.tobytes()}), use_bin_type=True))
    # finite floats whose sum overflows: accepted (the exact check after the quick one)
    huge = np.full(2 * n, 1.7e308)
    st = m.decode(msgpack.packb(dict(d, positions=huge.tobytes()), use_bin_type=True))
    assert isinstance(st, m.State) and st.positions[0, 0] == 1.7e308


def test_state_with_nan_or_wrong_length_rejected() -> None:
    d = msgpack.unpackb(m.encode(_state()))
    pos = np.frombuffer(d["positions"], "<f8").copy()
    pos[3] = np.nan
    bad = dict(d, positions=pos.tobytes())
    with pytest.raises(m.MessageError, match="nonfinite"):
        m.decode(msgpack.packb(bad, use_bin_type=True))
    short = dict(d, radii=d["radii"][:-8])
    with pytest.raises(m.MessageError, match="field"):
        m.decode(msgpack.packb(short, use_bin_type=True))
    missing = {k: v for k, v in d.items() if k != "flags"}
    with pytest.raises(m.MessageError, match="missing field 'flags'"):
        m.decode(msgpack.packb(missing, use_bin_type=True))


@pytest.mark.parametrize("bad", ["a\n", "a\nb", "", "x" * 65, "a b", 7, None, "\n", "é"], ids=repr)
def test_state_with_a_bad_id_rejected(bad: object) -> None:
    """Every id of a state is checked as one key chunk (one pass over the joined ids: an id
    with a newline in it must not pass as two)."""
    d = msgpack.unpackb(m.encode(_state()))
    ids = list(d["ids"])
    ids[1] = bad
    with pytest.raises(m.MessageError, match="valid ids"):
        m.decode(msgpack.packb(dict(d, ids=ids), use_bin_type=True))
    ok = dict(d, ids=[*ids[:1], "x" * 64, *ids[2:]])
    assert m.decode(msgpack.packb(ok, use_bin_type=True)).ids[1] == "x" * 64  # type: ignore[union-attr]


def test_drop_counter_counts_per_reason(caplog: pytest.LogCaptureFixture) -> None:
    c = m.DropCounter("t")
    for data in (b"", b"", _raw(v=9)):
        try:
            m.decode(data)
        except m.MessageError as exc:
            c.drop(exc, "k")
    assert c.counts == {"malformed": 2, "version": 1}
    dropped = [r for r in caplog.records if "dropped" in r.getMessage()]
    assert len(dropped) == 2 and all(r.levelname == "WARNING" for r in dropped)  # once a reason


def test_keys_are_namespaced() -> None:
    assert keys.state_key("w1") == "swarm/w1/state"
    assert keys.cmd_key("w1", "a1") == "swarm/w1/cmd/a1"
    assert keys.alive_key("w1", "a1") == "@swarm/w1/alive/a1"
    assert keys.world_alive_key("w1") == "@swarm/w1/world"
    assert keys.state_key("w1") != keys.state_key("w2")
    with pytest.raises(ValueError, match="not valid"):
        keys.check_name("agent id", "a/b")


def test_map_data_carries_a_grid_exactly() -> None:
    from swarm.core.grid import OccupancyGrid

    rng = np.random.default_rng(3)
    grid = OccupancyGrid(rng.random((13, 7)) < 0.3, 0.25, (1.5, -2.0), "g.png")
    back = m.decode(m.encode(m.MapData.from_grid(grid, version=4)))
    assert isinstance(back, m.MapData) and back.version == 4
    out = back.to_grid()
    assert np.array_equal(out.occupied, grid.occupied)
    assert (out.resolution, out.origin, out.source) == (0.25, (1.5, -2.0), "g.png")


def test_the_command_fast_path_writes_every_field() -> None:
    """``encode`` writes a Command field by field (the one message every agent sends a tick):
    every field of the dataclass is on the wire, and it decodes to itself."""
    from dataclasses import fields

    cmd = m.Command("a1", 7, (0.5, -0.25), "gave_up", "why", hold=0.05)
    d = msgpack.unpackb(m.encode(cmd))
    assert set(d) - {"v", "t"} == {f.name for f in fields(m.Command)}
    assert m.decode(m.encode(cmd)) == cmd
