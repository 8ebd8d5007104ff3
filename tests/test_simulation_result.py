"""SimulationResult's exports: CSV columns and units, and the pandas frame."""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.diagram import SimulationResult


def _result() -> SimulationResult:
    t = np.arange(4) * 0.5
    data = np.column_stack([np.sin(t), t, 2 * t, 3 * t])
    return SimulationResult(
        t, data, {"g.y": (0, 1), "arm.q": (1, 4)}, {"g.y": "1", "arm.q": "rad"}, step=0.5
    )


def test_to_pandas_has_the_csv_columns_the_values_and_the_units():
    pd = pytest.importorskip("pandas")  # in the test extra; optional for users
    result = _result()
    frame = result.to_pandas()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == ["g.y", "arm.q[1]", "arm.q[2]", "arm.q[3]"]
    assert frame.index.name == "time" and np.array_equal(frame.index.to_numpy(), result.time)
    np.testing.assert_array_equal(frame["arm.q[2]"].to_numpy(), result["arm.q[2]"])
    np.testing.assert_array_equal(frame.to_numpy(), np.column_stack([result["g.y"],
                                                                     result["arm.q"]]))  # fmt: skip
    assert frame.attrs["units"] == {"g.y": "1", "arm.q[1]": "rad", "arm.q[2]": "rad",
                                    "arm.q[3]": "rad"}  # fmt: skip
    assert frame.attrs["step"] == 0.5
    assert list(result.to_pandas(["arm.q"]).columns) == ["arm.q[1]", "arm.q[2]", "arm.q[3]"]


def test_to_pandas_without_pandas_says_how_to_install_it(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match="needs pandas.*pip install pandas"):
        _result().to_pandas()
