"""The studio's ASGI application (Starlette): the page, the JSON API and the run socket.

Every request must carry the session's token: as ``?token=`` in the URL (the address the
command prints), as the header ``X-Studio-Token``, or as the cookie the page receives with
its first load. A request without it, the WebSocket included, is refused (HTTP 403; the
socket is closed with code 1008) before any route runs. Files are read and written only
inside the workspace (:class:`~.workspace.Workspace`). No route executes anything the page
sends: a diagram is data, built by the diagram-file loader (:mod:`.document`).

Routes (JSON in and out; errors are ``{"error": message}`` with status 400, 403 for a path
outside the workspace, 404 for a missing file):

=================================  ==========================================================
``GET /``                          the page
``GET /api/session``               workspace, the file given on the command line, formats
``GET /api/palette``               the block types (:func:`~.palette.palette`)
``GET /api/controller?name=``      the parameters of ``type = "Controller"`` with that name
``GET /api/files``                 the workspace's diagrams, FMUs, SSPs, results folders
``GET /api/open?path=``            a diagram file as a document, checked
``POST /api/check``                ``{document, path?}``: problems and ports
``POST /api/save``                 ``{document, path}``: written with ``to_toml``
``POST /api/export``               ``{document, path, format: svg|ssp, base?}``
``GET /api/file?path=``            a picture, archive or text file of the workspace
``GET /api/results?path=``         a ``reproduce`` output folder (:mod:`.results`)
``GET /api/trace?path=``           one trace of it, as scope data
``WS /ws/run``                     send ``{document, path?, mode}``; receive progress, then
                                   ``done`` or ``failed`` (:mod:`.runner`)
=================================  ==========================================================
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
from collections.abc import Awaitable, Callable
from http.cookies import SimpleCookie
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from .document import check_document, document_from_toml
from .palette import controller_parameters, palette
from .results import results_folder, trace_data
from .runner import StudioRun, failure_data, result_data
from .saving import EXPORT_FORMATS, export_document, save_document
from .workspace import OutsideWorkspaceError, Workspace, WorkspaceError

__all__ = ["STATIC", "TOKEN_COOKIE", "create_app"]

#: the built page (index.html and assets/), shipped in the package
STATIC = Path(__file__).parent / "static"
TOKEN_COOKIE = "nnpid_studio_token"
#: seconds between two progress messages of a run
PROGRESS_INTERVAL = 0.1
#: file suffixes ``/api/file`` serves, with their media types
_SERVED = {".png": "image/png", ".svg": "image/svg+xml", ".ssp": "application/zip",
           ".toml": "text/plain; charset=utf-8", ".csv": "text/csv; charset=utf-8",
           ".md": "text/markdown; charset=utf-8", ".fmu": "application/zip"}  # fmt: skip


class TokenGuard:
    """ASGI middleware: refuse every HTTP request and WebSocket without the token."""

    def __init__(self, app: Callable[..., Awaitable[None]], token: str) -> None:
        self.app = app
        self.token = token

    def _given(self, scope: dict[str, Any]) -> list[str]:
        given = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token", [])
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if "x-studio-token" in headers:
            given.append(headers["x-studio-token"])
        cookie = SimpleCookie()
        try:
            cookie.load(headers.get("cookie", ""))
        except Exception:  # noqa: BLE001 - a malformed cookie header carries no token
            pass
        if TOKEN_COOKIE in cookie:
            given.append(cookie[TOKEN_COOKIE].value)
        return given

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        if any(hmac.compare_digest(g.encode(), self.token.encode()) for g in self._given(scope)):
            return await self.app(scope, receive, send)
        if scope["type"] == "websocket":
            await receive()  # the connect event
            await send({"type": "websocket.close", "code": 1008, "reason": "no valid token"})
            return
        response = JSONResponse(
            {"error": "no valid token: open the address nnpid-cosim studio printed "
                      "(http://127.0.0.1:PORT/?token=...)"},
            status_code=403,
        )  # fmt: skip
        await response(scope, receive, send)


def _error(exc: Exception) -> JSONResponse:
    status = 403 if isinstance(exc, OutsideWorkspaceError) else 400
    if isinstance(exc, WorkspaceError) and "does not exist" in str(exc):
        status = 404
    return JSONResponse({"error": str(exc)}, status_code=status)


async def _body(request: Request, required: tuple[str, ...]) -> dict[str, Any]:
    try:
        body = json.loads(await request.body())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ValueError("the request body must be a JSON object") from None
    if not isinstance(body, dict):
        raise ValueError("the request body must be a JSON object")
    missing = [k for k in required if k not in body]
    if missing:
        raise ValueError(f"the request needs {', '.join(missing)}")
    return body


def _query(request: Request, key: str) -> str:
    value = request.query_params.get(key)
    if value is None:
        raise ValueError(f"the request needs ?{key}=")
    return value


class _Routes:
    """The route handlers over one workspace."""

    def __init__(self, workspace: Workspace, initial: str | None) -> None:
        self.ws = workspace
        self.initial = initial

    def _base(self, path: Any) -> Path:
        """The folder relative paths start from: that of the document's file."""
        if path is None:
            return self.ws.root
        return self.ws.resolve(path, must_exist=False, suffix=".toml").parent

    async def index(self, request: Request) -> Response:
        page = STATIC / "index.html"
        if not page.is_file():
            return HTMLResponse("the studio's page is not built (studio/: npm run build)", 500)
        response = FileResponse(page, media_type="text/html")
        token = request.app.state.token
        response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict")
        return response

    async def session(self, request: Request) -> Response:
        return JSONResponse({"workspace": str(self.ws.root), "file": self.initial,
                             "export_formats": list(EXPORT_FORMATS)})  # fmt: skip

    async def palette(self, request: Request) -> Response:
        return JSONResponse(await asyncio.to_thread(palette))

    async def controller(self, request: Request) -> Response:
        from ..files.block_registry import default_registry

        try:
            name = _query(request, "name")
            parameters = controller_parameters(default_registry, name)
        except (ValueError, KeyError) as exc:
            return _error(ValueError(str(exc).strip("'\"")))
        return JSONResponse({"name": name, "parameters": parameters})

    async def files(self, request: Request) -> Response:
        return JSONResponse({"files": await asyncio.to_thread(self.ws.listing)})

    async def open(self, request: Request) -> Response:
        try:
            path = self.ws.resolve(_query(request, "path"), suffix=".toml")
            text = path.read_text(encoding="utf-8")
            document = document_from_toml(text)
        except (ValueError, OSError) as exc:
            return _error(exc)
        checked = await asyncio.to_thread(check_document, document, self.ws, path.parent)
        return JSONResponse({"path": self.ws.relative(path), "document": document,
                             "problems": checked.problems, "ports": checked.ports,
                             "loaded": checked.loaded is not None})  # fmt: skip

    async def check(self, request: Request) -> Response:
        try:
            body = await _body(request, ("document",))
            base = self._base(body.get("path"))
        except ValueError as exc:
            return _error(exc)
        checked = await asyncio.to_thread(check_document, body["document"], self.ws, base)
        return JSONResponse({"problems": checked.problems, "ports": checked.ports,
                             "loaded": checked.loaded is not None})  # fmt: skip

    async def save(self, request: Request) -> Response:
        try:
            body = await _body(request, ("document", "path"))
            saved = await asyncio.to_thread(save_document, body["document"], self.ws,
                                            body["path"])  # fmt: skip
        except (ValueError, OSError) as exc:
            return _error(exc)
        return JSONResponse(saved)

    async def export(self, request: Request) -> Response:
        try:
            body = await _body(request, ("document", "path", "format"))
            base = self._base(body.get("base"))
            done = await asyncio.to_thread(export_document, body["document"], self.ws,
                                           body["path"], body["format"], base)  # fmt: skip
        except (ValueError, OSError) as exc:
            return _error(exc)
        return JSONResponse(done)

    async def file(self, request: Request) -> Response:
        try:
            path = self.ws.resolve(_query(request, "path"))
            media = _SERVED.get(path.suffix.lower())
            if media is None or not path.is_file():
                raise WorkspaceError(
                    f"{request.query_params['path']!r} is not a file the studio serves "
                    f"({', '.join(_SERVED)})"
                )
        except ValueError as exc:
            return _error(exc)
        return FileResponse(path, media_type=media)

    async def results(self, request: Request) -> Response:
        try:
            return JSONResponse(results_folder(self.ws, _query(request, "path")))
        except ValueError as exc:
            return _error(exc)

    async def trace(self, request: Request) -> Response:
        try:
            data = await asyncio.to_thread(trace_data, self.ws, _query(request, "path"))
        except ValueError as exc:
            return _error(exc)
        return JSONResponse(data)

    async def run(self, socket: WebSocket) -> None:
        await socket.accept()
        try:
            request = await socket.receive_json()
        except (WebSocketDisconnect, json.JSONDecodeError, KeyError):
            await socket.close(code=1003)
            return
        await run_over_socket(socket, request, self.ws, self._base)


