"""The ahead-of-time build of every numba twin, loaded without numba.

An agent process needs the compiled kernels of its planner and its controller. numba's JIT,
even from its disk cache, costs each process about 0.4 s of CPU and 40 MiB of private memory
before the first plan (``import numba`` and the initialisation of LLVM and numba's CPU target;
``docs/runtime.md``). The *same* twins -- the very Python functions of the ``*_numba`` modules
listed in :data:`TWIN_MODULES`, each naming its entry points and their numba signatures in a
module-level ``AOT_EXPORTS`` -- compiled ahead of time by ``numba.pycc`` into one extension
module load in a millisecond and bring no numba, LLVM or scipy into the process.

* The build (:func:`swarm.runtime.native_build.build_native`, run by ``make .venv`` and
  ``swarm run`` through :func:`swarm.runtime.warmup.warm_caches`) needs numba and a C
  compiler; where it fails, everything runs on the numba JIT twins as before.
* :func:`fingerprint` names the build: a hash of the twins' source, the numba, numpy and
  Python versions and the machine, so a changed kernel is never served by an old build.
* :func:`twin` is how a module gets its kernel: the native build's entry point when it is
  current, else the numba twin (imported then, and compiled or loaded from numba's cache).
  ``SWARM_KERNELS=jit`` forces the numba twins, ``SWARM_KERNELS=native`` makes a missing or
  stale build an error.

Compiled code does not check its arguments: an array of another dtype, rank or layout would be
read as garbage. So every native entry point is called through a small wrapper generated from
its signature (:func:`_checked`) that passes conforming arrays untouched, converts the others
(``np.ascontiguousarray`` to the declared dtype, as the JIT would compile for them) and raises
``TypeError`` for a wrong number of dimensions.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import importlib.util
import os
import platform
import sys
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

__all__ = [
    "TWIN_MODULES",
    "backend",
    "build_path",
    "cache_dir",
    "fingerprint",
    "load",
    "module_name",
    "native_kernel",
    "parse_signature",
    "twin",
]

TWIN_MODULES = (
    "swarm.core.edt_numba",
    "swarm.planning.thetastar_numba",
    "swarm.control.fields_numba",
    "swarm.control.safety_numba",
    "swarm.control.neighbours_numba",
    "swarm.agent.peers_numba",
)
"""The modules whose ``AOT_EXPORTS`` make up the native build (a build manifest: names only,
nothing here imports them except :func:`twin` in JIT mode)."""

_ENV = "SWARM_KERNELS"
_DTYPES: dict[str, np.dtype[Any]] = {
    "f8": np.dtype(np.float64),
    "i8": np.dtype(np.int64),
    "u1": np.dtype(np.uint8),
    "u4": np.dtype(np.uint32),
    "b1": np.dtype(np.bool_),
}
_loaded: dict[str, ModuleType | None] = {}


def cache_dir() -> Path:
    """Where native builds live: ``$SWARM_CACHE_DIR``, else ``$XDG_CACHE_HOME/dipole-swarm``,
    else ``~/.cache/dipole-swarm``."""
    env = os.environ.get("SWARM_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "dipole-swarm"


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "none"


def fingerprint() -> str:
    """16 hex digits naming the build of the current twins on this interpreter and machine."""
    h = hashlib.sha256()
    for name in TWIN_MODULES:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ImportError(f"twin module {name} not found")
        h.update(name.encode())
        h.update(Path(spec.origin).read_bytes())
    h.update(Path(__file__).read_bytes())  # the wrapper and signature rules
    for part in (_version("numba"), np.__version__, sys.version, platform.machine(),
                 importlib.machinery.EXTENSION_SUFFIXES[0]):  # fmt: skip
        h.update(part.encode())
    return h.hexdigest()[:16]


def module_name(print_: str | None = None) -> str:
    """The extension module's name for fingerprint ``print_`` (default: the current one)."""
    return f"swarm_kernels_{print_ or fingerprint()}"


def build_path(print_: str | None = None) -> Path:
    """The file of the native build for fingerprint ``print_`` (it may not exist)."""
    name = module_name(print_)
    return cache_dir() / f"{name}{importlib.machinery.EXTENSION_SUFFIXES[0]}"


def backend() -> str:
    """``"native"`` when the current build is present and selected, else ``"jit"``."""
    return "native" if load() is not None else "jit"


