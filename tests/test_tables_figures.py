"""Tests of nnpid_cosim.analysis.tables and nnpid_cosim.analysis.figures."""

from __future__ import annotations

import csv
import math
import statistics

import matplotlib.image as mpimg
import numpy as np
import pytest

from nnpid_cosim.analysis.figures import (
    angles_figure,
    errors_figure,
    gains_figure,
    save_scenario_figures,
    u_figure,
)
from nnpid_cosim.analysis.tables import (
    COLUMNS,
    PAPER_TABLE1,
    build_table1,
    load_metrics,
    summarize,
    table1_markdown,
)

CONTROLLERS = ("pid", "nnpid", "ckf-nnpid", "nnpid-ac", "pid-tuned")
SCENARIOS = ("no-load", "max-load")


def _rows() -> list[dict[str, object]]:
    rng = np.random.default_rng(7)
    rows = []
    for scenario in SCENARIOS:
        for controller in CONTROLLERS:
            for joint in (1, 2, 3, 4):
                for seed in range(100, 105):
                    rows.append(
                        {
                            "scenario": scenario,
                            "controller": controller,
                            "plant": "analytical",
                            "joint": joint,
                            "seed": seed,
                            "e_ss_deg": rng.uniform(0, 1),
                            "peak_time_s": rng.uniform(0.2, 1.0),
                            "settling_time_s": rng.uniform(0.5, 3.0),
                            "overshoot_pct": rng.uniform(0, 30),
                            "rise_time_s": rng.uniform(0.1, 0.5),
                            "iae_deg_s": rng.uniform(1, 10),
                            "max_abs_u_V": 5.0,
                            "saturated_frac": rng.uniform(0, 0.5),
                            "diverged": False,
                        }
                    )
    return rows


def _table1_line(text: str, label: str) -> list[str]:
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == label:
            return cells
    raise AssertionError(f"no row {label!r}")


def test_table1_has_the_papers_numbers_and_our_medians() -> None:
    rows = _rows()
    text = table1_markdown(rows)
    expected_paper = {
        "NNPID-AC": ("0.05", "0.44", "0.63", "15.50"),
        "Hybrid CKF-NNPID": ("0.53", "0.60", "2.6", "34.45"),
        "NNPID": ("3.13", "0.51", "1.29", "22.85"),
        "PID": ("0.33", "1.25", "3.02", "11.30"),
    }
    keys = {"NNPID-AC": "nnpid-ac", "Hybrid CKF-NNPID": "ckf-nnpid", "NNPID": "nnpid", "PID": "pid"}
    cols = ("e_ss_deg", "peak_time_s", "settling_time_s", "overshoot_pct")
    fmts = ("{:.3f}", "{:.3f}", "{:.3f}", "{:.2f}")
    for label, paper in expected_paper.items():
        cells = _table1_line(text, label)
        assert tuple(cells[1::2][:4]) == paper
        for k, (col, fmt) in enumerate(zip(cols, fmts, strict=True)):
            values = [
                r[col]
                for r in rows
                if r["scenario"] == "max-load"
                and r["joint"] == 2
                and r["controller"] == keys[label]
            ]
            assert len(values) == 5
            s = summarize(rows, col, scenario="max-load", controller=keys[label], joint=2)
            # the median's bootstrap interval lies within the sample and brackets the median
            assert min(values) <= s.ci_low <= statistics.median(values) <= s.ci_high
            assert s.ci_high <= max(values)
            want = (f"{fmt.format(statistics.median(values))} "
                    f"[{fmt.format(s.ci_low)}, {fmt.format(s.ci_high)}]")  # fmt: skip
            assert cells[2 + 2 * k] == want, (label, col)
    assert PAPER_TABLE1["nnpid-ac"]["overshoot_pct"] == 15.5
    # a controller the paper does not have gets dashes in the paper's columns
    tuned = _table1_line(text, "PID (tuned)")
    assert tuned[1::2][:4] == ["-", "-", "-", "-"]


def test_not_settled_and_diverged_count_as_worst(tmp_path) -> None:
    rows = _rows()
    sel = [r for r in rows if r["scenario"] == "max-load" and r["controller"] == "pid"]
    sel = [r for r in sel if r["joint"] == 2]
    sel[0]["settling_time_s"] = float("nan")
    sel[1]["diverged"] = True
    s = summarize(rows, "settling_time_s", scenario="max-load", controller="pid", joint=2)
    finite = sorted(float(r["settling_time_s"]) for r in sel[2:])
    assert s.median == finite[-1]  # the two bad seeds are the two largest of five
    assert math.isinf(s.worst) and s.n == 5 and s.n_missing == 1 and s.n_diverged == 1
    text = table1_markdown(rows, t_min={"max-load": 0.5})
    cells = _table1_line(text, "PID")
    # the upper bound of the interval is a bad seed: not settled
    assert cells[6].endswith(", n.s.] [1/5 n.s.] [1/5 diverged]"), cells[6]
    assert cells[-1] == f"{finite[-1] / 0.5:.2f}"  # Ts / T_min


