"""``nnpid-cosim studio``: the address on stdout, 127.0.0.1 only, a new token per start, the
workspace bound of its arguments, and Ctrl-C stopping it cleanly."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from nnpid_cosim.cli import main

URL = re.compile(r"^http://127\.0\.0\.1:(\d+)/\?token=([A-Za-z0-9_-]{43})$")


def _start(args: list[str], cwd: Path) -> tuple[subprocess.Popen, str]:
    process = subprocess.Popen(
        [sys.executable, "-m", "nnpid_cosim.cli", "studio", "--no-browser", *args],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    line = process.stdout.readline().strip()
    return process, line


def _get(url: str) -> tuple[int, dict]:
    try:
        with urllib.request.urlopen(url, timeout=30) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def test_the_studio_prints_its_address_serves_it_and_stops_on_ctrl_c(tmp_path):
    (tmp_path / "d.toml").write_text('[run]\nt_end = 1.0\n[blocks.c]\ntype = "Constant"\n')
    process, line = _start(["d.toml"], tmp_path)
    try:
        m = URL.match(line)
        assert m, line
        port, token = m.groups()
        base = f"http://127.0.0.1:{port}"
        status, body = _get(f"{base}/api/session?token={token}")
        assert status == 200
        assert body["file"] == "d.toml" and body["workspace"] == str(tmp_path.resolve())
        assert _get(f"{base}/api/session")[0] == 403
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 0
        assert process.stderr.read().strip() == "nnpid-cosim studio: stopped"
    finally:
        if process.poll() is None:
            process.kill()


def test_every_start_has_a_new_token(tmp_path, monkeypatch):
    """serve() draws the token at each start (the server itself is not run here)."""
    import io

    import uvicorn

    from nnpid_cosim.studio.server import serve

    monkeypatch.setattr(uvicorn.Server, "run", lambda self, sockets=None: sockets[0].close())
    lines = []
    for _ in range(2):
        out = io.StringIO()
        serve(tmp_path, open_browser=False, out=out)
        lines.append(out.getvalue().strip())
    tokens = [URL.match(line).group(2) for line in lines]
    assert tokens[0] != tokens[1]


def test_a_file_outside_the_workspace_is_a_usage_error(tmp_path, capsys):
    (tmp_path / "ws").mkdir()
    (tmp_path / "d.toml").write_text("")
    status = main(["studio", "--no-browser", "--workspace", str(tmp_path / "ws"),
                   str(tmp_path / "d.toml")])  # fmt: skip
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("nnpid-cosim studio: error: path ")
    assert "is outside the workspace" in err
    assert main(["studio", "--no-browser", "--workspace", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"nnpid-cosim studio: error: workspace {tmp_path / 'none'} is not a folder"
    )
    with pytest.raises(SystemExit):
        main(["studio", "--port", "x"])
    assert main(["studio", "--no-browser", "--port", "70000"]) == 2
    assert "--port must be in 0..65535, got 70000" in capsys.readouterr().err


def test_the_server_listens_on_loopback_only():
    from nnpid_cosim.studio.server import HOST, _bound_socket

    sock = _bound_socket(0)
    try:
        assert HOST == "127.0.0.1" and sock.getsockname()[0] == "127.0.0.1"
        with pytest.raises(OSError, match=r"cannot listen on 127\.0\.0\.1:\d+"):
            _bound_socket(sock.getsockname()[1])
    finally:
        sock.close()


LONG_RUN = """connections = ["ref.y -> g.u", "g.y -> d.u"]
[run]
step = 0.001
t_end = 3000.0
[blocks.ref]
type = "Step"
[blocks.g]
type = "Gain"
[blocks.d]
type = "UnitDelay"
"""


def test_ctrl_c_during_a_run_stops_it_cleanly(tmp_path):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    from nnpid_cosim.studio.document import document_from_toml

    (tmp_path / "long.toml").write_text(LONG_RUN)
    process, line = _start(["long.toml"], tmp_path)
    try:
        port, token = URL.match(line).groups()
        with connect(f"ws://127.0.0.1:{port}/ws/run?token={token}") as socket:
            socket.send(json.dumps({"document": document_from_toml(LONG_RUN)}))
            while not json.loads(socket.recv(timeout=60)).get("rows"):
                pass  # until the run is under way
            process.send_signal(signal.SIGINT)
            with pytest.raises(ConnectionClosed):  # the server closes the socket as it stops
                while True:
                    socket.recv(timeout=60)
        assert process.wait(timeout=60) == 0
        assert process.stderr.read().strip() == "nnpid-cosim studio: stopped"
    finally:
        if process.poll() is None:
            process.kill()