async def _refuse(socket: WebSocket, message: str, problems: list | None = None) -> None:
    await socket.send_json({"type": "failed", "message": message, "problems": problems or [],
                            "result": None})  # fmt: skip
    await socket.close()


async def run_over_socket(socket: WebSocket, request: Any, ws: Workspace, base) -> None:
    """One run asked for on ``socket``: check, run in a thread, stream progress, report."""
    if not isinstance(request, dict) or "document" not in request:
        await _refuse(socket, 'send {"document": ..., "mode": "normal" or "accelerated"}')
        return
    mode = request.get("mode", "normal")
    try:
        checked = await asyncio.to_thread(check_document, request["document"], ws,
                                          base(request.get("path")))  # fmt: skip
    except ValueError as exc:
        await _refuse(socket, str(exc))
        return
    if checked.loaded is None or checked.problems:
        first = checked.problems[0]["message"]
        await _refuse(socket, f"not run: {first}", checked.problems)
        return
    try:
        studio_run = StudioRun(checked.loaded, mode)
    except ValueError as exc:
        await _refuse(socket, str(exc))
        return
    socket.app.state.runs.add(studio_run)
    worker = asyncio.ensure_future(asyncio.to_thread(studio_run.execute))
    # a run stopped because the page went away ends with its failure unread: mark it read
    worker.add_done_callback(lambda done: done.cancelled() or done.exception())
    listener = asyncio.ensure_future(socket.receive_text())
    try:
        while not worker.done():
            await asyncio.wait({worker, listener}, timeout=PROGRESS_INTERVAL,
                               return_when=asyncio.FIRST_COMPLETED)  # fmt: skip
            if listener.done():
                if listener.exception() is not None:  # the page went away
                    studio_run.cancel()
                    await asyncio.wait({worker})
                    return
                studio_run.cancel()  # any message is "stop"
                listener = asyncio.ensure_future(socket.receive_text())
            await socket.send_json(studio_run.progress())
        try:
            result = worker.result()
        except Exception as exc:  # noqa: BLE001 - every failure is reported on the page
            await socket.send_json(failure_data(exc))
        else:
            await socket.send_json({"type": "done", "wall_time": studio_run.wall_time,
                                    "result": result_data(result)})  # fmt: skip
        await socket.close()
    except (WebSocketDisconnect, RuntimeError):
        studio_run.cancel()
    finally:
        listener.cancel()
        socket.app.state.runs.discard(studio_run)