def test_build_table1_from_csv(tmp_path) -> None:
    rows = _rows()
    path = tmp_path / "metrics.csv"
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        writer.writeheader()
        writer.writerows(rows)
    loaded = load_metrics(path)
    assert loaded[3]["seed"] == 103 and loaded[3]["e_ss_deg"] == pytest.approx(rows[3]["e_ss_deg"])
    out = tmp_path / "table1.md"
    text = build_table1(path, out, t_min={"no-load": 0.4, "max-load": 0.5})
    assert out.read_text(encoding="utf-8") == text
    assert "### Table 1: max-load, joint 2 (analytical plant)" in text
    for scenario in SCENARIOS:
        assert f"### {scenario} (analytical plant)" in text
    assert text.count("| joint 3 |") == len(SCENARIOS)
    # a per-scenario median, recomputed from the rows
    vals = [
        r["iae_deg_s"]
        for r in rows
        if r["scenario"] == "no-load" and r["joint"] == 4 and r["controller"] == "nnpid"
    ]
    s = summarize(rows, "iae_deg_s", scenario="no-load", controller="nnpid", joint=4)
    assert s.median == pytest.approx(statistics.median(vals))
    assert f"{statistics.median(vals):.3f} [{s.ci_low:.3f}, {s.ci_high:.3f}]" in text


def test_load_metrics_rejects_bad_rows() -> None:
    row = _rows()[0]
    bad = dict(row)
    del bad["seed"]
    with pytest.raises(ValueError, match="lacks the column"):
        load_metrics([bad])
    bad = dict(row, e_ss_deg="abc")
    with pytest.raises(ValueError, match="e_ss_deg must be a number"):
        load_metrics([bad])


def _traces() -> dict[str, dict[str, np.ndarray]]:
    t = np.arange(0.0, 2.0005, 1e-3)
    q0, qr = np.radians([0, -90, 0, 0]), np.radians([45, -30, 60, 30])
    out = {}
    for k, name in enumerate(("pid", "nnpid-ac", "my-controller")):
        y = 1.0 - np.exp(-(3.0 + 2 * k) * t)
        q = q0 + (qr - q0) * y[:, None]
        out[name] = {"t": t, "r": np.broadcast_to(qr, q.shape), "q": q}
    return out


def test_figures_are_written_and_labelled(tmp_path) -> None:
    traces = _traces()
    paths = save_scenario_figures(traces, tmp_path, scenario="disturbance", disturbance_time=1.0)
    assert [p.name for p in paths] == [f"disturbance_{k}.{f}" for k in ("angles", "errors")
                                       for f in ("png", "pdf")]  # fmt: skip
    for p in paths:
        if p.suffix == ".png":
            img = mpimg.imread(p)
            assert img.shape[0] > 500 and img.shape[1] > 1000
        else:  # a vector figure: the lines are paths, not an embedded raster
            data = p.read_bytes()
            assert data[:5] == b"%PDF-" and b"/Subtype /Image" not in data
    fig = angles_figure(traces, scenario="max-load", disturbance_time=1.0)
    try:
        axes = [ax for ax in fig.axes if ax.get_visible()]
        assert len(axes) == 4
        assert fig.get_suptitle() == "Joint angles, scenario 'max-load'"
        assert [ax.get_title() for ax in axes] == ["joint 1", "joint 2", "joint 3", "joint 4"]
        assert all(ax.get_ylabel() == "angle (deg)" for ax in axes)
        assert axes[2].get_xlabel() == "time (s)"
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert labels == ["reference", "NNPID-AC", "PID", "my-controller", "disturbance (t = 1 s)"]
        # the reference of joint 2 is drawn in degrees
        ref = axes[1].get_lines()[0]
        assert np.allclose(ref.get_ydata(), -30.0)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_error_figure_has_a_zoom_inset_per_joint() -> None:
    import matplotlib.pyplot as plt

    traces = _traces()
    fig = errors_figure(traces, scenario="no-load")
    try:
        panels = [ax for ax in fig.axes if ax.get_title().startswith("joint")]
        assert len(panels) == 4
        for j, ax in enumerate(panels):
            assert ax.get_ylabel() == "error r - q (deg)"
            insets = [c for c in ax.get_children() if isinstance(c, plt.Axes)]
            assert len(insets) == 1
            assert insets[0].get_xlim() == pytest.approx((0.8, 2.0))
            # the NNPID-AC error in degrees, the zoomed window of the trace
            t, r, q = (traces["nnpid-ac"][k] for k in ("t", "r", "q"))
            line = insets[0].get_lines()[1]  # the zero line, then NNPID-AC (listed first)
            sel = t >= 0.8
            expected = np.degrees(r[sel, j] - q[sel, j])
            # drawn: samples of the window (its min/max envelope), with its extremes
            index = np.searchsorted(t[sel], line.get_xdata())
            np.testing.assert_array_equal(t[sel][index], line.get_xdata())
            assert np.allclose(line.get_ydata(), expected[index])
            assert np.isclose(line.get_ydata().max(), expected.max())
            assert np.isclose(line.get_ydata().min(), expected.min())
    finally:
        plt.close(fig)


