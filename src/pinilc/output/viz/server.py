"""Meshcat itself, imported lazily (the ``viz`` extra), and its server process on 127.0.0.1.

A :class:`Viewer` without ``zmq_url`` starts a :class:`MeshcatServer`: meshcat's server in a
subprocess (``python -m pinilc.output.viz``) whose HTTP and WebSocket port listens on
127.0.0.1 only, and which exits when the process that started it dies, also by SIGKILL (it
checks every :data:`WATCHDOG_PERIOD` seconds).

Who can reach it: the ZMQ channel (which reads and changes the whole scene) is a Unix socket
``ipc://<dir>/zmq`` in a directory of mode 0700 (``tempfile.mkdtemp``), so only its owner's
processes (and root) can connect; the WebSocket and the page answer only requests whose
``Host`` header names a loopback host (127.0.0.1, localhost, [::1]): a page of another site
that a DNS rebinding points at 127.0.0.1 gets 403. And, since any local user can reach a port
on 127.0.0.1, every request to the page, its scripts or the WebSocket must carry the server's
token (:data:`TOKEN_PARAMETER`, ``secrets.token_urlsafe``, made in the server process and
known only to the process that started it): in the query of the URL the server reports
(``.../static/?token=...``), or in the cookie the first request with it sets; the page served
passes it on to its script and its WebSocket itself. Any other request gets 403.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import hmac
import os
import pathlib
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings

from pinilc.errors import OptionalDependencyError, PinilcError
from pinilc.validation import check_positive

__all__ = ["LOOPBACK", "LOOPBACK_HOSTS", "SERVER_START_TIMEOUT", "TOKEN_PARAMETER",
           "WATCHDOG_PERIOD", "MeshcatServer", "is_loopback_host", "page_with_token"]

#: The host names a request to the page or the WebSocket may give in its ``Host`` header.
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]", "::1")


def is_loopback_host(host: str) -> bool:
    """True for a ``Host`` header (or an origin's netloc) naming a loopback host, any port."""
    host = (host or "").strip().lower()
    if host.startswith("["):
        name = host.split("]", 1)[0] + "]"
    else:
        name = host.rsplit(":", 1)[0] if host.count(":") == 1 else host
    return name in LOOPBACK_HOSTS

#: The address every socket of a :class:`MeshcatServer` listens on.
LOOPBACK = "127.0.0.1"
#: The query parameter (and the prefix of the cookie's name) that carries the server's token.
TOKEN_PARAMETER = "token"
#: Characters of the token: ``secrets.token_urlsafe(TOKEN_BYTES)`` (256 random bits).
TOKEN_BYTES = 32
#: How often a :class:`MeshcatServer` checks that the process that started it is alive [s].
WATCHDOG_PERIOD = 0.2
#: How long :class:`MeshcatServer` waits for the server to report its addresses [s].
SERVER_START_TIMEOUT = 60.0
_SOCKET_DIR_PREFIX = "pinilc-meshcat-"


def page_with_token(page: str, token: str) -> str:
    """meshcat's viewer page (``index.html``) passing ``token`` on: to its script
    (``main.min.js?token=...``) and to its WebSocket (``ws://<host>/?token=...``), so that it
    works where the cookie is not sent (the page in another site's frame, as in a notebook).
    A page without those two places is returned unchanged (the cookie then carries the token).
    """
    query = f"?{TOKEN_PARAMETER}={token}"
    page = page.replace('src="main.min.js"', f'src="main.min.js{query}"')
    return page.replace("viewer.connect();",
                        f'viewer.connect("ws://" + location.host + "/{query}");')


def _meshcat():
    """Import meshcat lazily (the ``viz`` extra)."""
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
            import meshcat.path
            import meshcat.transformations
    except ImportError as e:
        raise OptionalDependencyError("meshcat", "viz", "The meshcat viewer") from e
    return meshcat


class MeshcatServer:
    """Meshcat's server in a subprocess, listening on 127.0.0.1 only, that dies with its parent.

    meshcat 0.3.2's ``ZMQWebSocketBridge`` calls tornado's ``app.listen(port)`` without an
    address, which binds every interface. This runs ``python -m pinilc.output.viz --parent
    <pid>``: the same bridge with ``listen(port, address="127.0.0.1")``, only loopback
    ``Host`` headers with the server's token answered (:attr:`web_url` carries it), and its
    ZMQ socket a Unix socket in a 0700 directory (module
    docstring), plus a watchdog that stops the server once its parent process is gone (checked
    every :data:`WATCHDOG_PERIOD` seconds; unlike a handler in the parent this also works when
    the parent is killed by SIGKILL). :meth:`stop` also runs at interpreter exit, so a parent
    that exits normally leaves no server behind.

    Parameters
    ----------
    timeout : float, optional
        How long to wait for the server to report its addresses [s].

    Attributes
    ----------
    process : subprocess.Popen
    zmq_url : str
        Where :class:`meshcat.Visualizer` connects: ``"ipc:///tmp/pinilc-meshcat-XXXX/zmq"``,
        a Unix socket in a directory of mode 0700.
    web_url : str
        The viewer page with the server's token, e.g.
        ``"http://127.0.0.1:7000/static/?token=..."`` (the page, its script and its WebSocket
        answer 403 without it).

    Raises
    ------
    PinilcError
        If the server exits or stays silent during ``timeout`` (the message holds its stderr).
    """

    def __init__(self, timeout: float = SERVER_START_TIMEOUT):
        timeout = check_positive("timeout", timeout, unit="[s]")
        env = dict(os.environ)
        src = str(pathlib.Path(__file__).resolve().parents[3])  # the child imports this pinilc
        env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH")) if p)
        self._stderr = tempfile.TemporaryFile()
        self.zmq_url = self.web_url = ""
        # a session of its own: Ctrl-C in a terminal or notebook reaches the parent only, which
        # stops the server in close()/atexit; the watchdog covers a parent that cannot
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "pinilc.output.viz", "--parent", str(os.getpid())],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._stderr, env=env,
            start_new_session=True)
        atexit.register(self.stop)
        found = self._read_addresses(timeout)
        if set(found) != {"zmq_url", "web_url"}:
            self.stop(keep_log=True)
            self._stderr.seek(0)
            log = self._stderr.read().decode("utf-8", "replace")[-3000:]
            self._stderr.close()
            raise PinilcError(f"the meshcat server (pid {self.process.pid}) did not report its "
                              f"addresses within {timeout:g} s (exit code "
                              f"{self.process.returncode}); its stderr:\n{log}")
        self.zmq_url, self.web_url = found["zmq_url"], found["web_url"]

    def _read_addresses(self, timeout: float) -> dict:
        found = {}

        def read():
            for raw in self.process.stdout:
                key, _, value = raw.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    found[key] = value
                if len(found) == 2:
                    return

        reader = threading.Thread(target=read, name="meshcat-server-addresses", daemon=True)
        reader.start()
        reader.join(timeout)
        if reader.is_alive():  # silent server: stop it, which ends the read with EOF
            self.process.kill()
            reader.join(10.0)
        self.process.stdout.close()  # the server writes nothing more to it
        return dict(found)

    @property
    def pid(self) -> int:
        return self.process.pid

    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, keep_log: bool = False) -> None:
        """Kill the server, wait for it and remove its socket directory (idempotent)."""
        atexit.unregister(self.stop)
        if self.process.poll() is None:
            self.process.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=10)
        if self.zmq_url.startswith("ipc://"):
            folder = pathlib.Path(self.zmq_url[len("ipc://"):]).parent
            if folder.name.startswith(_SOCKET_DIR_PREFIX):
                shutil.rmtree(folder, ignore_errors=True)
        if not keep_log:
            self._stderr.close()


