"""docs/controllers.md and ``build-fmu --help`` name every registered controller, and the
control.margin pitfall documented there is what the code gives."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nnpid_cosim.controllers import CONTROLLERS

DOC = Path(__file__).parents[1] / "docs" / "controllers.md"


def test_every_registered_controller_is_in_the_docs_and_in_build_fmu_help():
    table = set(re.findall(r"^\| `([a-z0-9-]+)` \| `\w+` \|", DOC.read_text(), re.M))
    wide = {**os.environ, "COLUMNS": "1000"}  # argparse wraps (and breaks at hyphens) less
    out = subprocess.run([sys.executable, "-m", "nnpid_cosim.cli", "build-fmu", "--help"],
                         capture_output=True, text=True, check=True, env=wide).stdout  # fmt: skip
    listed = " ".join(out.split())
    missing_doc = [n for n in CONTROLLERS if n not in table]
    missing_help = [n for n in CONTROLLERS if not re.search(rf"[ (]{re.escape(n)}[,)]", listed)]
    assert not missing_doc, f"not in docs/controllers.md's table: {missing_doc}"
    assert not missing_help, f"not in build-fmu --help: {missing_help}"


def test_the_margin_pitfall_is_as_documented():
    control = pytest.importorskip("control")
    from nnpid_cosim.analysis.classical import (
        arm_channels,
        discrete_pid,
        loop_at_a_time,
        loop_margins,
    )  # fmt: skip
    from nnpid_cosim.constants import STEP
    from nnpid_cosim.plants import Q_REF, ArmParameters

    _, plant = arm_channels(ArmParameters(payload=0.0), np.asarray(Q_REF), STEP)
    pids = [discrete_pid(25.0, 1.5, -1.0, STEP) for _ in range(4)]
    loop = loop_at_a_time(plant, pids, 1, STEP)
    gm_db, pm, crossover = loop_margins(loop, STEP)
    assert (round(gm_db, 1), round(pm, 1), round(crossover)) == (3.9, 44.0, 20)
    gm, pm_wrong, _, _ = control.margin(loop)
    assert (round(20 * math.log10(gm), 1), round(pm_wrong, 1)) == (-0.8, -48.6)
    text = DOC.read_text()
    assert "-48.6 deg" in text and "-0.8 dB" in text and "44.0 deg and 3.9 dB" in text