def create_app(workspace: str | Path, token: str, initial: str | None = None) -> Any:
    """The studio's ASGI application.

    Parameters
    ----------
    workspace : str or Path
        The folder the studio reads and writes (nothing outside it).
    token : str
        The session's secret; every request must carry it.
    initial : str, optional
        A diagram file (relative to the workspace) the page opens first.

    Returns
    -------
    ASGI application
        The Starlette app wrapped in the token guard; ``.state.runs`` holds the runs in
        progress (cancelled on shutdown).
    """
    if not isinstance(token, str) or len(token) < 16:
        raise ValueError("token must be a string of at least 16 characters")
    ws = Workspace(Path(workspace))
    if initial is not None:
        initial = ws.relative(ws.resolve(initial, suffix=".toml"))
    routes = _Routes(ws, initial)
    app = Starlette(
        routes=[
            Route("/", routes.index),
            Route("/api/session", routes.session),
            Route("/api/palette", routes.palette),
            Route("/api/controller", routes.controller),
            Route("/api/files", routes.files),
            Route("/api/open", routes.open),
            Route("/api/check", routes.check, methods=["POST"]),
            Route("/api/save", routes.save, methods=["POST"]),
            Route("/api/export", routes.export, methods=["POST"]),
            Route("/api/file", routes.file),
            Route("/api/results", routes.results),
            Route("/api/trace", routes.trace),
            WebSocketRoute("/ws/run", routes.run),
            Mount("/assets", StaticFiles(directory=STATIC / "assets", check_dir=False)),
        ],
        lifespan=_lifespan,
    )
    app.state.token = token
    app.state.runs = set()
    guarded = TokenGuard(app, token)
    guarded.state = app.state  # type: ignore[attr-defined]
    return guarded


@contextlib.asynccontextmanager
async def _lifespan(app: Any):
    """On shutdown (Ctrl-C), stop the runs in progress after their current step."""
    yield
    for studio_run in list(app.state.runs):
        studio_run.cancel()
