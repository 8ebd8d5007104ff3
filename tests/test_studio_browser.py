"""The studio in a real browser: Playwright (PyPI) driving Debian's chromium, headless.

The test of issue 26: open examples/arm_pid.toml, see every block, add a Gain from the
palette and wire it so that the units clash, see the refusal, remove the Gain, run, read
the last value of arm.q[2] from the page and compare it with ``nnpid-cosim simulate`` of
the same file, save and compare the bytes. Screenshots of the canvas and the scope are
written to the test's output folder (``$NNPID_STUDIO_SHOTS``, default the test's tmp_path).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from diagram_helpers import NAN_DIAGRAM

from nnpid_cosim.blocks import Gain
from nnpid_cosim.diagram import DiagramError, SimulationError
from nnpid_cosim.files.diagram_file import load_diagram
from nnpid_cosim.files.diagram_toml import diagram_to_toml

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # fmu_models: the test FMUs
EXAMPLE = REPO / "examples" / "arm_pid.toml"
TOKEN = "browser-test-token-0123456789abcdef"
#: the reproduce output the results page is tested with (written by the test)
TABLE1_FILE = "table1.md"


def chromium_path() -> str | None:
    """Debian's chromium (``apt-get install chromium``), or ``$CHROMIUM``."""
    for candidate in (os.environ.get("CHROMIUM"), "chromium", "chromium-browser"):
        found = candidate and shutil.which(candidate)
        if found:
            return found
    return None


