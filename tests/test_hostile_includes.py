"""Subsystem includes that recurse or nest too deep are refused naming the chain, before a
RecursionError; an integer setting out of range names its key."""

from __future__ import annotations

import pytest

from nnpid_cosim.cli import main
from nnpid_cosim.controllers import make_controller
from nnpid_cosim.files.diagram_file import DiagramFileError, load_diagram
from nnpid_cosim.files.include_guard import MAX_DEPTH

RUN = "connections = []\n[run]\nstep = 0.1\nt_end = 1.0\n"


def _include(name: str) -> str:
    return f'[blocks.s]\ntype = "Subsystem"\nfile = "{name}"\n'


def test_a_file_that_includes_itself_or_its_includer_names_the_chain(tmp_path):
    (tmp_path / "self.toml").write_text(RUN + _include("self.toml"))
    chain = "includes itself through the chain"
    with pytest.raises(DiagramFileError, match=r"self.toml:7: block 's' \(Subsystem\): subsystem "
                       f"file self.toml {chain} self.toml -> self.toml"):  # fmt: skip
        load_diagram(tmp_path / "self.toml")
    (tmp_path / "a.toml").write_text(RUN + _include("b.toml"))
    (tmp_path / "b.toml").write_text("connections = []\n" + _include("a.toml"))
    with pytest.raises(DiagramFileError, match=r"b.toml:4: block 's' \(Subsystem\): subsystem "
                       f"file a.toml {chain} a.toml -> b.toml -> a.toml"):  # fmt: skip
        load_diagram(tmp_path / "a.toml")


def test_over_deep_includes_and_inline_nesting_are_refused(capsys, tmp_path):
    for k in range(MAX_DEPTH + 2):  # f0 -> f1 -> ... each a different file
        head = RUN if k == 0 else "connections = []\n"
        (tmp_path / f"f{k}.toml").write_text(head + _include(f"f{k + 1}.toml"))
    (tmp_path / f"f{MAX_DEPTH + 2}.toml").write_text('[blocks.c]\ntype = "Constant"\n')
    with pytest.raises(DiagramFileError, match=rf"subsystem files nested {MAX_DEPTH + 1} deep "
                       rf"\(f0.toml -> f1.toml -> .* -> f{MAX_DEPTH}.toml\); the limit is "
                       rf"{MAX_DEPTH} levels"):  # fmt: skip
        load_diagram(tmp_path / "f0.toml")
    inner = '{type = "Constant"}'
    for _ in range(40):
        inner = '{type = "Subsystem", blocks = {b = ' + inner + "}}"
    (tmp_path / "deep.toml").write_text(RUN + "[blocks]\nb0 = " + inner + "\n")
    with pytest.raises(DiagramFileError, match=rf"inline subsystems nested {MAX_DEPTH + 1} deep "
                       rf"\(b0.b.b ... b.b\); the limit is {MAX_DEPTH} levels"):  # fmt: skip
        load_diagram(tmp_path / "deep.toml")
    for _ in range(460):  # deeper than the TOML parser can follow
        inner = '{type = "Subsystem", blocks = {b = ' + inner + "}}"
    (tmp_path / "deeper.toml").write_text(RUN + "[blocks]\nb0 = " + inner + "\n")
    assert main(["simulate", str(tmp_path / "deeper.toml")]) == 2
    err = capsys.readouterr().err
    assert "RecursionError" not in err and err.strip() == (
        f"nnpid-cosim simulate: error: {tmp_path / 'deeper.toml'}: the file nests tables or "
        f"arrays too deeply for the TOML parser; subsystems nest at most {MAX_DEPTH} levels"
    )


def test_a_negative_seed_names_the_seed(capsys):
    with pytest.raises(ValueError) as refused:
        make_controller("nnpid", seed=-1)
    assert str(refused.value) == (
        "seed must be an int >= 0, None (the default seed 1000) or 'random' (a fresh seed, "
        "recorded), got -1"
    )
    argv = ["simulate", "--scenario", "no-load", "--controller", "nnpid", "--seed", "-1"]
    with pytest.raises(SystemExit) as exited:  # argparse's usage error
        main(argv)
    assert exited.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "nnpid-cosim simulate: error: argument --seed: expected an int >= 0 or 'random', "
        "got '-1' (see nnpid-cosim simulate --help)"
    )
