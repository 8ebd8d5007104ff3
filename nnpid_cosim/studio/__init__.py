"""The studio: edit, run and watch a diagram file in the browser (``nnpid-cosim studio``).

A local ASGI server (:mod:`.app`, Starlette served by uvicorn on 127.0.0.1 with a token per
start, :mod:`.server`) and a page built from npm packages (the canvas of ``@xyflow/svelte``,
ELK layout, uPlot scopes; its source is ``studio/`` at the repository root, the built bundle
``static/`` ships in the package). The diagram the page edits is a diagram file, checked by
the project's own loader (:mod:`.document`), saved with ``Diagram.to_toml`` (:mod:`.saving`)
and run with progress (:mod:`.runner`). The server is imported only by the command, so that
``nnpid-cosim --help`` stays fast. See docs/studio.md.
"""

from __future__ import annotations

__all__: list[str] = []
