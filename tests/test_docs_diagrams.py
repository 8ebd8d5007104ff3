"""docs/diagrams.md: the worked example runs as written, and says what it does."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "diagrams.md"


def worked_example() -> str:
    text = DOC.read_text()
    block = re.search(r"<!-- worked-example:start -->\s*```python\n(.*?)```", text, re.S)
    assert block, "docs/diagrams.md has no worked example"
    return block.group(1)


def test_the_worked_example_runs_as_written(tmp_path, monkeypatch, capsys):
    pytest.importorskip("nnpid_cosim.plants")
    monkeypatch.chdir(tmp_path)
    exec(compile(worked_example(), str(DOC), "exec"), {"__name__": "__docs__"})  # noqa: S102
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "[0.   0.01 0.02] (101, 4)"
    assert out[1].startswith("0.001 ") and out[1].endswith(" CasADi Jacobian finite differences")
    for name in ("loop.png", "loop.svg", "loop.toml"):
        assert (tmp_path / name).stat().st_size > 0
    text = (tmp_path / "loop.toml").read_text()
    assert 'type = "Subsystem"' in text and 'type = "FMUBlock"' in text


def test_the_vocabulary_names_what_exists():
    import nnpid_cosim.blocks as blocks
    from nnpid_cosim.diagram import Diagram, Subsystem  # noqa: F401

    text = DOC.read_text()
    for name in ("Recorder", "FMUBlock", "LinearPlant", "UnitDelay", "Saturation"):
        assert f"`{name}" in text and hasattr(blocks, name)
    for method in ("check", "linearize", "draw", "to_toml", "run"):
        assert f"d.{method}(" in text and hasattr(Diagram, method)