def _server_main(argv=None) -> int:
    """``python -m pinilc.output.viz --parent PID``: the process :class:`MeshcatServer` starts.

    Prints ``zmq_url=...`` and ``web_url=...?token=...`` on stdout (the only place the token
    is told), then serves until the process ``PID`` is no longer its parent (it died and this
    process was re-parented).
    """
    parser = argparse.ArgumentParser(
        prog="python -m pinilc.output.viz",
        description="meshcat server on 127.0.0.1 that exits with its parent process")
    parser.add_argument("--parent", type=int, required=True,
                        help="pid of the process that started the server")
    args = parser.parse_args(argv)
    if os.getppid() != args.parent:
        print(f"parent process {args.parent} is already gone", file=sys.stderr)
        return 3
    _meshcat()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import tornado.ioloop
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

    import tornado.web
    from meshcat.servers.zmqserver import (
        VIEWER_HTML,
        VIEWER_ROOT,
        StaticFileHandlerNoCache,
        WebSocketHandler,
    )

    token = secrets.token_urlsafe(TOKEN_BYTES)
    cookie = {"name": TOKEN_PARAMETER}  # made port-specific once the port is known
    with open(os.path.join(VIEWER_ROOT, VIEWER_HTML), encoding="utf-8") as f:
        page = page_with_token(f.read(), token)

    def refusal(handler) -> str | None:
        """Why ``handler``'s request is refused (None: answered); sets the cookie on the first
        request that brings the token in its query."""
        if not is_loopback_host(handler.request.host):  # DNS rebinding: a foreign Host
            return "Host is not a loopback address"
        given = handler.get_query_argument(TOKEN_PARAMETER, None)
        if given is not None and hmac.compare_digest(given.encode("utf-8", "replace"),
                                                     token.encode()):
            handler.set_cookie(cookie["name"], token, httponly=True, samesite="Strict")
            return None
        kept = handler.get_cookie(cookie["name"])
        if kept is not None and hmac.compare_digest(kept.encode("utf-8", "replace"),
                                                    token.encode()):
            return None
        return "the viewer's token is missing or wrong: open the URL pinilc printed"

    def refuse(handler) -> bool:
        """Answer 403 with the reason when :func:`refusal` refuses the request (tornado then
        calls no ``get``); False when it is let in."""
        why = refusal(handler)
        if why is None:
            return False
        handler.set_status(403)
        handler.set_header("Content-Type", "text/plain; charset=UTF-8")
        handler.finish(f"403 Forbidden: {why}\n")
        return True

    class LoopbackFiles(StaticFileHandlerNoCache):
        """The page's files (its script), to requests with the token."""

        def prepare(self):
            if refuse(self):
                return None
            return super().prepare()

    class LoopbackPage(tornado.web.RequestHandler):
        """The viewer page passing the token on (:func:`page_with_token`), to requests with
        it."""

        def prepare(self):
            if refuse(self):
                return
            self.set_header("Cache-Control", "no-store, no-cache, must-revalidate, max-age=0")
            self.set_header("Content-Type", "text/html; charset=UTF-8")

        def get(self, path):
            self.finish(page)

        def head(self, path):
            self.finish()

    class LoopbackWebSocket(WebSocketHandler):
        async def get(self, *args, **kwargs):
            if refuse(self):
                return
            await super().get(*args, **kwargs)

        def check_origin(self, origin):
            import urllib.parse

            return super().check_origin(origin) and \
                is_loopback_host(urllib.parse.urlsplit(origin).netloc)

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge, its HTTP/WebSocket port bound to 127.0.0.1 only, answering
        loopback ``Host`` headers only.

        meshcat 0.3.2 calls ``self.app.listen(port)`` without an address, which tornado
        binds on every interface; this app's ``listen`` adds the address.
        """

        def make_app(self):
            app = tornado.web.Application([
                (rf"/static/(|{re.escape(VIEWER_HTML)})", LoopbackPage),
                (r"/static/(.*)", LoopbackFiles, {"path": VIEWER_ROOT,
                                                  "default_filename": VIEWER_HTML}),
                (r"/", LoopbackWebSocket, {"bridge": self})])
            listen = app.listen

            def listen_on_loopback(port, **kwargs):
                return listen(port, address=LOOPBACK, **kwargs)

            app.listen = listen_on_loopback
            return app

    # the ZMQ channel: a Unix socket in a directory only this user can enter
    folder = tempfile.mkdtemp(prefix=_SOCKET_DIR_PREFIX)
    os.chmod(folder, 0o700)
    try:
        bridge = LoopbackBridge(zmq_url=f"ipc://{folder}/zmq", host=LOOPBACK)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    cookie["name"] = f"pinilc_viewer_{TOKEN_PARAMETER}_{bridge.fileserver_port}"
    # the URL the server reports (here and to meshcat's "url" request) carries the token
    bridge.web_url = f"{bridge.web_url}?{TOKEN_PARAMETER}={token}"

    def watchdog():
        if os.getppid() != args.parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(watchdog, 1000.0 * WATCHDOG_PERIOD).start()
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}", flush=True)
    # nobody reads stdout any more: a full pipe must not block the server
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    try:
        bridge.run()
    finally:
        bridge.zmq_socket.close(linger=0)
        shutil.rmtree(folder, ignore_errors=True)
    return 0
