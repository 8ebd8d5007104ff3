"""Serving the studio: uvicorn on 127.0.0.1, a fresh token, the address on stdout.

:func:`serve` binds to the loopback interface only (never another address), makes a random
token per start (:func:`secrets.token_urlsafe`, 32 bytes), prints
``http://127.0.0.1:PORT/?token=...`` on standard output, opens the browser there unless told
not to, and serves until Ctrl-C, which uvicorn turns into a clean shutdown (the runs in
progress are stopped after their current step and the sockets closed).
"""

from __future__ import annotations

import secrets
import socket
import sys
import threading
import webbrowser
from pathlib import Path
from typing import TextIO

__all__ = ["HOST", "new_token", "serve", "studio_url"]

#: the only interface the studio listens on
HOST = "127.0.0.1"


def new_token() -> str:
    """A fresh random token (43 URL-safe characters, 256 bits)."""
    return secrets.token_urlsafe(32)


def studio_url(port: int, token: str) -> str:
    """The page's address, with the token."""
    return f"http://{HOST}:{port}/?token={token}"


def _bound_socket(port: int) -> socket.socket:
    """A listening socket on 127.0.0.1:port (0: a free port), or OSError naming the port."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((HOST, port))
    except OSError as exc:
        sock.close()
        raise OSError(exc.errno, f"cannot listen on {HOST}:{port}: {exc.strerror}") from None
    sock.listen(64)
    return sock


def serve(
    workspace: str | Path,
    *,
    port: int = 0,
    initial: str | None = None,
    open_browser: bool = True,
    out: TextIO | None = None,
) -> None:
    """Serve the studio until Ctrl-C.

    Parameters
    ----------
    workspace : str or Path
        The folder the studio reads and writes.
    port : int
        TCP port on 127.0.0.1 (0: any free port).
    initial : str, optional
        A diagram file, relative to the workspace, that the page opens first.
    open_browser : bool
        Open the page in the default browser.
    out : text stream, optional
        Where the address is printed (default standard output).
    """
    import uvicorn

    from .app import create_app

    token = new_token()
    app = create_app(workspace, token, initial)
    sock = _bound_socket(port)
    url = studio_url(sock.getsockname()[1], token)
    stream = sys.stdout if out is None else out
    print(url, file=stream, flush=True)
    config = uvicorn.Config(app, log_level="warning", lifespan="on", ws="websockets-sansio")
    server = uvicorn.Server(config)
    if open_browser:
        threading.Timer(0.5, webbrowser.open, args=(url,)).start()
    server.run(sockets=[sock])
