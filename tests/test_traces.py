"""The one trace schema: SI inside, degrees in the file, written atomically."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.traces import TRACE_COLUMNS, TRACE_SCHEMA, read_trace, trace_array, write_trace


class _Run:
    time = np.array([0.0, 0.001, 0.002])
    r = np.tile(np.radians([45.0, -30.0, 60.0, 30.0]), (3, 1))
    q = np.array([[0.0, -math.pi / 2, 0.0, 0.0]] * 3)
    u = np.array([[5.0, -5.0, 1.25, 0.0]] * 3)


def test_a_trace_file_is_in_degrees_and_reads_back_in_radians(tmp_path):
    assert TRACE_COLUMNS == ("t", "r1", "r2", "r3", "r4", "q1", "q2", "q3", "q4",
                             "u1", "u2", "u3", "u4")  # fmt: skip
    assert {TRACE_SCHEMA[c][0] for c in ("r1", "q4")} == {"deg"} and TRACE_SCHEMA["u2"][0] == "V"
    array = trace_array(_Run)
    np.testing.assert_array_equal(array[:, 5:9], _Run.q)  # SI inside
    path = write_trace(tmp_path / "traces" / "x.csv", array)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(TRACE_COLUMNS)
    assert lines[1] == "0,45,-30,60,30,0,-90,0,0,5,-5,1.25,0"  # degrees at the edge
    assert not list(path.parent.glob("*.tmp"))
    back = read_trace(path)
    np.testing.assert_allclose(back["q"], _Run.q, atol=1e-12)
    np.testing.assert_allclose(back["r"], _Run.r, atol=1e-12)
    np.testing.assert_array_equal(back["u"], _Run.u)
    np.testing.assert_array_equal(back["t"], _Run.time)


def test_reading_a_file_that_is_not_a_trace_says_so(tmp_path):
    path = tmp_path / "other.csv"
    path.write_text("time,arm.q[1]\n0,1\n")
    with pytest.raises(ValueError, match="not a trace file: no column 't'"):
        read_trace(path)


def test_a_trace_file_has_the_bytes_of_numpy_savetxt(tmp_path):
    """The fast writer formats as ``np.savetxt(fmt="%.10g", delimiter=",")`` does, to the
    byte: tiny and huge magnitudes, signed zero, inf and NaN."""
    rng = np.random.default_rng(7)
    array = rng.normal(size=(200, len(TRACE_COLUMNS))) * np.logspace(-14, 14, len(TRACE_COLUMNS))
    array[3, 4], array[5, 6], array[7, 2], array[9, 10] = np.inf, np.nan, -0.0, -1e300
    path = write_trace(tmp_path / "x.csv", array)
    expected = array.copy()
    expected[:, 1:9] = np.degrees(expected[:, 1:9])  # the angles r, q
    reference = tmp_path / "ref.csv"
    np.savetxt(reference, expected, fmt="%.10g", delimiter=",",
               header=",".join(TRACE_COLUMNS), comments="")  # fmt: skip
    assert path.read_bytes() == reference.read_bytes()
    # and reads back as numpy's own CSV reader reads it (inf and NaN included)
    back = read_trace(path)
    table = np.genfromtxt(reference, delimiter=",", skip_header=1)
    np.testing.assert_array_equal(back["t"], table[:, 0])
    np.testing.assert_array_equal(back["q"], np.radians(table[:, 5:9]))
    np.testing.assert_array_equal(back["u"], table[:, 9:13])


def test_a_trace_file_with_a_bad_value_or_row_says_which_file(tmp_path):
    header = ",".join(TRACE_COLUMNS)
    bad_value = tmp_path / "bad.csv"
    bad_value.write_text(header + "\n" + ",".join(["0"] * 12 + ["x"]) + "\n")
    with pytest.raises(ValueError, match=r"bad\.csv: not a trace file: .*'x'"):
        read_trace(bad_value)
    short_rows = tmp_path / "short.csv"
    short_rows.write_text(header + "\n" + ",".join(["0"] * 12) + "\n")
    with pytest.raises(ValueError, match=r"short\.csv: not a trace file: 12 values a row for 13"):
        read_trace(short_rows)
    empty = tmp_path / "empty.csv"
    empty.write_text(header + "\n")
    assert read_trace(empty)["q"].shape == (0, 4)
