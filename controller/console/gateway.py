"""The console's front door: one address for the page, ``/api/*``, the files, and the token.

viser serves its client and websocket on a loopback port of its own and has no hook for
routes of ours, so this server (websockets, the library viser itself runs on) stands in front
of it: it answers ``/api/status``, ``/api/console`` and ``/files/...`` itself, checks the
access token and the websocket's ``Origin`` (a page from another site must not reach the
Abort button), and passes the rest through to viser unchanged.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import mimetypes
import threading
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from http import HTTPStatus
from http.cookies import SimpleCookie
from pathlib import Path
from typing import Any

from websockets.asyncio.client import connect
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response
from websockets.typing import Subprotocol

TOKEN_COOKIE = "selscan_console_token"
FILE_SUFFIXES = frozenset({".html", ".ply", ".png", ".json", ".csv", ".txt", ".svg"})
ApiHandler = Callable[[dict[str, str]], Any]


def _response(status: HTTPStatus, body: bytes, content_type: str, **headers: str) -> Response:
    h = Headers({"Content-Type": content_type, "Content-Length": str(len(body)), **headers})
    return Response(status.value, status.phrase, h, body)


def _json(status: HTTPStatus, obj: Any) -> Response:
    body = json.dumps(obj).encode()
    return _response(status, body, "application/json", **{"Cache-Control": "no-store"})


def _text(status: HTTPStatus, text: str) -> Response:
    return _response(status, text.encode(), "text/plain; charset=utf-8")


class Gateway:
    """Serves the console at ``host:port`` in a thread of its own, in front of viser."""

    def __init__(
        self,
        host: str,
        port: int,
        viser_port: int,
        *,
        api: dict[str, ApiHandler],
        files: Callable[[str], Path | None],
        token: str | None = None,
    ) -> None:
        self.host, self.requested_port, self.viser_port = host, port, viser_port
        self.api, self.files, self.token = api, files, token
        self.port = port
        self._loop = asyncio.new_event_loop()
        self._server: Server | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="console-gateway", daemon=True)

    # ------------------------------------------------------------- life cycle
    def start(self) -> None:
        """Bind and serve; returns once the port is bound.

        Raises
        ------
        OSError
            When the address cannot be bound (in use, not this machine's).
        """
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)

        async def bind() -> Server:
            return await serve(
                self._proxy,
                self.host,
                self.requested_port,
                process_request=self._process_request,
                select_subprotocol=_viser_subprotocol,
                max_size=None,
                compression=None,
            )

        try:
            self._server = self._loop.run_until_complete(bind())
        except BaseException as err:  # reported to start()'s caller
            self._error = err
            self._ready.set()
            return
        self.port = int(self._server.sockets[0].getsockname()[1])
        self._ready.set()
        self._loop.run_forever()

    def stop(self) -> None:
        """Close the server and its connections."""
        if self._server is None or not self._thread.is_alive():
            return

        async def close() -> None:
            if self._server is not None:
                self._server.close()
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(self._server.wait_closed(), 2.0)
            # a browser that stopped reading may still hold a handler: end it, not the loop
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self._loop.stop()

        asyncio.run_coroutine_threadsafe(close(), self._loop)
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self._loop.close()

    # ------------------------------------------------------------- HTTP
    def _authorised(self, request: Request, query: dict[str, str]) -> bool:
        if self.token is None:
            return True
        offered = query.get("token") or ""
        auth = request.headers.get("Authorization", "")
        if auth.startswith("Bearer "):
            offered = offered or auth[len("Bearer ") :]
        cookie = SimpleCookie(request.headers.get("Cookie", ""))
        if not offered and TOKEN_COOKIE in cookie:
            offered = cookie[TOKEN_COOKIE].value
        return hmac.compare_digest(offered.encode(), self.token.encode())

    async def _process_request(
        self, connection: ServerConnection, request: Request
    ) -> Response | None:
        path, _, raw_query = request.path.partition("?")
        query = dict(urllib.parse.parse_qsl(raw_query))
        if not self._authorised(request, query):
            return _text(
                HTTPStatus.FORBIDDEN,
                "this console needs its access token: open the URL selscan printed "
                "(it ends in ?token=...)",
            )
        if request.headers.get("Upgrade", "").lower() == "websocket":
            origin = request.headers.get("Origin")
            host = request.headers.get("Host", "")
            if origin is not None and urllib.parse.urlsplit(origin).netloc != host:
                return _text(HTTPStatus.FORBIDDEN, f"websocket from another site ({origin})")
            return None
        if path.startswith("/api/"):
            handler = self.api.get(path.removeprefix("/api/"))
            if handler is None:
                return _json(HTTPStatus.NOT_FOUND, {"error": f"no such endpoint {path}",
                                                    "endpoints": sorted(self.api)})  # fmt: skip
            try:
                return _json(HTTPStatus.OK, await asyncio.to_thread(handler, query))
            except LookupError as err:
                return _json(HTTPStatus.NOT_FOUND, {"error": str(err)})
        if path.startswith("/files/"):
            return await asyncio.to_thread(self._file, path.removeprefix("/files/"))
        response = await asyncio.to_thread(self._upstream, request.path)
        if self.token is not None and "token" in query:
            response.headers["Set-Cookie"] = (
                f"{TOKEN_COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"
            )
        return response

    def _file(self, relpath: str) -> Response:
        path = self.files(urllib.parse.unquote(relpath))
        if path is None or path.suffix.lower() not in FILE_SUFFIXES or not path.is_file():
            return _text(HTTPStatus.NOT_FOUND, f"no such session file: {relpath}")
        kind = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        if path.suffix.lower() == ".ply":
            kind = "application/octet-stream"
        return _response(HTTPStatus.OK, path.read_bytes(), kind)

    def _upstream(self, path: str) -> Response:
        url = f"http://127.0.0.1:{self.viser_port}{path}"
        try:
            with urllib.request.urlopen(url, timeout=10) as reply:
                body = reply.read()
                kind = reply.headers.get("Content-Type", "application/octet-stream")
                return _response(HTTPStatus.OK, body, kind)
        except urllib.error.HTTPError as err:
            return _text(HTTPStatus(err.code), err.reason)
        except OSError as err:
            return _text(HTTPStatus.BAD_GATEWAY, f"the 3D view is not answering: {err}")

    # ------------------------------------------------------------- websocket
    async def _proxy(self, browser: ServerConnection) -> None:
        """Pipe one browser's websocket to viser's and back until either side closes."""
        protocols = [browser.subprotocol] if browser.subprotocol else None
        try:
            async with connect(
                f"ws://127.0.0.1:{self.viser_port}",
                subprotocols=protocols,
                max_size=None,
                compression=None,
            ) as viewer:

                async def pipe(source: Any, sink: Any) -> None:
                    with contextlib.suppress(ConnectionClosed):
                        async for message in source:
                            await sink.send(message)

                tasks = [
                    asyncio.create_task(pipe(browser, viewer)),
                    asyncio.create_task(pipe(viewer, browser)),
                ]
                _, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
                for task in pending:
                    task.cancel()
        except (OSError, ConnectionClosed):
            return


def _viser_subprotocol(connection: ServerConnection, offered: Any) -> Subprotocol | None:
    """Accept the viser protocol version the browser offers (as viser's own server does)."""
    return next((Subprotocol(p) for p in offered if p.startswith("viser-v")), None)
