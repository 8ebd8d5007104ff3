"""The studio's speed in the test browser (Playwright driving Debian's chromium, headless).

Two figures, each the best and the median of ``--repeats`` tries:

* ``open + layout``: a diagram file of ``--blocks`` blocks without a ``[layout]`` (a Step,
  then a chain of Gains, a UnitDelay at the end) opened in the page: from the page's call of
  ``/api/open`` to the canvas drawn with every block placed by ELK (the page's own
  ``window.studio.openMs``; ``layoutMs`` is the ELK part of it), and from ``page.goto`` to
  the last block visible (Playwright's clock; includes loading the page and the palette);
* ``scope after done``: ``examples/arm_pid.toml`` with ``name = "nnpid-ac"``, 5 s, run in
  accelerated mode: the time from the page's receipt of ``done`` to the scope drawn
  (``window.studio.scopeAt - doneAt``). The first try compiles the loop (gcc, cached on
  disk after that); its run time is printed apart.

Usage::

    python benchmarks/bench_studio.py [--blocks 50] [--repeats 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_description  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TOKEN = "benchmark-token-0123456789abcdef"


def chain_diagram(n_blocks: int) -> str:
    """A diagram file of ``n_blocks`` blocks in a chain, without a layout."""
    lines = ['description = "a chain of gains"', "connections = ["]
    names = ["src"] + [f"g{i}" for i in range(1, n_blocks - 1)] + ["end"]
    lines += [f'    "{a}.y -> {b}.u",' for a, b in zip(names, names[1:], strict=False)]
    lines += ["]", "", "[run]", "step = 0.001", "t_end = 1.0", ""]
    lines += ["[blocks.src]", 'type = "Step"', "time = 0.5", 'unit = "rad"', ""]
    for name in names[1:-1]:
        lines += [f"[blocks.{name}]", 'type = "Gain"', "k = 1.0", ""]
    lines += ["[blocks.end]", 'type = "UnitDelay"', ""]
    return "\n".join(lines)


def start_server(workspace: Path, initial: str | None = None):
    import uvicorn

    from nnpid_cosim.studio.app import create_app

    app = create_app(workspace, TOKEN, initial)
    config = uvicorn.Config(
        app, host="127.0.0.1", port=0, log_level="warning", ws="websockets-sansio"
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    port = server.servers[0].sockets[0].getsockname()[1]
    return server, thread, f"http://127.0.0.1:{port}/?token={TOKEN}"


def bench_open(browser, n_blocks: int, repeats: int, root: Path) -> dict:
    (root / "chain.toml").write_text(chain_diagram(n_blocks), encoding="utf-8")
    server, thread, url = start_server(root, "chain.toml")
    opened, layout, visible, again = [], [], [], []
    try:
        for _ in range(repeats):
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            t0 = time.perf_counter()
            page.goto(url)
            page.get_by_test_id("block-end").wait_for(timeout=60_000)
            page.wait_for_function("() => window.studio.openMs !== null")
            visible.append(time.perf_counter() - t0)
            count = page.locator("[data-testid^=block-]").count()
            assert count == n_blocks, f"{count} blocks on the canvas, expected {n_blocks}"
            opened.append(page.evaluate("() => window.studio.openMs") / 1000)
            layout.append(page.evaluate("() => window.studio.layoutMs") / 1000)
            # open it again from the menu, in the loaded page (a layout is made afresh: the
            # file has none)
            page.evaluate("() => { window.studio.openMs = null; }")
            page.get_by_test_id("open").select_option("chain.toml")
            page.wait_for_function("() => window.studio.openMs !== null")
            again.append(page.evaluate("() => window.studio.openMs") / 1000)
            page.close()
    finally:
        server.should_exit = True
        thread.join(timeout=30)
    return {"open_layout_s": opened, "elk_s": layout, "goto_to_visible_s": visible,
            "reopen_layout_s": again}  # fmt: skip


def bench_scope(browser, repeats: int, root: Path) -> dict:
    text = (REPO / "examples" / "arm_pid.toml").read_text(encoding="utf-8")
    (root / "nnpid_ac.toml").write_text(text.replace('name = "pid"', 'name = "nnpid-ac"'))
    server, thread, url = start_server(root, "nnpid_ac.toml")
    after, runs = [], []
    try:
        for _ in range(repeats):
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            page.goto(url)
            page.get_by_test_id("block-arm").wait_for(timeout=60_000)
            page.get_by_test_id("mode").select_option("accelerated")
            t0 = time.perf_counter()
            page.get_by_test_id("run").click()
            page.wait_for_function(
                "() => { const s = document.querySelector('[data-testid=status]').innerText;"
                " return s === 'done' || s.startsWith('failed'); }", timeout=600_000,
            )  # fmt: skip
            runs.append(time.perf_counter() - t0)
            status = page.get_by_test_id("status").inner_text()
            assert status == "done", status
            page.wait_for_function("() => window.studio.scopeAt !== null")
            after.append(page.evaluate("() => window.studio.scopeAt - window.studio.doneAt") / 1000)
            page.close()
    finally:
        server.should_exit = True
        thread.join(timeout=30)
    return {"scope_after_done_s": after, "click_to_done_s": runs}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    chromium = os.environ.get("CHROMIUM") or shutil.which("chromium")
    if not chromium:
        print("no chromium on PATH (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    print(machine_description(), f"; load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, headless=True, args=["--no-sandbox"])
        figures = {**bench_open(browser, args.blocks, args.repeats, Path(tmp)),
                   **bench_scope(browser, args.repeats, Path(tmp))}  # fmt: skip
        browser.close()
    for key, values in figures.items():
        print(f"{key:20s} best {min(values):.3f} s  median {statistics.median(values):.3f} s  "
              f"all {', '.join(f'{v:.3f}' for v in values)}")  # fmt: skip
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
