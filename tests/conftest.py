"""Shared pytest fixtures.

``robot_arm_fmu``: the plant FMU ``RobotArm4.fmu``, built once per test session into a
temporary folder (never the repository's ``fmus/build``), so every test sees an FMU made
from the sources under test. Skipped where it cannot be built (no C compiler, not Linux).

``reference``: the small sweep of ``sweep_helpers.SMALL`` run in process once per session
(its folder and sorted result table), the reference of the sweep tests; ``sweep_command``:
``nnpid-cosim``'s entry point with the sweep command.

``default_sigint`` (every test): Python's own Ctrl-C handler is installed again before each
test, so a library that replaced it at the C level in an earlier test (a co-simulation
engine run in process) cannot hide the SIGINT that the interrupt tests send themselves.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def robot_arm_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Path of a freshly built ``RobotArm4.fmu`` (FMI 2.0, CS + ME, linux64)."""
    if not sys.platform.startswith("linux"):
        pytest.skip("RobotArm4.fmu is built for linux64 only")
    if not any(shutil.which(c) for c in (os.environ.get("CC"), "gcc", "cc") if c):
        pytest.skip("a C compiler is needed to build RobotArm4.fmu")
    from nnpid_cosim.fmus import build_fmu

    return build_fmu(tmp_path_factory.mktemp("robot_arm_fmu") / "RobotArm4.fmu")


@pytest.fixture(scope="session")
def robot_arm_fmu3(robot_arm_fmu: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Path of a freshly built FMI 3.0 ``RobotArm4.fmu`` (CS + ME, x86_64-linux)."""
    from nnpid_cosim.fmus import build_fmu

    return build_fmu(tmp_path_factory.mktemp("fmi3") / "RobotArm4.fmu", fmi_version=3)


@pytest.fixture(scope="session")
def robot_arm_fmu3_scalars(robot_arm_fmu: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Path of a freshly built FMI 3.0 ``RobotArm4.fmu`` with scalar variables (``--scalars``)."""
    from nnpid_cosim.fmus import build_fmu

    out = tmp_path_factory.mktemp("fmi3_scalars") / "RobotArm4.fmu"
    return build_fmu(out, fmi_version=3, scalars=True)


@pytest.fixture(scope="session")
def controller_fmu(robot_arm_fmu: Path, tmp_path_factory: pytest.TempPathFactory):
    """``controller_fmu(name, fmi_version=2, scalars=False)``: a controller FMU (seed 100),
    built once per session, version and variable layout."""
    from nnpid_cosim.fmus import build_fmu
    from nnpid_cosim.fmus.controller import controller_identifier, controller_recipe

    built: dict[tuple[str, int, bool], Path] = {}
    folder = tmp_path_factory.mktemp("controller_fmus")

    def get(name: str, fmi_version: int = 2, scalars: bool = False) -> Path:
        key = (name, fmi_version, scalars)
        if key not in built:
            sub = f"fmi{fmi_version}" + ("-scalars" if scalars else "")
            out = folder / sub / f"{controller_identifier(name)}.fmu"
            recipe = controller_recipe(name, seed=100)
            built[key] = build_fmu(out, fmi_version=fmi_version, recipe=recipe, scalars=scalars)
        return built[key]

    return get


# ------------------------------------------------------------------------------------ sweeps


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """The small sweep run in this process: the reference for every other engine."""
    pytest.importorskip("pyarrow.parquet")
    from sweep_helpers import _spec, _table

    from nnpid_cosim.experiments.sweep import run_sweep

    out = tmp_path_factory.mktemp("reference")
    result = run_sweep(_spec(), out, jobs=1, progress=False, summary=False)
    assert result.complete
    return out, _table(out)


@pytest.fixture
def sweep_command():
    """``nnpid-cosim``'s entry point, with the sweep command routed to its module."""
    from nnpid_cosim import cli

    assert cli.COMMANDS["sweep"][0] == "nnpid_cosim.commands.sweep"
    return cli.main


@pytest.fixture(autouse=True)
def default_sigint():
    """Python's own SIGINT handler during every test (module docstring)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
