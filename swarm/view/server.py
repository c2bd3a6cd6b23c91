"""The live page of ``swarm view``, served by the standard library over HTTP.

Why no web framework: the view only *pushes* pictures one way, which Server-Sent Events do over
plain HTTP (the browser's ``EventSource`` reconnects by itself), and ``http.server`` serves them
with one thread per browser. A WebSocket library and an async server would add dependencies for
nothing the page needs.

* ``GET /`` the page (``web/live.html`` with the shared drawing inlined; nothing from a CDN);
* ``GET /stream`` the Server-Sent Events: the map, the planned paths (when they change) and
  frames (:meth:`~swarm.view.model.LiveModel.frame`);
* ``GET /state.json`` the newest frame, the paths and the map in one JSON object (for scripts).

Frames are made once by the observer loop (at most ``fps`` per second) and published here; each
browser's thread sends the newest one when it is free, skipping any it had no time for, so a slow
browser gets fewer frames and never holds anything up. At most :data:`MAX_CLIENTS` streams.
"""

from __future__ import annotations

import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

__all__ = ["MAX_CLIENTS", "ViewServer"]

MAX_CLIENTS = 32


class _Hub:
    """The newest frame, paths and map, with a condition that wakes the stream threads."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.frame: bytes = b""
        self.frame_version = 0
        self.paths: bytes = b""
        self.paths_version = -1
        self.map: bytes = b""
        self.map_version = -1
        self.clients = 0
        self.closed = False
        self.page = b""


class ViewServer:
    """The HTTP server of the live page on ``host:port`` (port 0: any free port), in a
    background thread; :meth:`publish` hands it new pictures."""

    def __init__(self, host: str, port: int, page: str) -> None:
        self.hub = _Hub()
        self.hub.page = page.encode("utf-8")
        hub = self.hub

        class Handler(_Handler):
            pass

        Handler.hub = hub
        self.httpd = ThreadingHTTPServer((host, port), Handler)
        self.httpd.daemon_threads = True
        self.host = host
        self.port = int(self.httpd.server_address[1])
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="swarm-view-http",
                                        kwargs={"poll_interval": 0.2}, daemon=True)  # fmt: skip
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address."""
        host = "127.0.0.1" if self.host in ("", "0.0.0.0") else self.host
        return f"http://{host}:{self.port}/"

    @property
    def clients(self) -> int:
        """Browsers streaming now."""
        return self.hub.clients

    def publish(
        self,
        frame: dict[str, Any],
        paths: dict[str, Any] | None = None,
        map_message: dict[str, Any] | None = None,
    ) -> None:
        """Hand over a new frame (and the paths / map when they changed)."""
        data = json.dumps(frame, separators=(",", ":")).encode()
        with self.hub.cond:
            self.hub.frame = data
            self.hub.frame_version += 1
            if paths is not None:
                self.hub.paths = json.dumps(paths, separators=(",", ":")).encode()
                self.hub.paths_version = int(paths["version"])
            if map_message is not None:
                self.hub.map = json.dumps(map_message, separators=(",", ":")).encode()
                self.hub.map_version = int(map_message["version"])
            self.hub.cond.notify_all()

    def close(self) -> None:
        """Stop serving and end every stream."""
        with self.hub.cond:
            self.hub.closed = True
            self.hub.cond.notify_all()
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(timeout=5)


class _Handler(BaseHTTPRequestHandler):
    hub: _Hub
    server_version = "swarm-view"

    def log_message(self, format: str, *args: Any) -> None:  # quiet
        return

    def _send(self, code: int, body: bytes, ctype: str) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:
        path = self.path.split("?", 1)[0]
        if path in ("/", "/index.html"):
            self._send(HTTPStatus.OK, self.hub.page, "text/html; charset=utf-8")
        elif path == "/state.json":
            hub = self.hub
            with hub.cond:
                parts = [b'"frame":' + (hub.frame or b"null"), b'"paths":' + (hub.paths or b"null"),
                         b'"map":' + (hub.map or b"null")]  # fmt: skip
            self._send(HTTPStatus.OK, b"{" + b",".join(parts) + b"}", "application/json")
        elif path == "/stream":
            self._stream()
        else:
            self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")

    def _stream(self) -> None:
        hub = self.hub
        with hub.cond:
            if hub.clients >= MAX_CLIENTS:
                busy = f"at most {MAX_CLIENTS} browsers at once\n".encode()
                self._send(HTTPStatus.SERVICE_UNAVAILABLE, busy, "text/plain")
                return
            hub.clients += 1
        try:
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Accel-Buffering", "no")
            self.end_headers()
            self.wfile.write(b"retry: 1000\n\n")
            self.wfile.flush()
            sent_frame, sent_paths, sent_map = 0, -1, -1
            while True:
                with hub.cond:
                    if not hub.closed and hub.frame_version == sent_frame:
                        hub.cond.wait(timeout=10.0)
                    if hub.closed:
                        return
                    out = []
                    if hub.map and hub.map_version != sent_map:
                        out.append(hub.map)
                        sent_map = hub.map_version
                    if hub.paths and hub.paths_version != sent_paths:
                        out.append(hub.paths)
                        sent_paths = hub.paths_version
                    if hub.frame_version != sent_frame and hub.frame:
                        out.append(hub.frame)
                        sent_frame = hub.frame_version
                # the socket write happens outside the lock: a slow browser blocks only itself
                if not out:
                    self.wfile.write(b": keep-alive\n\n")
                for data in out:
                    self.wfile.write(b"data: " + data + b"\n\n")
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, TimeoutError, OSError):
            return
        finally:
            with hub.cond:
                hub.clients -= 1