CHROMIUM = chromium_path()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no chromium binary on PATH (Debian: apt-get install chromium)"
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def studio(tmp_path):
    """A studio server on a workspace holding a copy of examples/arm_pid.toml."""
    import uvicorn

    from nnpid_cosim.studio.app import create_app

    workspace = tmp_path / "ws"
    (workspace / "examples").mkdir(parents=True)
    shutil.copy(EXAMPLE, workspace / "examples" / "arm_pid.toml")
    port = _free_port()
    app = create_app(workspace, TOKEN, "examples/arm_pid.toml")
    server = uvicorn.Server(
        uvicorn.Config(
            app, host="127.0.0.1", port=port, log_level="warning", ws="websockets-sansio"
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started, "the studio server did not start"
    yield workspace, f"http://127.0.0.1:{port}/?token={TOKEN}"
    server.should_exit = True
    thread.join(timeout=30)


@pytest.fixture()
def page():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                    args=["--no-sandbox"])  # fmt: skip
        context = browser.new_context(viewport={"width": 1500, "height": 950})
        yield context.new_page()
        browser.close()


def _shots(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("NNPID_STUDIO_SHOTS", tmp_path / "screenshots"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _drag(page, source: str, target: str) -> None:
    """Draw a wire from one port handle to another with the mouse."""
    a = page.get_by_test_id(source).bounding_box()
    b = page.get_by_test_id(target).bounding_box()
    page.mouse.move(a["x"] + a["width"] / 2, a["y"] + a["height"] / 2)
    page.mouse.down()
    page.mouse.move(b["x"] + b["width"] / 2, b["y"] + b["height"] / 2, steps=12)
    page.mouse.up()


def _simulate_last(path: Path, column: str, tmp_path: Path) -> float:
    """The last value of ``column`` in the CSV of ``nnpid-cosim simulate path``."""
    csv = tmp_path / "simulate.csv"
    subprocess.run(
        [sys.executable, "-m", "nnpid_cosim.cli", "simulate", str(path), "--out", str(csv)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    # headers carry their units ("arm.q[2] [rad]"); the column is named without it
    header = [h.split(" [", 1)[0] for h in csv.read_text().splitlines()[0].split(",")]
    return float(np.loadtxt(csv, delimiter=",", skiprows=1)[-1, header.index(column)])


def test_open_refuse_run_compare_save(studio, page, tmp_path):
    workspace, url = studio
    shots = _shots(tmp_path)
    file = workspace / "examples" / "arm_pid.toml"
    page.goto(url)
    # 1-2: every block of the file is on the canvas
    for name in load_diagram(file).diagram.blocks:
        page.get_by_test_id(f"block-{name}").wait_for(timeout=60_000)
    page.get_by_test_id("palette-Gain").wait_for()
    page.screenshot(path=shots / "studio-canvas.png")

    # 3-4: a Gain whose input is in V, wired from arm.q (rad): refused with the API's message
    page.get_by_test_id("palette-Gain").click()
    page.get_by_test_id("block-gain1").wait_for()
    page.get_by_test_id("param-input_unit").fill('"V"')
    page.get_by_test_id("param-input_unit").press("Enter")
    page.wait_for_function("() => window.studio.document.blocks.gain1.params.input_unit")
    _drag(page, "port-arm.q", "port-gain1.u")
    error = page.get_by_test_id("error")
    error.wait_for()
    python = load_diagram(file).diagram
    python.add("gain1", Gain(input_unit="V"))
    python.connect("arm.q", "gain1.u")
    with pytest.raises(DiagramError) as refused:
        python.check(5.0)
    expected = next(p for p in refused.value.problems if "'arm.q -> gain1.u'" in p)
    assert expected.startswith("connection 'arm.q -> gain1.u': unit mismatch")
    assert error.inner_text().rstrip("×").strip() == expected
    wires = page.evaluate("() => window.studio.document.connections")
    assert "arm.q -> gain1.u" not in wires
    page.screenshot(path=shots / "studio-refused.png")

    # 5-6: remove the Gain, run, wait for done
    page.get_by_test_id("block-gain1").click()
    page.get_by_test_id("delete-block").click()
    page.get_by_test_id("block-gain1").wait_for(state="detached")
    assert page.get_by_test_id("status").inner_text() == "idle"
    page.get_by_test_id("run").click()
    page.wait_for_function(
        "() => ['done', 'failed'].some(s => document.querySelector('[data-testid=status]')"
        ".innerText.startsWith(s))",
        timeout=300_000,
    )
    assert page.get_by_test_id("status").inner_text() == "done"
    page.get_by_test_id("scope").wait_for()
    assert "arm.q[2]" in page.get_by_test_id("scope").inner_text()
    page.screenshot(path=shots / "studio-scope.png")

    # 7: the page's last arm.q[2] is simulate's
    last = page.evaluate(
        "() => { const s = window.studio.result.signals.find(s => s.name === 'arm.q');"
        " return s.values[1][s.values[1].length - 1]; }"
    )
    assert abs(last - _simulate_last(file, "arm.q[2]", tmp_path)) <= 1e-12

    # 8: save; the file is to_toml of the diagram with the page's layout, and saving the saved
    # file again after reopening it gives the same bytes
    page.get_by_test_id("save").click()
    page.wait_for_function("() => document.querySelector('.message').innerText.startsWith('saved')")
    saved = file.read_bytes()
    layout = tomllib.loads(saved.decode())["layout"]
    original = load_diagram(REPO / "examples" / "arm_pid.toml")
    assert saved == diagram_to_toml(
        original.diagram, t_end=original.t_end, record=original.record,
        description=original.description, layout=layout,
    ).encode()  # fmt: skip
    assert list(layout) == ["reference", "ctl", "arm", "dist"]
    page.reload()
    page.get_by_test_id("block-arm").wait_for()
    page.get_by_test_id("save").click()
    page.wait_for_function("() => document.querySelector('.message').innerText.startsWith('saved')")
    assert file.read_bytes() == saved


SUBSYSTEM = """description = "a step through a subsystem of two gains"
connections = ["ref.y -> s.u", "s.y -> d.u"]
[run]
step = 0.01
t_end = 1.0
[blocks.ref]
type = "Step"
time = 0.5
[blocks.s]
type = "Subsystem"
inputs = { u = "g.u" }
outputs = { y = "h.y" }
connections = ["g.y -> h.u"]
[blocks.s.blocks.g]
type = "Gain"
k = 2.0
[blocks.s.blocks.h]
type = "Gain"
k = 3.0
[blocks.d]
type = "UnitDelay"
"""


def _keys(page) -> list[str]:
    return page.evaluate("() => Object.keys(window.studio.document.blocks)")


def test_subsystems_fmus_undo_and_the_results_page(studio, page, tmp_path):
    from fmu_models import BALL2, build_fmu

    from nnpid_cosim.blocks.fmu import FMUBlock
    from nnpid_cosim.traces import write_trace

    workspace, url = studio
    (workspace / "sub.toml").write_text(SUBSYSTEM, encoding="utf-8")
    (workspace / "nan.toml").write_text(NAN_DIAGRAM, encoding="utf-8")
    fmu = build_fmu(BALL2, workspace / "fmus")
    out = workspace / "out"
    (out / "traces").mkdir(parents=True)
    (out / TABLE1_FILE).write_text("| joint | Ts (s) |\n|---|---|\n| 2 | 0.705 |\n")
    trace = np.column_stack([np.arange(3) * 1e-3, np.zeros((3, 8)), np.ones((3, 4))])
    write_trace(out / "traces" / "no-load_pid_seed100.csv", trace)
    page.goto(url)
    page.get_by_test_id("block-arm").wait_for(timeout=60_000)
    page.get_by_test_id("open").select_option("sub.toml")
    page.get_by_test_id("block-s").wait_for()
    # a subsystem opens onto its inner blocks and closes again
    page.get_by_test_id("open-s").click()
    page.get_by_test_id("block-s.g").wait_for()
    assert page.get_by_test_id("block-s.h").count() == 1
    assert page.get_by_test_id("block-ref").count() == 0
    page.get_by_test_id("close-subsystem").click()
    page.get_by_test_id("block-ref").wait_for()
    # an FMU of the workspace becomes an FMUBlock with the ports of its model description
    page.get_by_test_id(f"fmu-{fmu.relative_to(workspace).as_posix()}").click()
    page.wait_for_function("() => window.studio.document.blocks.fmublock1?.params?.path")
    ports = {p for p in FMUBlock(fmu).input_ports} | {p for p in FMUBlock(fmu).output_ports}
    for port in ports:
        page.get_by_test_id(f"port-fmublock1.{port}").wait_for()
    # undo and redo
    page.get_by_test_id("undo").click()
    page.wait_for_function("() => !window.studio.document.blocks.fmublock1?.params?.path")
    page.get_by_test_id("undo").click()
    page.wait_for_function("() => !('fmublock1' in window.studio.document.blocks)")
    assert _keys(page) == ["ref", "s", "d"]
    page.get_by_test_id("redo").click()
    page.wait_for_function("() => 'fmublock1' in window.studio.document.blocks")
    page.get_by_test_id("undo").click()
    page.wait_for_function("() => !('fmublock1' in window.studio.document.blocks)")
    # the run of the subsystem diagram equals the file's
    page.get_by_test_id("run").click()
    page.wait_for_function("() => window.studio.result !== null", timeout=120_000)
    assert page.get_by_test_id("status").inner_text() == "done"
    d_y = page.evaluate("() => window.studio.result.signals.find(s => s.name === 'd.y').values[0]")
    np.testing.assert_array_equal(d_y, load_diagram(workspace / "sub.toml").run()["d.y"].ravel())
    # a run that fails part-way: the error on its block, the partial traces in the scope
    page.get_by_test_id("open").select_option("nan.toml")
    page.get_by_test_id("block-g").wait_for()
    page.get_by_test_id("run").click()
    page.wait_for_function("() => window.studio.result !== null", timeout=120_000)
    with pytest.raises(SimulationError) as failed:
        load_diagram(workspace / "nan.toml").run()
    assert page.get_by_test_id("status").inner_text() == f"failed: {failed.value}"
    assert page.get_by_test_id(f"failure-{failed.value.block}").inner_text() == str(failed.value)
    kept = page.evaluate("() => window.studio.result.time.length")
    assert kept == len(failed.value.result.time) > 0
    assert "c.y" in page.get_by_test_id("scope").inner_text()
    # the results page: Table 1 rendered, a trace plotted on demand
    page.get_by_test_id("results-open").select_option("out")
    # the pane of each text output is "results-" + its file name (Results.svelte)
    table_pane = page.get_by_test_id("results-" + TABLE1_FILE)
    table_pane.wait_for()
    assert "0.705" in table_pane.inner_text()
    page.get_by_role("button", name="plot").click()
    page.get_by_test_id("scope").wait_for()
    assert (
        page.get_by_test_id("scope").inner_text()
        == "r[1], r[2], r[3], r[4], q[1], q[2], q[3], q[4]"
    )
