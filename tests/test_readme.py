"""The README and the documents: their code runs, their tables are the code's, their
references resolve inside the repository."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from nnpid_cosim.plants import PARAMETER_TABLE

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
ARCHITECTURE = DOCS / "architecture.md"

#: the README's quick start, word for word
INSTALL_AND_RUN = (
    'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/nnpid-cosim reproduce'
)
TEST_COMMAND = ".venv/bin/python -m pytest"


def code_blocks(text: str, language: str) -> list[str]:
    """The fenced code blocks of ``language`` in a Markdown text, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```", text, re.S | re.M)


def test_parameter_table_matches_the_code():
    text = ARCHITECTURE.read_text()
    block = re.search(
        r"<!-- parameter-table:start -->(.*?)<!-- parameter-table:end -->", text, re.S
    )
    assert block, "docs/architecture.md has no parameter table markers"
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
    blocks = [b.strip() for b in code_blocks(README.read_text(), "bash")]
    assert blocks[:2] == [INSTALL_AND_RUN, TEST_COMMAND]


def test_readme_is_at_most_200_lines():
    assert len(README.read_text().splitlines()) <= 200


def test_readme_python_examples_run(tmp_path, monkeypatch, capsys):
    blocks = code_blocks(README.read_text(), "python")
    assert blocks, "the README has no Python example"
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, str(README), "exec"), {"__name__": "__readme__"})
    # the diagram example: NNPID-AC holds the arm near q_ref after 1 s and writes its trace
    out = capsys.readouterr().out.split("\n")
    angles = [float(v) for v in out[0].strip(" []").split()]
    assert angles == pytest.approx([45.0, -30.0, 60.0, 30.0], abs=2.0)
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time [s]" and "arm.q[2] [rad]" in header and "ctl.u[4] [V]" in header
    # the python-control example: the SIMC PID brings the linearised arm to the 5 deg step
    assert len(blocks) == 2, "the README has the diagram and the python-control examples"
    angles = [float(v) for v in out[2].strip(" []").split()]
    assert angles == pytest.approx([5.0] * 4, abs=0.05)


@pytest.mark.parametrize("path", [README, *sorted(DOCS.glob("*.md"))], ids=lambda p: p.name)
def test_python_blocks_are_ruff_formatted(path):
    for i, block in enumerate(code_blocks(path.read_text(), "python")):
        done = subprocess.run(
            [sys.executable, "-m", "ruff", "format", "--check", "--diff"]
            + ["--stdin-filename", f"{path.stem}_block{i}.py", "-"],
            input=block,
            capture_output=True,
            text=True,
            cwd=ROOT,
            env={**os.environ, "NO_COLOR": "1"},
        )
        assert done.returncode == 0, f"{path.name} Python block {i}:\n{done.stdout}{done.stderr}"


def _headings(path: Path) -> set[str]:
    """Section numbers ("4", "4.5") of a document's numbered headings."""
    return set(re.findall(r"^#{2,4} (\d+(?:\.\d+)*)\.? ", path.read_text(), re.M))


def _sources() -> list[Path]:
    folders = ("nnpid_cosim", "plants", "fmus", "analysis", "tests", "scripts", "benchmarks")
    files = [p for f in folders for p in (ROOT / f).rglob("*.py")]
    return [*files, README, *DOCS.glob("*.md"), ROOT / "pyproject.toml"]


#: "algorithms.md 4.5", "``algorithms.md`` 4.3/4.4", "architecture.md section 6", "... 3 and 4.1"
CITATION = re.compile(
    r"(architecture|algorithms)\.md`{0,2}\)?,? (?:section )?(\d+(?:\.\d+)?)"
    r"(?:(?: and |/| or )(\d+(?:\.\d+)?))?"
)


def test_every_cited_section_exists():
    headings = {name: _headings(DOCS / f"{name}.md") for name in ("architecture", "algorithms")}
    missing = []
    for path in _sources():
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            for m in CITATION.finditer(line):
                for number in filter(None, m.group(2, 3)):
                    if number not in headings[m.group(1)]:
                        missing.append(f"{path.relative_to(ROOT)}:{lineno}: {m.group(0)}")
    assert not missing, "cited sections that do not exist:\n" + "\n".join(missing)


def test_every_cited_pitfall_is_in_the_table():
    """ "pitfall 9" and "remedy 6" in docstrings name rows of algorithms.md section 4.5."""
    text = (DOCS / "algorithms.md").read_text()
    section = text.split("### 4.5 ", 1)[1].split("\n## ", 1)[0]
    rows = set(re.findall(r"^\| (\d+) \|", section, re.M))
    assert rows == {str(i) for i in range(1, 11)}
    missing = [
        f"{path.relative_to(ROOT)}:{lineno}: {m.group(0)}"
        for path in _sources()
        for lineno, line in enumerate(path.read_text().splitlines(), 1)
        for m in re.finditer(r"\b(?:pitfall|remedy) (\d+)", line)
        if m.group(1) not in rows
    ]
    assert not missing, "pitfalls and remedies that algorithms.md 4.5 does not list:\n" + "\n".join(
        missing
    )


def test_every_relative_link_resolves():
    broken = []
    for path in [README, *DOCS.glob("*.md")]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text()):
            if "://" in target:
                continue
            if not (path.parent / target).exists():
                broken.append(f"{path.relative_to(ROOT)} -> {target}")
    assert not broken, "links to files that do not exist:\n" + "\n".join(broken)
