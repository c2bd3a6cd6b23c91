"""Build the native kernels: every ``AOT_EXPORTS`` entry of the twin modules, ahead of time.

``numba.pycc`` compiles the very functions of the twin modules (:data:`swarm.core.native.
TWIN_MODULES`) into one extension module named by :func:`swarm.core.native.fingerprint`, in
:func:`swarm.core.native.cache_dir`. It needs numba and a C compiler (``cc``/``gcc`` and the
Python headers) at build time only. The build goes to a temporary folder and is renamed into
place, so concurrent builders never expose half a file. Called by
:func:`swarm.runtime.warmup.warm_caches` (``make .venv``, ``swarm run``).
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

from swarm.core import native

__all__ = ["build_native"]


def build_native(*, force: bool = False, quiet: bool = True) -> Path | None:
    """Build the current native kernels unless already built (``force``: build again).

    Returns the path of the build, or ``None`` when it could not be built (the reason on stderr;
    the processes then run the numba JIT twins)."""
    fp = native.fingerprint()
    target = native.build_path(fp)
    if target.is_file() and not force:
        return target
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numba.pycc announces its deprecation
            from numba.pycc import CC  # type: ignore[attr-defined]

            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix="build-", dir=target.parent))
            try:
                cc = CC(native.module_name(fp))  # type: ignore[no-untyped-call]
                cc.output_dir = str(tmp)
                cc.verbose = False
                cc.target_cpu = "host"  # the same code numba's JIT would generate here
                seen: dict[str, str] = {}
                for modname in native.TWIN_MODULES:
                    module = importlib.import_module(modname)
                    for name, signature in module.AOT_EXPORTS.items():
                        if name in seen:
                            raise ValueError(f"{name} is exported by {seen[name]} and {modname}")
                        seen[name] = modname
                        export = cc.export(name, signature)  # type: ignore[no-untyped-call]
                        export(getattr(module, name).py_func)
                sink = io.StringIO()
                with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                    cc.compile()
                built = list(tmp.glob(f"{native.module_name(fp)}*"))
                if len(built) != 1:
                    raise RuntimeError(f"expected one extension module in {tmp}, got {built}")
                os.replace(built[0], target)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    except Exception as exc:  # no compiler, no pycc: the JIT twins still work
        print(f"swarm: native kernels not built ({type(exc).__name__}: {exc}); "
              "processes use numba's JIT", file=sys.stderr)  # fmt: skip
        return None
    if not quiet:
        print(f"swarm: native kernels built in {time.perf_counter() - t0:.1f} s: {target}")
    return target


if __name__ == "__main__":
    built = build_native(force="--force" in sys.argv, quiet=False)
    sys.exit(0 if built is not None else 1)
