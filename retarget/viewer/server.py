"""A meshcat server process bound to one host and port, and the client window that talks to it.

meshcat's own ``meshcat-server`` picks its ports itself and its web server listens on every
interface. :class:`MeshcatServer` instead starts ``python -m retarget.viewer.server`` which
runs meshcat's :class:`~meshcat.servers.zmqserver.ZMQWebSocketBridge` with

* the web (HTTP + websocket) server bound to ``host`` (default ``127.0.0.1``) and ``port``
  (default: the first free one from 7000), failing clearly when a given port is taken;
* the ZeroMQ command socket always on ``127.0.0.1`` at a port the system picks.

The child process stops when its parent does (it polls the parent's pid).
"""

from __future__ import annotations

import argparse
import atexit
import errno
import os
import selectors
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, cast

import tornado.ioloop
import tornado.web
import umsgpack
import zmq
from meshcat.servers import zmqserver

from retarget.errors import ViewerError
from retarget.teleop.exposure import warn_if_exposed

if TYPE_CHECKING:  # typing.Self is Python 3.11+: only the type checker reads it
    from typing import Self

DEFAULT_HOST = "127.0.0.1"
FIRST_WEB_PORT = 7000
START_TIMEOUT_S = 30.0
REPLY_TIMEOUT_MS = 20000
_EXIT_PORT_IN_USE = 3
_EXIT_BAD_HOST = 4


def check_port(port: int | None) -> int | None:
    """``port`` if it is None or a valid TCP port (1-65535), else :class:`ViewerError`."""
    if port is not None and not (1 <= port <= 65535):
        raise ViewerError(f"--port {port}: not a TCP port; give a number from 1 to 65535")
    return port


def browser_url(host: str, port: int) -> str:
    """The viewer page of a server on ``host:port``; an IPv6 address goes in brackets
    (``http://[::1]:7000/static/``), as URLs require."""
    shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
    return f"http://{shown}:{port}/static/"


class ZmqWindow:
    """The client side of a meshcat server: sends meshcat commands over ZeroMQ.

    Plays the role of :class:`meshcat.visualizer.ViewerWindow` (``meshcat.Visualizer(window=...)``
    accepts it) without printing, and with a reply timeout so a dead server raises
    :class:`ViewerError` instead of blocking forever. It talks to the server's REP socket
    through a DEALER socket, so :meth:`send_many` can pipeline a frame's transforms (send all,
    then collect the replies) instead of waiting a round trip for each.
    """

    def __init__(self, zmq_url: str, web_url: str) -> None:
        self.zmq_url = zmq_url
        self.web_url = web_url
        self._context: Any = zmq.Context.instance()
        self._socket = self._context.socket(zmq.DEALER)
        self._socket.setsockopt(zmq.RCVTIMEO, REPLY_TIMEOUT_MS)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.connect(zmq_url)
        self.timeout_s = REPLY_TIMEOUT_MS / 1000

    def set_timeout(self, seconds: float) -> None:
        """Wait at most ``seconds`` for each reply (default :data:`REPLY_TIMEOUT_MS`); a live
        sink uses a short one so that a dead server is noticed quickly. Call it from the
        thread that uses the window."""
        self._socket.setsockopt(zmq.RCVTIMEO, max(1, round(seconds * 1000)))
        self.timeout_s = seconds

    def _receive(self) -> bytes:
        try:
            reply: list[bytes] = self._socket.recv_multipart()
        except zmq.error.Again:
            raise ViewerError(
                f"the meshcat server at {self.zmq_url} did not answer within "
                f"{self.timeout_s:g} s; it has stopped or is overloaded"
            ) from None
        return reply[-1]

    def _request(self, frames: list[bytes]) -> bytes:
        self._socket.send_multipart([b"", *frames])
        return self._receive()

    def send(self, command: Any) -> None:
        """Send one meshcat command (``SetObject``, ``SetTransform``, ...)."""
        data = command.lower()
        self.send_lowered(data["type"], data["path"], umsgpack.packb(data))

    def send_lowered(self, kind: str, path: str, packed: bytes) -> None:
        """Send a command already packed with msgpack and wait for the server's reply."""
        self._request([kind.encode(), path.encode(), packed])

    def send_many(self, commands: list[tuple[str, str, bytes]]) -> None:
        """Send packed commands ``(kind, path, packed)`` back to back, then collect every
        reply: one round trip's latency for the whole batch."""
        for kind, path, packed in commands:
            self._socket.send_multipart([b"", kind.encode(), path.encode(), packed])
        for _ in commands:
            self._receive()

    def get_scene(self) -> str:
        """The server's scene as a static HTML page (meshcat's ``static_html``)."""
        return self._request([b"get_scene"]).decode("utf-8")

    def close(self) -> None:
        """Close the socket."""
        self._socket.close(linger=0)


