"""Tests of the fast figures: envelope decimation, fixed ticks, the figure writer."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from nnpid_cosim.analysis.decimate import envelope_indices, pixel_buckets  # noqa: E402
from nnpid_cosim.analysis.figures import errors_figure  # noqa: E402
from nnpid_cosim.analysis.frozen_ticks import freeze_ticks  # noqa: E402
from nnpid_cosim.experiments.report_figures import (  # noqa: E402
    FigureFailure,
    FigureJob,
    write_figures,
)


def _hard_line(n: int = 20_000) -> tuple[np.ndarray, np.ndarray]:
    """A step response with a one-sample spike, a one-sample dip, noise and a late step."""
    rng = np.random.default_rng(3)
    t = np.arange(n) * 1e-3
    y = 1.0 - np.exp(-5.0 * t) * np.cos(12.0 * t) + 0.01 * rng.standard_normal(n)
    y[n // 3] = 4.0  # an overshoot of one sample
    y[n // 2 + 7] = -3.0  # a dip of one sample
    y[3 * n // 4 + 13 :] += 2.0  # a step edge between two samples
    return t, y


def test_envelope_keeps_the_extremes_their_times_and_the_step_edge() -> None:
    t, y = _hard_line()
    keep = envelope_indices(y, 500)
    assert np.all(np.diff(keep) > 0) and keep[0] == 0 and keep[-1] == y.size - 1
    assert keep.size <= 2 * 500 + 2 < y.size // 10
    kept_t, kept_y = t[keep], y[keep]  # a subset of the samples, exactly
    assert kept_y.max() == y.max() and kept_y.min() == y.min()
    assert kept_t[np.argmax(kept_y)] == t[np.argmax(y)]
    assert kept_t[np.argmin(kept_y)] == t[np.argmin(y)]
    edge = 3 * y.size // 4 + 13  # both levels of the step, right at the jump, are kept
    column = slice(edge - edge % 40, edge - edge % 40 + 40)
    assert y[column].min() in kept_y[(kept_t >= t[column][0]) & (kept_t <= t[column][-1])]
    assert y[column].max() in kept_y[(kept_t >= t[column][0]) & (kept_t <= t[column][-1])]


def test_envelope_has_the_lines_extent_in_every_pixel_column() -> None:
    t, y = _hard_line()
    keep = envelope_indices(y, 500)  # 20000 / 500: columns of 40 samples
    column_of_kept = keep // 40
    for column in range(500):
        mine = y[keep[column_of_kept == column]]
        full = y[40 * column : 40 * (column + 1)]
        assert mine.min() == full.min() and mine.max() == full.max()


def test_envelope_keeps_short_and_non_finite_lines_whole() -> None:
    _, y = _hard_line(1002)
    np.testing.assert_array_equal(envelope_indices(y, 500), np.arange(1002))
    _, y = _hard_line()
    y[100] = np.nan  # a diverged run: the line breaks there, so every sample is drawn
    np.testing.assert_array_equal(envelope_indices(y, 500), np.arange(y.size))


def test_envelope_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match=r"n_buckets must be an integer >= 1, got 0"):
        envelope_indices(np.zeros(10), 0)
    with pytest.raises(ValueError, match=r"y must be 1-D, got shape \(2, 5\)"):
        envelope_indices(np.zeros((2, 5)), 3)
    assert pixel_buckets(5.5, 130) == 715


def _long_traces() -> dict[str, dict[str, np.ndarray]]:
    t, y = _hard_line()
    qr = np.radians([45.0, -30.0, 60.0, 30.0])
    q = qr[None, :] * (1.0 - 0.1 * y[:, None])
    return {"pid": {"t": t, "r": np.broadcast_to(qr, q.shape), "q": q}}


def test_error_figure_draws_the_envelope_of_long_traces() -> None:
    traces = _long_traces()
    fig = errors_figure(traces, scenario="no-load")
    try:
        panels = [ax for ax in fig.axes if ax.get_title().startswith("joint")]
        t, r, q = (traces["pid"][k] for k in ("t", "r", "q"))
        for j, ax in enumerate(panels):
            line = ax.get_lines()[1]  # the zero line, then the controller
            error = np.degrees(r[:, j]) - np.degrees(q[:, j])  # as drawn: deg, then r - q
            x, y = line.get_xdata(), line.get_ydata()
            assert 1000 < x.size < 2 * 715 + 3
            assert np.isin(x, t).all()  # a subset of the samples
            assert y.max() == error.max() and y.min() == error.min()
            assert x[np.argmax(y)] == t[np.argmax(error)]
            inset = next(c for c in ax.get_children() if isinstance(c, plt.Axes))
            zoom = inset.get_lines()[1]
            sel = t >= inset.get_xlim()[0]
            assert zoom.get_ydata().max() == error[sel].max()
            assert zoom.get_xdata().size < sel.sum() // 5
    finally:
        plt.close(fig)


@pytest.mark.parametrize("amplitude_deg", [0.01, 60.0, 5000.0])
def test_the_fixed_layout_keeps_every_text_inside_the_figure_and_off_the_panels(
    amplitude_deg: float,
) -> None:
    from nnpid_cosim.analysis.figures import angles_figure, u_figure

    t = np.arange(5000) * 1e-3
    wave = np.radians(amplitude_deg) * np.sin(7.0 * t)[:, None] * np.array([1.0, -2.0, 0.5, 3.0])
    names = ["nnpid-ac", "ckf-nnpid", "nnpid", "pid", "pid-tuned", "lqr-i", "nmpc"]
    traces = {n: {"t": t, "r": np.zeros_like(wave), "q": (k + 1) * wave / 7,
                  "u": 5.0 * np.tanh(wave + k)} for k, n in enumerate(names)}  # fmt: skip
    for make in (errors_figure, angles_figure, u_figure):
        fig = make(traces, scenario="a-long-scenario-name")
        try:
            fig.canvas.draw()
            renderer = fig.canvas.get_renderer()
            page = fig.bbox
            panels = [ax for ax in fig.axes if ax.get_title().startswith("joint")]
            boxes = [ax.get_tightbbox(renderer) for ax in panels]
            for box in boxes:  # tick labels, axis labels and titles inside the figure
                assert page.x0 - 0.5 <= box.x0 and box.x1 <= page.x1 + 0.5, make.__name__
                assert page.y0 - 0.5 <= box.y0 and box.y1 <= page.y1 + 0.5, make.__name__
            for i, a in enumerate(boxes):  # no panel's texts on another panel
                for b in boxes[i + 1 :]:
                    assert not a.overlaps(b), make.__name__
            legend = fig.legends[0].get_window_extent(renderer)
            title = fig._suptitle.get_window_extent(renderer)
            assert all(legend.y1 <= box.y0 + 0.5 for box in boxes), make.__name__
            assert all(box.y1 <= title.y0 + 0.5 for box in boxes), make.__name__
        finally:
            plt.close(fig)


def _png(fig) -> np.ndarray:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=130)
    plt.close(fig)
    buffer.seek(0)
    return mpimg.imread(buffer)


@pytest.mark.parametrize("scale", [1.0, 1e-6])
def test_fixed_ticks_draw_the_same_picture(scale: float) -> None:
    def figure(freeze: bool):
        fig, axes = plt.subplots(1, 2, figsize=(6, 3), sharex=True)
        for k, ax in enumerate(axes):
            ax.plot(np.linspace(0.0, 3.0, 50), scale * np.sin(np.linspace(0, 3 + k, 50)) - 7 * k)
            ax.set_title(f"joint {k + 1}")
        fig.tight_layout()
        if freeze:
            freeze_ticks(fig)
        return fig

    frozen = figure(True)
    assert all(type(ax.xaxis.get_major_locator()).__name__ == "FixedLocator" for ax in frozen.axes)
    # an axis with an offset or scale text (1e-6) keeps the formatter that draws it
    kinds = {type(ax.yaxis.get_major_formatter()).__name__ for ax in frozen.axes}
    assert kinds == ({"ScalarFormatter"} if scale < 1 else {"FixedFormatter"})
    np.testing.assert_array_equal(_png(frozen), _png(figure(False)))


def _learning_rows() -> list[dict[str, object]]:
    rows = []
    for joint in (1, 2, 3, 4):
        row = {"scenario": "repeated-steps", "controller": "pid", "joint": joint}
        row.update({f"iae_move{i}_deg_s": 10.0 / i for i in range(1, 6)})
        rows.append(row)
    return rows


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_figure_loses_no_other(tmp_path, workers: int) -> None:
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    out = tmp_path / "figures"
    out.mkdir()
    jobs = [
        FigureJob("scenario", "max-load", str(out), trace_files={"pid": str(tmp_path / "bad.csv")}),
        FigureJob("learning", "repeated-steps", str(out), rows=_learning_rows()),
        FigureJob("learning", "point-to-point", str(out), rows=_learning_rows()),
    ]
    files, failures = write_figures(jobs, workers=workers)
    assert [p.name for p in files] == ["repeated-steps_learning.png", "repeated-steps_learning.pdf"]
    assert files[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert files[1].read_bytes().rstrip().endswith(b"%%EOF")
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in files)
    assert failures == [
        FigureFailure(
            "max-load figures",
            f"ValueError: {tmp_path / 'bad.csv'}: not a trace file: no column 't'",
        ),
        FigureFailure(
            "point-to-point_learning",
            "ValueError: no rows of scenario 'point-to-point' to draw learning curves from",
        ),
    ]


def test_figure_writer_rejects_bad_arguments(tmp_path) -> None:
    with pytest.raises(ValueError, match=r"workers must be an integer >= 1, got 0"):
        write_figures([], workers=0)
    with pytest.raises(ValueError, match=r"unknown figure kind 'table'; accepted: scenario, "):
        FigureJob("table", "no-load", str(tmp_path))
