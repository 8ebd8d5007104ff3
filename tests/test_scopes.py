"""Scopes and plants: a Recorder runs in accelerated mode (the same samples as the normal
mode); LinearPlant keeps python-control's named input and output groups as ports."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from nnpid_cosim.blocks import Recorder, Sine
from nnpid_cosim.diagram import Diagram


def _scope(period: float | None) -> Diagram:
    d = Diagram()
    d.add("s", Sine([1.0, 2.0], 3.0))
    d.add("rec", Recorder({"q": 2}, sample_period=period))
    d.connect("s.y", "rec.q")
    return d


@pytest.mark.parametrize("period", [None, 0.01])
def test_a_recorder_runs_accelerated_and_keeps_the_same_samples(period):
    if shutil.which("gcc") is None:
        pytest.skip("the accelerated mode needs a C compiler")
    normal, fast = _scope(period), _scope(period)
    normal.run(0.05)
    fast.run(0.05, mode="accelerated")
    a, b = normal.blocks["rec"], fast.blocks["rec"]
    assert len(a.time) == (51 if period is None else 6)
    assert np.array_equal(a.time, b.time) and np.array_equal(a["q"], b["q"])
