"""The command line starts without loading the numerical stack.

``nnpid-cosim --help`` and every usage error are answered by the parser, which imports each
command module to build its subcommand: none of them may import CasADi, python-control,
fmpy, Optuna or the diagram master at module level (they cost seconds; each command imports
what it needs when it runs).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("casadi", "control", "fmpy", "optuna", "scipy", "nnpid_cosim.diagram",
         "nnpid_cosim.experiments.scenarios")  # fmt: skip


def test_building_the_parser_loads_none_of_the_numerical_stack():
    code = (
        "import sys; from nnpid_cosim.cli import build_parser; build_parser(); "
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_the_run_modes_of_the_command_line_are_the_masters():
    from nnpid_cosim.constants import RUN_MODES
    from nnpid_cosim.diagram import Diagram

    assert RUN_MODES == ("auto", "normal", "accelerated")
    with pytest.raises(ValueError) as info:
        Diagram().run(0.01, mode="fast")  # the master's one check lists the same modes
    assert str(info.value) == "unknown run mode 'fast'; accepted: " + ", ".join(RUN_MODES)
