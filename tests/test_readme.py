"""The README's parameter table is the parameter table of the code."""

from __future__ import annotations

import re
from pathlib import Path

from nnpid_cosim.plants import PARAMETER_TABLE

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_parameter_table_matches_the_code():
    text = README.read_text()
    block = re.search(
        r"<!-- parameter-table:start -->(.*?)<!-- parameter-table:end -->", text, re.S
    )
    assert block, "README has no parameter table markers"
    rows = [line for line in block.group(1).strip().splitlines()[2:] if line.startswith("|")]
    assert len(rows) == len(PARAMETER_TABLE)
    for row, spec in zip(rows, PARAMETER_TABLE, strict=True):
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[0] == f"`{spec.name}`"
        assert float(cells[1]) == spec.default
        assert cells[2] == spec.unit
        assert cells[4] == spec.source
        assert cells[5] == spec.range_text()


def test_readme_quick_start_has_the_two_commands():
    text = README.read_text()
    assert "nnpid-cosim reproduce" in text
    assert ".venv/bin/python -m pytest" in text
