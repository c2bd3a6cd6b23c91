"""The controller registry: names, their classes (imported on first use) and their parameters.

A controller is registered under a name with an entry point ``"module:Class"`` (as Gymnasium's
``registration`` does), so that looking up one controller imports only its module: an agent
running ``dipole-flow`` never imports pyrvo. Every controller turns ``(me, peers, t)`` into a
velocity command (2,) [m/s, world frame]:

* ``"flow"`` -- ``controllers/flow.py``: eq. (1) plus the static obstacle repulsion, no dipole
  term (the paper's baseline).
* ``"dipole-flow-paper"`` -- ``controllers/dipole_paper.py``: eqs. (1)-(3) as the paper writes
  them.
* ``"dipole-flow"`` (the default) -- ``controllers/dipole_flow.py``: the literal method plus
  switchable dependable extensions.
* ``"orca"`` -- ``controllers/orca.py``: the ORCA baseline (RVO2 via pyrvo, the ``orca`` extra).
* ``"orca-accel"`` -- ``controllers/orca_accel.py``: the fair ORCA under the World's acceleration
  bound (NH-ORCA's tracking-error discs and trackable velocities; pyrvo).
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Mapping
from dataclasses import fields
from typing import Any, Protocol

from swarm.control.params import (
    DipoleFlowParams,
    DipoleParams,
    FlowParams,
    OrcaAccelParams,
    OrcaParams,
)
from swarm.control.state import Controller, PathLike
from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid

__all__ = [
    "DEFAULT_CONTROLLER",
    "ControllerClass",
    "available_controllers",
    "controller_class",
    "make_controller",
    "params_from_mapping",
    "register_controller",
]

DEFAULT_CONTROLLER = "dipole-flow"
"""The controller an agent runs when neither the scenario nor the agent names one."""


class ControllerClass(Protocol):
    """A controller class: its parameter type, and a constructor ``(path, grid, params)``."""

    params_type: type[FlowParams]

    def __call__(self, path: PathLike, grid: OccupancyGrid, params: Any = None) -> Controller: ...


_ENTRY_POINTS: dict[str, str] = {
    "flow": "swarm.control.controllers.flow:FlowController",
    "dipole-flow-paper": "swarm.control.controllers.dipole_paper:PaperDipoleFlowController",
    "dipole-flow": "swarm.control.controllers.dipole_flow:DipoleFlowController",
    "orca": "swarm.control.controllers.orca:OrcaController",
    "orca-accel": "swarm.control.controllers.orca_accel:OrcaAccelController",
}
_PARAMS: dict[str, type[FlowParams]] = {
    "flow": FlowParams,
    "dipole-flow-paper": DipoleParams,
    "dipole-flow": DipoleFlowParams,
    "orca": OrcaParams,
    "orca-accel": OrcaAccelParams,
}
"""Each controller's parameter type, so that parameters are checked without importing the
controller (its numba kernels or pyrvo)."""
_LOADED: dict[str, ControllerClass] = {}


def register_controller(name: str, entry: str | ControllerClass) -> None:
    """Add a controller under ``name``: an entry point ``"module:Class"`` (imported on first
    use) or the class itself."""
    if isinstance(entry, str):
        _ENTRY_POINTS[name] = entry
        _LOADED.pop(name, None)
        _PARAMS.pop(name, None)
    else:
        _LOADED[name] = entry
        _ENTRY_POINTS.pop(name, None)
        _PARAMS[name] = entry.params_type


def available_controllers() -> tuple[str, ...]:
    """The registered controller names, sorted."""
    return tuple(sorted(set(_ENTRY_POINTS) | set(_LOADED)))


def controller_class(name: str) -> ControllerClass:
    """The class registered as ``name`` (its module imported now if needed).

    Raises :class:`~swarm.core.errors.InputError` (field ``controller``, with a did-you-mean
    hint) for an unknown name."""
    cls = _LOADED.get(name)
    if cls is not None:
        return cls
    entry = _ENTRY_POINTS.get(name)
    if entry is None:
        close = difflib.get_close_matches(name, list(available_controllers()), n=1)
        fix = (
            f"did you mean {close[0]!r}?"
            if close
            else (f"available: {', '.join(available_controllers())}")
        )
        raise InputError(f"unknown controller {name!r}", field="controller", fix=fix)
    module, _, attr = entry.partition(":")
    loaded: ControllerClass = getattr(importlib.import_module(module), attr)
    _LOADED[name] = loaded
    return loaded


def params_from_mapping(
    name: str, mapping: Mapping[str, Any] | None, *, source: str | None = None
) -> FlowParams:
    """The parameters of controller ``name`` from a mapping (the scenario's ``[controller]``
    table or ``--controller`` options); missing keys keep their defaults.

    A key ``name`` equal to the controller name is ignored. Unknown keys, wrong types and
    out-of-range values raise :class:`~swarm.core.errors.InputError` naming the field (and the
    closest known key); ``source`` is the file to name in the message.
    """
    params_type = _PARAMS.get(name) or controller_class(name).params_type
    known = {f.name: f for f in fields(params_type)}
    values: dict[str, Any] = {}
    for key, value in (mapping or {}).items():
        if key == "name" and value == name:
            continue
        if key not in known:
            close = difflib.get_close_matches(key, list(known), n=1)
            fix = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(sorted(known))}"
            raise InputError(
                f"unknown parameter {key!r} for controller {name!r}",
                file=source,
                field=f"controller.{key}",
                fix=fix,
            )
        default = known[key].default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise InputError(
                    f"must be true or false, got {value!r}", file=source, field=f"controller.{key}"
                )
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(
                f"must be a number, got {value!r}", file=source, field=f"controller.{key}"
            )
        else:
            value = float(value)
        values[key] = value
    try:
        return params_type(**values)
    except InputError as exc:
        if source is None:
            raise
        raise InputError(str(exc), file=source) from exc


def make_controller(
    name: str,
    *,
    path: PathLike,
    grid: OccupancyGrid,
    params: Mapping[str, Any] | None = None,
    source: str | None = None,
) -> Controller:
    """A new controller ``name`` for one agent following ``path`` on ``grid``.

    ``params`` overrides defaults by key (validated by :func:`params_from_mapping`; ``source``
    names the file in errors). Unknown names raise :class:`~swarm.core.errors.InputError`.
    """
    cls = controller_class(name)
    return cls(path, grid, params_from_mapping(name, params, source=source))
