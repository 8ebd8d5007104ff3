"""One owner of each project constant: ``N_JOINTS``, ``U_MAX``, ``STEP``, ``PLANTS``,
``WEIGHT_LIMIT`` and ``TUNING_JSON`` are assigned once, in their owner, and imported elsewhere."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: constant -> the module that owns it
OWNERS = {
    "N_JOINTS": "nnpid_cosim/constants.py",
    "U_MAX": "nnpid_cosim/constants.py",
    "STEP": "nnpid_cosim/constants.py",
    "WEIGHT_LIMIT": "nnpid_cosim/constants.py",
    "TUNING_JSON": "nnpid_cosim/constants.py",
    "PLANTS": "nnpid_cosim/experiments/scenario_records.py",
}
#: (module, name) still assigned outside the owner, with the reason; the list only shrinks.
NOT_YET_IMPORTED: dict[tuple[str, str], str] = {}


def _assignments(root: Path) -> set[tuple[str, str]]:
    """(module, name) of every module-level assignment of an owned constant."""
    found = set()
    for folder in ("nnpid_cosim", "plants", "analysis", "fmus"):
        for path in sorted((root / folder).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            for node in ast.parse(path.read_text(), rel).body:
                if isinstance(node, ast.Assign):
                    targets = node.targets
                elif isinstance(node, ast.AnnAssign):
                    targets = [node.target]
                else:
                    continue
                found.update(
                    (rel, t.id) for t in targets if isinstance(t, ast.Name) and t.id in OWNERS
                )
    return found


def test_each_constant_is_assigned_once_in_its_owner():
    found = _assignments(ROOT)
    assert {(OWNERS[name], name) for name in OWNERS} <= found
    others = found - {(owner, name) for name, owner in OWNERS.items()}
    assert sorted(others - set(NOT_YET_IMPORTED)) == []
    assert sorted(set(NOT_YET_IMPORTED) - others) == []  # an entry gone: unlist it


def test_the_constants_the_others_use_are_the_owners():
    from nnpid_cosim import constants, plants
    from nnpid_cosim.analysis.metrics import step_metrics
    from nnpid_cosim.blocks.drive import Drive
    from nnpid_cosim.blocks.faults import StuckActuator
    from nnpid_cosim.controllers import settings
    from nnpid_cosim.experiments.tuning import registry

    assert plants.N_JOINTS is constants.N_JOINTS == 4
    assert plants.ArmParameters().command_limit == constants.U_MAX == 5.0
    assert Drive().command_limit == constants.U_MAX
    assert StuckActuator(1.0, 0.5).value.tolist() == [constants.U_MAX]
    assert step_metrics.__kwdefaults__["u_max"] == constants.U_MAX
    # the controllers and the tuning read the owner's
    assert settings.TUNING_JSON is registry.TUNING_JSON is constants.TUNING_JSON
    assert constants.TUNING_JSON.is_file()