def load() -> ModuleType | None:
    """The current native build as a module, or ``None`` (absent, stale, or ``SWARM_KERNELS=jit``).

    Raises ``ImportError`` when ``SWARM_KERNELS=native`` and there is no current build. A
    missing build is looked for again on the next call (one built since is then used)."""
    mode = os.environ.get(_ENV, "auto")
    if _loaded.get(mode) is not None or (mode == "jit" and mode in _loaded):
        return _loaded[mode]
    module: ModuleType | None = None
    if mode != "jit":
        path = build_path()
        if path.is_file():
            spec = importlib.util.spec_from_file_location(module_name(), path)
            if spec is not None and spec.loader is not None:
                module = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(module)
        if module is None and mode == "native":
            raise ImportError(
                f"SWARM_KERNELS=native but there is no current native build at {path} "
                "(build it with `python -m swarm.runtime.warmup`)"
            )
    _loaded[mode] = module
    return module


def twin(module: str, name: str) -> Callable[..., Any]:
    """Kernel ``name`` of twin module ``module`` (one of :data:`TWIN_MODULES`): the native
    entry point, argument-checked, when the build is current; else the numba twin itself."""
    fn = native_kernel(module, name)
    if fn is not None:
        return fn
    kernel: Callable[..., Any] = getattr(importlib.import_module(module), name)
    return kernel


def native_kernel(module: str, name: str) -> Callable[..., Any] | None:
    """The argument-checked native entry point ``name`` of twin module ``module``, or ``None``
    when there is no current build (the caller then uses its own fallback)."""
    native = load()
    if native is None:
        return None
    fn = getattr(native, name, None)
    if fn is None:
        return None
    return _checked(name, fn, _signatures(module)[name])


def _signatures(module: str) -> dict[str, str]:
    """``AOT_EXPORTS`` of ``module``, read from its source (importing it would import numba)."""
    import ast

    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    tree = ast.parse(Path(spec.origin).read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "AOT_EXPORTS" for t in node.targets
        ):
            value = ast.literal_eval(node.value)
            assert isinstance(value, dict)
            return {str(k): str(v) for k, v in value.items()}
    raise ImportError(f"{module} has no AOT_EXPORTS")


def _split_top(text: str) -> list[str]:
    """``text`` split at the commas that are not inside brackets or parentheses."""
    out: list[str] = []
    depth = 0
    cur = ""
    for ch in text:
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        out.append(cur.strip())
    return out


def parse_signature(signature: str) -> list[tuple[np.dtype[Any], int, bool] | None]:
    """The arguments of a numba signature ``"ret(arg, ...)"``: ``(dtype, ndim, C-contiguous)``
    per array argument, ``None`` per scalar. Only the type codes of :data:`_DTYPES`."""
    text = signature.strip()
    if not text.endswith(")"):
        raise ValueError(f"not a signature: {signature!r}")
    depth = 0
    start = -1
    for i in range(len(text) - 1, -1, -1):  # the argument list is the last (...) group
        if text[i] in ")]":
            depth += 1
        elif text[i] in "([":
            depth -= 1
            if depth == 0:
                start = i
                break
    if start <= 0:
        raise ValueError(f"not a signature: {signature!r}")
    args = text[start + 1 : -1]
    out: list[tuple[np.dtype[Any], int, bool] | None] = []
    for arg in _split_top(args):
        if "[" in arg:
            code, dims = arg.split("[", 1)
            dims = dims.rstrip("]")
            out.append((_DTYPES[code.strip()], len(dims.split(",")), "::1" in dims))
        else:
            if arg not in _DTYPES:
                raise ValueError(f"unknown type {arg!r} in {signature!r}")
            out.append(None)
    return out


def _coerce(name: str, index: int, value: Any, dtype: np.dtype[Any], ndim: int) -> Any:
    arr = np.ascontiguousarray(value, dtype=dtype)
    if arr.ndim != ndim:
        raise TypeError(f"kernel {name}: argument {index} must be {ndim}-D, got shape {arr.shape}")
    return arr


def _checked(name: str, fn: Callable[..., Any], signature: str) -> Callable[..., Any]:
    """``fn`` behind a generated wrapper that makes every array argument conform to
    ``signature`` (see the module docstring)."""
    spec = parse_signature(signature)
    names = [f"a{i}" for i in range(len(spec))]
    lines = [f"def {name}({', '.join(names)}):"]
    env: dict[str, Any] = {"_fn": fn, "_coerce": _coerce, "_nd": np.ndarray}
    for i, s in enumerate(spec):
        if s is None:
            continue
        dtype, ndim, _contig = s
        env[f"_t{i}"] = dtype
        a = names[i]
        lines.append(
            f"    if {a}.__class__ is not _nd or {a}.dtype != _t{i} or {a}.ndim != {ndim} "
            f"or not {a}.flags.c_contiguous:\n"
            f"        {a} = _coerce({name!r}, {i}, {a}, _t{i}, {ndim})"
        )
    lines.append(f"    return _fn({', '.join(names)})")
    exec("\n".join(lines), env)  # a fixed template over validated names
    wrapper: Callable[..., Any] = env[name]
    wrapper.__doc__ = f"native build of {name}: {signature}"
    return wrapper
