"""The studio's API (nnpid_cosim.studio.app) through Starlette's TestClient: the token, the
workspace bound, every endpoint's refusals, and that open / check / save / run give what the
Python API gives for the same diagram file."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from diagram_helpers import NAN_DIAGRAM
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from nnpid_cosim.blocks import Gain, Step, UnitDelay
from nnpid_cosim.diagram import Diagram, DiagramError
from nnpid_cosim.files.block_registry import default_registry
from nnpid_cosim.files.diagram_file import load_diagram
from nnpid_cosim.files.diagram_toml import diagram_to_toml
from nnpid_cosim.studio.app import create_app

TOKEN = "t" * 20 + "-studio-test-token"

SMALL = """description = "a step through a gain and a delay"
connections = [
    "ref.y -> g.u",
    "g.y -> d.u",
]

[run]
step = 0.01
t0 = 0.0
t_end = 1.0

[blocks.ref]
type = "Step"
time = 0.5
final = 1.5
unit = "rad"

[blocks.g]
type = "Gain"
k = 2.0

[blocks.d]
type = "UnitDelay"
"""


@pytest.fixture()
def workspace(tmp_path: Path) -> Path:
    root = tmp_path / "ws"
    (root / "sub").mkdir(parents=True)
    (root / "small.toml").write_text(SMALL, encoding="utf-8")
    (root / "nan.toml").write_text(NAN_DIAGRAM, encoding="utf-8")
    (tmp_path / "secret.toml").write_text(SMALL, encoding="utf-8")
    return root


@pytest.fixture()
def client(workspace: Path) -> TestClient:
    with TestClient(create_app(workspace, TOKEN), headers={"X-Studio-Token": TOKEN}) as c:
        yield c


def _doc(client: TestClient, path: str = "small.toml") -> dict:
    response = client.get("/api/open", params={"path": path})
    assert response.status_code == 200, response.text
    return response.json()["document"]


# -- the token -----------------------------------------------------------------------------


def test_every_request_without_the_token_is_refused(workspace):
    with TestClient(create_app(workspace, TOKEN)) as bare:
        for url in ("/", "/api/palette", "/api/files", "/api/open?path=small.toml",
                    "/assets/index.js"):  # fmt: skip
            response = bare.get(url)
            assert response.status_code == 403, url
            assert response.json()["error"].startswith("no valid token")
        assert bare.post("/api/save", json={"document": {}, "path": "x.toml"}).status_code == 403
        assert bare.get("/api/files", params={"token": "wrong" * 5}).status_code == 403
        assert bare.get("/api/files", headers={"X-Studio-Token": TOKEN[:-1]}).status_code == 403
        with pytest.raises(WebSocketDisconnect) as closed:
            with bare.websocket_connect("/ws/run") as socket:
                socket.receive_json()
        assert closed.value.code == 1008
        # with the token: in the query, as a header, or as the cookie the page set
        assert bare.get("/api/files", params={"token": TOKEN}).status_code == 200
        assert bare.get("/api/files", headers={"X-Studio-Token": TOKEN}).status_code == 200
        bare.cookies.set("nnpid_studio_token", TOKEN)
        assert bare.get("/api/files").status_code == 200
    with pytest.raises(ValueError, match="at least 16 characters"):
        create_app(workspace, "short")


# -- the workspace bound -------------------------------------------------------------------


@pytest.mark.parametrize("path", ["../secret.toml", "sub/../../secret.toml", "/etc/passwd"])
def test_paths_outside_the_workspace_are_refused(client, workspace, path):
    for response in (
        client.get("/api/open", params={"path": path}),
        client.get("/api/file", params={"path": path}),
        client.get("/api/results", params={"path": path}),
        client.get("/api/trace", params={"path": path}),
        client.post("/api/save", json={"document": _doc(client), "path": path}),
        client.post(
            "/api/export", json={"document": _doc(client), "path": path, "format": "svg"}
        ),  # fmt: skip
    ):
        assert response.status_code == 403, response.text
        assert "is outside the workspace" in response.json()["error"]
    assert (workspace.parent / "secret.toml").read_text(encoding="utf-8") == SMALL


def test_a_link_out_of_the_workspace_is_refused(client, workspace):
    os.symlink(workspace.parent / "secret.toml", workspace / "link.toml")
    response = client.get("/api/open", params={"path": "link.toml"})
    assert response.status_code == 403
    assert "'link.toml' is outside the workspace" in response.json()["error"]


def test_a_block_naming_a_file_outside_the_workspace_is_refused(client, workspace):
    doc = _doc(client)
    doc["blocks"]["f"] = {"type": "FMUBlock", "params": {"path": '"../../x.fmu"'}}
    problems = client.post("/api/check", json={"document": doc}).json()["problems"]
    assert problems == [{
        "message": f"block 'f': path = '../../x.fmu' is outside the workspace "
        f"{workspace.resolve()}; the studio reads files only inside it",
        "block": "f", "wire": None, "param": "path",
    }]  # fmt: skip


# -- the endpoints' refusals ---------------------------------------------------------------


def test_refusals_of_each_endpoint(client, workspace):
    (workspace / "notes.txt").write_text("x")
    (workspace / "results").mkdir()
    (workspace / "results" / "bad.csv").write_text("a,b\n1,2\n")
    cases = [
        (client.get("/api/open"), 400, "the request needs ?path="),
        (client.get("/api/open", params={"path": "none.toml"}), 404,
         "path 'none.toml' does not exist in the workspace"),
        (client.get("/api/open", params={"path": "notes.txt"}), 400,
         "path 'notes.txt' must end in .toml"),
        (client.post("/api/check", content=b"{not json"), 400,
         "the request body must be a JSON object"),
        (client.post("/api/check", json=[1, 2]), 400, "the request body must be a JSON object"),
        (client.post("/api/check", json={}), 400, "the request needs document"),
        (client.post("/api/save", json={"document": {}}), 400, "the request needs path"),
        (client.post("/api/save", json={"document": _doc(client), "path": "a/b/c.toml"}), 400,
         "not saved: the folder of 'a/b/c.toml' does not exist"),
        (client.post("/api/save", json={"document": {"blocks": 3}, "path": "c.toml"}), 400,
         "not saved: blocks of the diagram must be an object"),
        (client.post("/api/export", json={"document": _doc(client), "path": "x.fmu",
                                          "format": "fmu"}), 400,
         "unknown export format 'fmu'; accepted: svg, ssp"),
        (client.post("/api/export", json={"document": _doc(client), "path": "x.png",
                                          "format": "svg"}), 400, "path 'x.png' must end in .svg"),
        (client.get("/api/file", params={"path": "notes.txt"}), 400,
         "'notes.txt' is not a file the studio serves (.png, .svg, .ssp, .toml, .csv, .md, "
         ".fmu)"),
        (client.get("/api/results", params={"path": "sub"}), 400,
         "'sub' holds no output of `nnpid-cosim reproduce` (no report.md, table1.md, claims.md)"),
        (client.get("/api/trace", params={"path": "results/bad.csv"}), 400,
         "'results/bad.csv': results/bad.csv: not a trace file: no column 't'"),
        (client.get("/api/controller", params={"name": "nope"}), 400, "unknown controller"),
    ]  # fmt: skip
    for response, status, message in cases:
        assert response.status_code == status, (message, response.text)
        assert response.json()["error"].startswith(message), response.json()["error"]


def test_export_of_a_diagram_ssp_cannot_hold_says_why(client):
    response = client.post(
        "/api/export", json={"document": _doc(client), "path": "x.ssp", "format": "ssp"}
    )
    assert response.status_code == 400
    assert response.json()["error"].startswith("not exported: ")
    assert "'g'" in response.json()["error"] or "Gain" in response.json()["error"]


@pytest.mark.parametrize(
    ("edit", "message", "where"),
    [
        (lambda d: d.update(extra=1), "unknown key 'extra' in the document; accepted: "
         "description, run, blocks, connections, layout", {"block": None}),
        (lambda d: d["blocks"]["g"]["params"].update(k="2.0\nx = 1"),
         "block 'g': parameter 'k' = '2.0\\nx = 1' must be one value", {"block": "g",
                                                                          "param": "k"}),
        (lambda d: d["blocks"]["g"]["params"].update(k='"two"'),
         "block 'g' (Gain): parameter 'k' must be a list or a number, got 'two'",
         {"block": "g"}),
        (lambda d: d["blocks"].update({"1x": {"type": "Gain"}}),
         "block name '1x' must start with a letter or _", {"block": "1x"}),
        (lambda d: d["blocks"]["g"].update(type="Nope"), "block 'g': unknown block type 'Nope'; "
         "accepted types: ", {"block": "g"}),
        (lambda d: d["blocks"]["g"]["params"].update(__import__='"os"'),
         "unknown key '__import__' in block 'g' (Gain); accepted: k, width, input_unit, "
         "output_unit", {"block": "g"}),
    ],
)  # fmt: skip
def test_a_malformed_document_is_a_problem_on_its_block(client, edit, message, where):
    doc = _doc(client)
    edit(doc)
    body = client.post("/api/check", json={"document": doc}).json()
    assert body["loaded"] is False
    (found,) = body["problems"]
    assert found["message"].startswith(message), found["message"]
    for key, value in where.items():
        assert found[key] == value


# -- the palette ---------------------------------------------------------------------------


def test_the_palette_lists_every_registered_type_with_its_help(client):
    body = client.get("/api/palette").json()
    listed = [t for g in body["groups"] for t in g["types"]]
    assert sorted(listed) == default_registry.names()
    gain = body["types"]["Gain"]
    assert gain["help"]["ports"] == "in ``u`` [m] (input_unit); out ``y`` [p] (output_unit)."
    assert gain["help"]["states_maths"].startswith("States: none (direct feedthrough). Maths:")
    step = {p["name"]: p for p in body["types"]["Step"]["parameters"]}
    assert step["time"]["unit"] == "s" and step["time"]["default"] == "0.0"
    groups = {g["key"]: g for g in body["groups"]}
    assert groups["signal"]["types"] == ["Gain", "Saturation", "Sum", "UnitDelay"]
    ctl = client.get("/api/controller", params={"name": "nnpid-ac"}).json()["parameters"]
    assert [p["name"] for p in ctl[:2]] == ["name", "seed"]


# -- open, check, save ---------------------------------------------------------------------


def _python_diagram() -> Diagram:
    d = Diagram(step=0.01)
    d.add("ref", Step(time=0.5, final=1.5, unit="rad"))
    d.add("g", Gain(2.0))
    d.add("d", UnitDelay())
    d.connect("ref.y", "g.u")
    d.connect("g.y", "d.u")
    return d


def test_check_gives_the_python_api_messages_on_the_wire(client):
    doc = _doc(client)
    doc["blocks"]["v"] = {"type": "Gain", "params": {"input_unit": '"V"'}}
    doc["connections"].append("g.y -> v.u")
    d = _python_diagram()
    d.add("v", Gain(input_unit="V"))
    d.connect("g.y", "v.u")
    with pytest.raises(DiagramError) as refused:
        d.check(1.0)
    body = client.post("/api/check", json={"document": doc}).json()
    assert [p["message"] for p in body["problems"]] == refused.value.problems
    assert body["problems"][0]["wire"] == "g.y -> v.u"
    assert body["ports"]["v"]["inputs"] == [{"name": "u", "width": 1, "unit": "V"}]


def test_an_unconnected_input_is_on_its_block(client):
    doc = _doc(client)
    doc["blocks"]["h"] = {"type": "Gain", "params": {}}
    (found,) = client.post("/api/check", json={"document": doc}).json()["problems"]
    assert found == {"message": "block 'h' (Gain): input port 'u' is not connected",
                     "block": "h", "wire": None, "param": None}  # fmt: skip


def test_save_round_trips_byte_for_byte_and_keeps_the_layout(client, workspace):
    text = diagram_to_toml(_python_diagram(), t_end=1.0, layout={"g": [10.0, 20.5]})
    (workspace / "saved.toml").write_text(text, encoding="utf-8")
    doc = _doc(client, "saved.toml")
    assert doc["layout"] == {"g": [10.0, 20.5]}
    saved = client.post("/api/save", json={"document": doc, "path": "again.toml"}).json()
    assert (workspace / "again.toml").read_bytes() == text.encode("utf-8")
    assert saved == {"path": "again.toml", "bytes": len(text.encode()), "text": text}
    # the runners ignore [layout]: the file runs as the one without it
    with_layout = load_diagram(workspace / "again.toml").run()
    without = load_diagram(workspace / "small.toml").run()
    np.testing.assert_array_equal(with_layout["d.y"], without["d.y"])
    # a moved block is written where it was put
    doc["layout"]["ref"] = [1, 2]
    client.post("/api/save", json={"document": doc, "path": "again.toml"})
    tail = (workspace / "again.toml").read_text().split("[layout]\n")[1]
    assert tail == "ref = [1.0, 2.0]\ng = [10.0, 20.5]\n"


def test_the_listing_shows_the_workspace_files(client, workspace):
    (workspace / "out").mkdir()
    (workspace / "out" / "report.md").write_text("# r\n")
    (workspace / ".venv").mkdir()
    (workspace / ".venv" / "hidden.toml").write_text("")
    files = client.get("/api/files").json()["files"]
    assert files == [
        {"path": "nan.toml", "kind": "diagram"},
        {"path": "out", "kind": "results"},
        {"path": "small.toml", "kind": "diagram"},
    ]


# -- runs ----------------------------------------------------------------------------------


def _run(client: TestClient, document: dict, mode: str = "normal") -> list[dict]:
    messages = []
    with client.websocket_connect("/ws/run") as socket:
        socket.send_json({"document": document, "mode": mode})
        while True:
            message = socket.receive_json()
            messages.append(message)
            if message["type"] in ("done", "failed"):
                return messages


def _signal(result: dict, name: str) -> np.ndarray:
    (found,) = [s for s in result["signals"] if s["name"] == name]
    return np.array(found["values"], dtype=float).T


def test_a_run_streams_progress_and_equals_the_file_run(client, workspace):
    messages = _run(client, _doc(client))
    assert [m["type"] for m in messages][-1] == "done"
    done = messages[-1]["result"]
    expected = load_diagram(workspace / "small.toml").run()
    np.testing.assert_array_equal(_signal(done, "d.y"), expected["d.y"].reshape(-1, 1))
    np.testing.assert_array_equal(np.array(done["time"]), expected.time)
    chunks = [m["chunk"] for m in messages if m.get("chunk")]
    streamed = np.concatenate([np.array(c["signals"]["d.y"][0]) for c in chunks])
    np.testing.assert_array_equal(streamed, expected["d.y"].ravel())


def test_a_failed_run_names_its_block_and_keeps_the_partial_traces(client, workspace):
    failed = _run(client, _doc(client, "nan.toml"))[-1]
    with pytest.raises(Exception) as raised:
        load_diagram(workspace / "nan.toml").run()
    assert failed["type"] == "failed"
    assert failed["message"] == str(raised.value)
    assert failed["block"] == raised.value.block
    partial = raised.value.result
    assert failed["result"]["complete"] is False
    assert len(failed["result"]["time"]) == len(partial.time) > 0


def test_a_refused_run_says_why_and_runs_nothing(client):
    doc = _doc(client)
    doc["blocks"]["h"] = {"type": "Gain", "params": {}}
    failed = _run(client, doc)
    assert len(failed) == 1
    assert failed[0]["message"] == "not run: block 'h' (Gain): input port 'u' is not connected"
    assert failed[0]["problems"][0]["block"] == "h"
    bad_mode = _run(client, _doc(client), mode="turbo")[-1]
    assert bad_mode["message"] == "unknown run mode 'turbo'; accepted: auto, normal, accelerated"
    with client.websocket_connect("/ws/run") as socket:
        socket.send_json({"no": "document"})
        assert socket.receive_json()["message"].startswith('send {"document": ...')


def test_the_json_of_a_run_is_exact():
    """Floats go through JSON as their repr: the page reads the very numbers."""
    values = [0.1 + 0.2, 1 / 3, np.pi * 1e-300]
    assert json.loads(json.dumps(values)) == values


# -- the results page ----------------------------------------------------------------------


def test_the_results_folder_and_a_trace_on_demand(client, workspace):
    from nnpid_cosim.traces import read_trace, write_trace

    out = workspace / "results"
    (out / "traces").mkdir(parents=True)
    (out / "report.md").write_text("# Report\n", encoding="utf-8")
    (out / "table1.md").write_text("| a |\n|---|\n| 1 |\n", encoding="utf-8")
    (out / "max-load_angles.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    t = np.arange(4) * 1e-3
    trace = np.column_stack([t, *(np.full((4, 4), v) for v in (0.1, 0.2)), np.ones((4, 4))])
    write_trace(out / "traces" / "no-load_pid_seed100.csv", trace)
    body = client.get("/api/results", params={"path": "results"}).json()
    assert body == {
        "path": "results",
        "texts": {"report.md": "# Report\n", "table1.md": "| a |\n|---|\n| 1 |\n",
                  "claims.md": None},
        "figures": ["results/max-load_angles.png"],
        "traces": ["results/traces/no-load_pid_seed100.csv"],
    }  # fmt: skip
    figure = client.get("/api/file", params={"path": body["figures"][0]})
    assert figure.headers["content-type"] == "image/png"
    assert figure.content == b"\x89PNG\r\n\x1a\n"
    data = client.get("/api/trace", params={"path": body["traces"][0]}).json()
    expected = read_trace(out / "traces" / "no-load_pid_seed100.csv")
    np.testing.assert_array_equal(data["time"], expected["t"])
    for signal in data["signals"]:
        np.testing.assert_array_equal(np.array(signal["values"]).T, expected[signal["name"]])
    assert [(s["name"], s["unit"]) for s in data["signals"]] == [("r", "rad"), ("q", "rad"),
                                                                ("u", "V")]  # fmt: skip


def test_export_svg_is_the_drawing_of_the_file(client, workspace):
    done = client.post(
        "/api/export", json={"document": _doc(client), "path": "small.svg", "format": "svg"}
    ).json()
    assert done["path"] == "small.svg"
    loaded = load_diagram(workspace / "small.toml")
    expected = loaded.diagram.draw(workspace / "expected.svg", title=loaded.description)
    assert (workspace / "small.svg").read_bytes() == expected.read_bytes()
    assert b"<svg" in expected.read_bytes()
