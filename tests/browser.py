"""A real headless Chromium for the page tests, driven over the DevTools protocol on a pipe.

Chromium is started with ``--remote-debugging-pipe``: commands are JSON objects written to its
file descriptor 3, each terminated by a NUL byte, and answers and events come back on descriptor
4. No websocket library and no browser download is needed: Debian's ``chromium`` package
(``make test-browser`` installs it, as does ``.ci/run``). :func:`chromium_or_skip` skips a test
with the reason when no Chromium is there.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
    "--mute-audio",
]


def chromium_path() -> str | None:
    """The Chromium executable (``SWARM_CHROMIUM`` or ``chromium`` on PATH), or ``None``."""
    env = os.environ.get("SWARM_CHROMIUM")
    if env:
        return env
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def chromium_or_skip() -> str:
    """The Chromium executable; skips the test when there is none."""
    exe = chromium_path()
    if exe is None:
        pytest.skip(
            "no Chromium: `make test-browser` installs Debian's chromium (as root), "
            "or set SWARM_CHROMIUM"
        )
    return exe


class Browser:
    """One headless Chromium with one page (tab); ended by pid in :meth:`close`."""

    def __init__(self, exe: str, *, width: int = 1000, height: int = 700) -> None:
        self._profile = tempfile.mkdtemp(prefix="swarm-chromium-")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        # the child's descriptor 3 reads our commands, its 4 writes the answers
        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self._profile}", f"--window-size={width},{height}",
             "--remote-debugging-pipe", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(3, 4), preexec_fn=_dup_pipes(to_child_r, from_child_w),
            start_new_session=True,
        )  # fmt: skip
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []
        self.session = ""
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"
        ]
        self.call("Page.enable")
        self.call("Runtime.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
        )

    # ------------------------------------------------------------------ protocol
    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            if time.monotonic() > deadline:
                raise TimeoutError("no answer from Chromium")
            if self.proc.poll() is not None:
                raise RuntimeError(f"Chromium exited with {self.proc.returncode}")
            import select

            ready, _, _ = select.select([self._from_child], [], [], 0.2)
            if ready:
                chunk = os.read(self._from_child, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed its pipe")
                self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return dict(json.loads(raw))

    def call(self, method: str, params: dict[str, Any] | None = None, timeout: float = 30) -> Any:
        """Send one command (to the page once attached) and return its result."""
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if self.session and not method.startswith("Target."):
            msg["sessionId"] = self.session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            got = self._read_message(deadline)
            if got.get("id") == self._id:
                if "error" in got:
                    raise RuntimeError(f"{method}: {got['error']}")
                return got.get("result", {})
            if "method" in got:
                self.events.append(got)

    # ------------------------------------------------------------------ the page
    def open(self, url: str, timeout: float = 30) -> None:
        """Navigate to ``url`` and wait for its load event."""
        self.events.clear()
        self.call("Page.navigate", {"url": url})
        deadline = time.monotonic() + timeout
        while not any(e.get("method") == "Page.loadEventFired" for e in self.events):
            self._poll_events(deadline)

    def _poll_events(self, deadline: float) -> None:
        got = self._read_message(deadline)
        if "method" in got:
            self.events.append(got)

    def eval(self, expression: str) -> Any:
        """The value of a JavaScript ``expression`` in the page (JSON-serialisable)."""
        res = self.call(
            "Runtime.evaluate",
            {"expression": expression, "returnByValue": True, "awaitPromise": True},
        )
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def wait_until(self, expression: str, timeout: float, what: str) -> Any:
        """Evaluate ``expression`` until it is truthy (every 0.1 s); its value."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.eval(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                pytest.fail(f"timed out after {timeout:g} s waiting for {what}")
            time.sleep(0.1)

    def screenshot(self, path: Path) -> bytes:
        """A PNG of the page, also written to ``path``."""
        data = base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"})["data"])
        Path(path).write_bytes(data)
        return data

    def script_errors(self) -> list[str]:
        """Uncaught exceptions the protocol reported plus the page's own ``window.__errors``."""
        out = [
            str(e["params"]["exceptionDetails"].get("exception", {}).get("description")
                or e["params"]["exceptionDetails"].get("text"))
            for e in self.events
            if e.get("method") == "Runtime.exceptionThrown"
        ]  # fmt: skip
        out += [
            f"console.error: {e['params']['args']}"
            for e in self.events
            if e.get("method") == "Runtime.consoleAPICalled" and e["params"]["type"] == "error"
        ]
        out += list(self.eval("window.__errors || []") or [])
        return out

    def close(self) -> None:
        """End Chromium (its process group, by pid) and remove its profile."""
        try:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, 15)
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.killpg(self.proc.pid, 9)
                    self.proc.wait()
        finally:
            os.close(self._to_child)
            os.close(self._from_child)
            shutil.rmtree(self._profile, ignore_errors=True)


def _dup_pipes(read_fd: int, write_fd: int) -> Any:
    def run() -> None:  # in the child, before exec: its fds 3 and 4 become our pipes
        import fcntl

        r = fcntl.fcntl(read_fd, fcntl.F_DUPFD, 100)
        w = fcntl.fcntl(write_fd, fcntl.F_DUPFD, 100)
        os.dup2(r, 3, inheritable=True)
        os.dup2(w, 4, inheritable=True)

    return run


def png_stats(data: bytes) -> tuple[int, float]:
    """Distinct colours and the share of the most common colour in a PNG (blank = 1 colour)."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).reshape(-1, 3)
    _, counts = np.unique(img, axis=0, return_counts=True)
    return len(counts), float(counts.max() / counts.sum())


def png_difference(a: bytes, b: bytes) -> float:
    """Share of pixels that differ between two PNGs of the same size."""
    import io

    import numpy as np
    from PIL import Image

    ia = np.asarray(Image.open(io.BytesIO(a)).convert("RGB"), dtype=np.int16)
    ib = np.asarray(Image.open(io.BytesIO(b)).convert("RGB"), dtype=np.int16)
    if ia.shape != ib.shape:
        return 1.0
    return float(np.mean(np.any(ia != ib, axis=-1)))