class MeshcatServer:
    """A meshcat server child process; ``web_url`` is what a browser opens.

    ``host`` is the address the web server binds to (``127.0.0.1`` keeps it on this machine;
    ``0.0.0.0`` serves every interface; any address that is not a loopback one gets one
    warning on stderr naming it, once the server is up). ``port`` None picks the first free port from 7000.
    Raises :class:`ViewerError` when the port is taken or the host cannot be bound.
    Use as a context manager or call :meth:`close`.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int | None = None) -> None:
        check_port(port)
        self.host = host
        self._stderr: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115 (closed in close())
        args = [sys.executable, "-u", "-m", "retarget.viewer.server", "--host", host]
        args += ["--parent-pid", str(os.getpid())]
        if port is not None:
            args += ["--port", str(port)]
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
        self.proc = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=self._stderr, stdin=subprocess.DEVNULL, env=env
        )
        atexit.register(self.close)
        try:
            info = self._read_startup(port)
        except BaseException:
            self.close()
            raise
        self.zmq_url = info["zmq_url"]
        self.port = int(info["port"])
        self.web_url = browser_url(host, self.port)
        shown = f"[{host}]" if ":" in host and not host.startswith("[") else host
        warn_if_exposed(f"{shown}:{self.port}", "the viewer's web server")

    def _read_startup(self, port: int | None) -> dict[str, str]:
        assert self.proc.stdout is not None
        info: dict[str, str] = {}
        selector = selectors.DefaultSelector()
        selector.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + START_TIMEOUT_S
        buffer = b""
        while not {"zmq_url", "web_url", "port"} <= info.keys():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ViewerError(
                    f"the meshcat server did not start within {START_TIMEOUT_S:.0f} s"
                )
            if not selector.select(timeout=min(remaining, 0.5)):
                if self.proc.poll() is not None:
                    break
                continue
            chunk = os.read(self.proc.stdout.fileno(), 4096)
            if not chunk:
                break
            buffer += chunk
            *lines, rest = buffer.split(b"\n")
            buffer = rest
            for line in lines:
                key, sep, value = line.decode("utf-8", "replace").strip().partition("=")
                if sep:
                    info[key] = value
        selector.close()
        if {"zmq_url", "web_url", "port"} <= info.keys():
            return info
        code = self.proc.wait(timeout=10)
        where = f"{self.host}:{port}" if port is not None else f"{self.host}"
        if code == _EXIT_PORT_IN_USE:
            raise ViewerError(
                f"port {port} on {self.host} is already in use; choose another with --port, "
                "or leave --port out to take the first free port from 7000"
            )
        if code == _EXIT_BAD_HOST:
            raise ViewerError(
                f"cannot serve on host {self.host!r}: {info.get('error', 'address not available')}"
                "; give an address of this machine (127.0.0.1, or 0.0.0.0 for every interface)"
            )
        self._stderr.seek(0)
        tail = self._stderr.read().decode("utf-8", "replace").strip().splitlines()[-1:]
        raise ViewerError(
            f"the meshcat server on {where} exited with code {code}"
            + (f": {tail[0]}" if tail else "")
        )

    def window(self) -> ZmqWindow:
        """A new client connection to this server."""
        return ZmqWindow(self.zmq_url, self.web_url)

    @property
    def running(self) -> bool:
        """True while the server process is alive."""
        return self.proc.poll() is None

    def close(self) -> None:
        """Stop the server process (idempotent)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None and not self.proc.stdout.closed:
            self.proc.stdout.close()
        if not self._stderr.closed:
            self._stderr.close()
        atexit.unregister(self.close)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return f"MeshcatServer({getattr(self, 'web_url', self.host)!r}, {state})"


