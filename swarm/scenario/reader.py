"""Typed reading of TOML tables: every error names the file, the dotted field and the fix."""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from swarm.core.errors import InputError
from swarm.scenario.spec import DEFAULT_AGENT_RADIUS, DEFAULT_MAX_SPEED

__all__ = ["AgentDraft", "TableReader", "body", "kind_of"]


@dataclass
class AgentDraft:
    """An agent before its default id is known; ``origin`` names where it came from."""

    id: str | None
    start: tuple[float, float]
    goal: tuple[float, float]
    radius: float
    max_speed: float
    spawn_at: float
    fail_at: float | None
    origin: str  # "agents[3]" or "groups[1] (agent 4 of 8)"
    explicit: bool

    def field_of(self, key: str) -> str:
        return f"{self.origin}.{key}" if self.explicit else self.origin


class TableReader:
    """Typed access to TOML values that raises InputError naming the file and the field."""

    def __init__(self, shown: str) -> None:
        self.shown = shown

    def error(self, fld: str, message: str, fix: str | None = None) -> InputError:
        return InputError(message, file=self.shown, field=fld or None, fix=fix)

    def keys(self, table: Mapping[str, Any], prefix: str, known: Iterable[str]) -> None:
        known = tuple(known)
        for key in table:
            if key in known:
                continue
            fld = f"{prefix}.{key}" if prefix else key
            close = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
            listing = f"known keys here: {', '.join(known)}"
            fix = f"did you mean {close[0]!r}?" if close else listing
            raise self.error(fld, "unknown key", fix)

    def table(self, data: Mapping[str, Any], key: str) -> Mapping[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, Mapping):
            raise self.error(key, f"must be a table, got {kind_of(value)}", f"write it as [{key}]")
        return value

    def array_of_tables(self, data: Mapping[str, Any], key: str) -> list[Mapping[str, Any]]:
        value = data.get(key, [])
        if isinstance(value, Mapping) or not isinstance(value, list):
            raise self.error(
                key, f"must be an array of tables, got {kind_of(value)}", f"write each as [[{key}]]"
            )
        for i, item in enumerate(value):
            if not isinstance(item, Mapping):
                raise self.error(f"{key}[{i}]", f"must be a table, got {kind_of(item)}")
        return list(value)

    def string(self, tbl: Mapping[str, Any], key: str, fld: str, *, default: str) -> str:
        value = tbl.get(key, default)
        if not isinstance(value, str):
            raise self.error(fld, f"must be a string, got {kind_of(value)}", f'write {key} = "..."')
        return value

    def number(
        self,
        tbl: Mapping[str, Any],
        key: str,
        fld: str,
        *,
        default: float | None = None,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        what: str = "a number",
    ) -> float:
        if key not in tbl:
            if default is None:
                raise self.error(fld, "is required", f"add {key} = <{what}>")
            return default
        value = tbl[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(
                fld, f"must be {what}, got {kind_of(value)}", f"write {key} = <{what}>"
            )
        x = float(value)
        if not math.isfinite(x):
            raise self.error(fld, f"must be finite, got {value!r}", f"write {key} = <{what}>")
        if (lo is not None and (x < lo or (lo_open and x == lo))) or (hi is not None and x > hi):
            raise self.error(fld, f"must be {what}, got {value!r}", f"write {key} = <{what}>")
        return x

    def integer(self, tbl: Mapping[str, Any], key: str, fld: str, *, lo: int) -> int:
        if key not in tbl:
            raise self.error(fld, "is required", f"add {key} = <an integer >= {lo}>")
        value = tbl[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise self.error(
                fld, f"must be an integer >= {lo}, got {value!r}", f"write {key} = <integer>"
            )
        return int(value)

    def point(self, tbl: Mapping[str, Any], key: str, fld: str) -> tuple[float, float]:
        if key not in tbl:
            raise self.error(fld, "is required", f"add {key} = [x, y] in metres")
        value = tbl[key]
        if (
            not isinstance(value, list)
            or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
            or not all(math.isfinite(float(v)) for v in value)
        ):
            raise self.error(
                fld,
                f"must be a point [x, y] of two numbers [m], got {value!r}",
                f"write {key} = [x, y]",
            )
        return (float(value[0]), float(value[1]))

    def segment(
        self, tbl: Mapping[str, Any], key: str, fld: str
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        value = tbl.get(key)
        if not isinstance(value, list) or len(value) != 2:
            raise self.error(
                fld,
                f"must be two points [[x0, y0], [x1, y1]] [m], got {value!r}",
                f"write {key} = [[x0, y0], [x1, y1]]",
            )
        pair = {"a": value[0], "b": value[1]}
        return self.point(pair, "a", f"{fld}[0]"), self.point(pair, "b", f"{fld}[1]")


def kind_of(value: object) -> str:
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return f"a string ({value!r})"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return f"{type(value).__name__} ({value!r})"


def body(
    r: TableReader, tbl: Mapping[str, Any], prefix: str, radius_key: str
) -> tuple[float, float, float]:
    """``(radius [m], max_speed [m/s], spawn_at [s])`` of an agent or a group, with defaults."""
    radius = r.number(
        tbl,
        radius_key,
        f"{prefix}.{radius_key}",
        default=DEFAULT_AGENT_RADIUS,
        lo=0.0,
        lo_open=True,
        what="metres > 0",
    )
    speed = r.number(
        tbl,
        "max_speed",
        f"{prefix}.max_speed",
        default=DEFAULT_MAX_SPEED,
        lo=0.0,
        lo_open=True,
        what="m/s > 0",
    )
    spawn = r.number(
        tbl, "spawn_at", f"{prefix}.spawn_at", default=0.0, lo=0.0, what="simulated seconds >= 0"
    )
    return radius, speed, spawn