def test_figures_reject_bad_traces() -> None:
    traces = _traces()
    traces["pid"] = {"t": traces["pid"]["t"], "q": traces["pid"]["q"]}
    with pytest.raises(ValueError, match="lacks 'r'"):
        angles_figure(traces, scenario="x")
    with pytest.raises(ValueError, match="no traces"):
        angles_figure({}, scenario="x")


def test_u_and_gains_figures(tmp_path) -> None:
    import matplotlib.pyplot as plt

    traces = _traces()
    for k, tr in enumerate(traces.values()):
        tr["u"] = np.full(tr["q"].shape, 1.0 + k)
    paths = save_scenario_figures(traces, tmp_path, scenario="no-load")
    assert [p.name for p in paths][-2:] == ["no-load_u.png", "no-load_u.pdf"]
    fig = u_figure(traces, scenario="no-load")
    try:
        axes = [ax for ax in fig.axes if ax.get_visible()]
        assert len(axes) == 4 and axes[0].get_ylabel() == "u (V)"
        ys = sorted({float(line.get_ydata()[0]) for line in axes[0].get_lines()})
        assert ys == [-5.0, 1.0, 2.0, 3.0, 5.0]  # the three commands and the +-5 V limit
    finally:
        plt.close(fig)
    t = np.linspace(0.0, 1.0, 11)
    gains = {"nnpid-ac": {"t": t, "kp": np.outer(t, [1, 2, 3, 4]), "ki": np.ones((11, 4)),
                          "kd": np.zeros((11, 4))}}  # fmt: skip
    fig = gains_figure(gains, scenario="max-load")
    try:
        axes = fig.axes
        assert len(axes) == 12  # Kp, Ki, Kd x 4 joints
        assert [axes[i].get_ylabel() for i in (0, 4, 8)] == [
            "Kp (V/rad)", "Ki (V/(rad s))", "Kd (V s/rad)"]  # fmt: skip
        np.testing.assert_allclose(axes[3].get_lines()[0].get_ydata(), 4 * t)  # Kp of joint 4
    finally:
        plt.close(fig)
    with pytest.raises(ValueError, match="lack"):
        gains_figure({"x": {"t": t, "kp": t}}, scenario="max-load")


def test_even_count_median_is_the_mean_of_the_middle_two() -> None:
    rows = [dict(scenario="no-load", controller="pid", plant="analytical", joint=1, seed=s,
                 diverged=False, settling_time_s=v) for s, v in zip(range(4), (1.0, 2.0, 3.0, 10.0),
                                                                     strict=True)]  # fmt: skip
    s = summarize(rows, "settling_time_s", scenario="no-load", controller="pid", joint=1)
    assert s.median == 2.5 and s.worst == 10.0
    assert 1.0 <= s.ci_low <= 2.5 <= s.ci_high <= 10.0


def test_interval_does_not_depend_on_the_order_of_the_rows() -> None:
    # a parallel reproduce appends the runs in the order they finish: the bootstrap interval of
    # a cell must be a function of the (seed, value) pairs, not of their order in the file
    # (with this sample, 30 orders gave two different intervals before the runs were sorted)
    values = 0.5 + 0.01 * np.random.default_rng(3).standard_cauchy(20)
    rows = [
        dict(scenario="no-load", controller="nnpid-ac", plant="analytical", joint=1,
             seed=100 + i, diverged=False, peak_time_s=v)
        for i, v in enumerate(values)
    ]  # fmt: skip
    intervals = set()
    for order in range(30):
        perm = np.random.default_rng(order).permutation(len(rows))
        s = summarize([rows[i] for i in perm], "peak_time_s", scenario="no-load",
                      controller="nnpid-ac", joint=1)  # fmt: skip
        assert s.median == float(np.median(values))
        intervals.add((s.ci_low, s.ci_high))
    assert len(intervals) == 1