# ---------------------------------------------------------------------------- child process
class ServedViewer:
    """What a viewer that may own a meshcat server (``server``, started for it) and a
    ``window`` (its connection) does on closing; a context manager that closes on exit."""

    window: Any
    server: MeshcatServer | None

    @classmethod
    def _served(cls, host: str, port: int | None, *args: Any, **options: Any) -> Self:
        """A viewer (``cls(*args, window=..., **options)``) drawing into a meshcat server
        started for it on ``host:port`` (stopped again when the viewer cannot be built)."""
        server = MeshcatServer(host=host, port=port)
        try:
            viewer: Self = cast(Any, cls)(*args, window=server.window(), **options)
        except BaseException:
            server.close()
            raise
        viewer.server = server
        return viewer

    @property
    def url(self) -> str | None:
        """The browser URL of the live view (None for an in-memory scene)."""
        return getattr(self.window, "web_url", None)

    def close(self) -> None:
        """Close the connection and stop the server this viewer started."""
        close = getattr(self.window, "close", None)
        if callable(close) and self.server is not None:
            close()
        if self.server is not None:
            self.server.close()
            self.server = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _serve(host: str, port: int | None, parent_pid: int | None) -> int:
    class BoundApplication(tornado.web.Application):
        """meshcat's web application, listening on ``host`` only."""

        def listen(self, port: int, address: str | None = None, **kwargs: Any) -> Any:
            return super().listen(port, address=host, **kwargs)

    class Bridge(zmqserver.ZMQWebSocketBridge):
        """The bridge with a bound web server and a system-chosen local ZeroMQ port."""

        def make_app(self) -> tornado.web.Application:
            return BoundApplication(
                [
                    (
                        r"/static/(.*)",
                        zmqserver.StaticFileHandlerNoCache,
                        {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML},
                    ),
                    (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
                ]
            )

        def setup_zmq(self, url: str) -> tuple[Any, Any, str]:
            sock = self.context.socket(zmq.REP)
            sock.bind(url)
            endpoint = sock.getsockopt(zmq.LAST_ENDPOINT).decode()
            stream = zmqserver.ZMQStream(sock)
            stream.on_recv(self.handle_zmq)
            return sock, stream, endpoint

    try:
        socket.getaddrinfo(host, None)
    except socket.gaierror as exc:
        print(f"error={exc}", flush=True)
        return _EXIT_BAD_HOST
    try:
        if port is None:
            bridge = None
            for candidate in range(FIRST_WEB_PORT, FIRST_WEB_PORT + 1000):
                try:
                    bridge = Bridge(zmq_url="tcp://127.0.0.1:*", host=host, port=candidate)
                    break
                except OSError as exc:
                    if exc.errno != errno.EADDRINUSE:
                        raise
            if bridge is None:
                print("error=no free port", flush=True)
                return _EXIT_PORT_IN_USE
        else:
            bridge = Bridge(zmq_url="tcp://127.0.0.1:*", host=host, port=port)
    except OSError as exc:
        print(f"error={exc}", flush=True)
        return _EXIT_PORT_IN_USE if exc.errno == errno.EADDRINUSE else _EXIT_BAD_HOST
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    print(f"port={bridge.fileserver_port}", flush=True)
    if parent_pid is not None:

        def check_parent() -> None:
            try:
                os.kill(parent_pid, 0)
            except OSError:
                tornado.ioloop.IOLoop.current().stop()

        tornado.ioloop.PeriodicCallback(check_parent, 1000).start()
    bridge.run()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Child entry point: ``python -m retarget.viewer.server --host H [--port P]``."""
    parser = argparse.ArgumentParser(description="meshcat server bound to one host and port")
    parser.add_argument("--host", default=DEFAULT_HOST)
    parser.add_argument("--port", type=int, default=None)
    parser.add_argument("--parent-pid", type=int, default=None)
    args = parser.parse_args(argv)
    return _serve(args.host, args.port, args.parent_pid)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
