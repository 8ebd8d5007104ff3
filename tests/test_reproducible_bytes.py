"""The same campaign writes the same bytes however its workers were scheduled: ``metrics.csv``
in the order of the configurations (its rows are appended as runs finish, then written again
in order), and figures without a date in their PDF or SVG metadata."""

from __future__ import annotations

import csv

import pytest

from nnpid_cosim.analysis.tables import COLUMNS
from nnpid_cosim.experiments.sweep import RunResult
from nnpid_cosim.experiments.sweep.csv_views import CsvViews
from nnpid_cosim.experiments.sweep.expand import make_config


def _result(config, value: float) -> RunResult:
    rows = [{"joint": j, "iae_deg_s": value + j, "diverged": False} for j in range(1, 5)]
    return RunResult(config, "ok", rows)


def _table(path) -> list[tuple[str, str, str]]:
    with path.open(newline="") as fh:
        return [(r["controller"], r["seed"], r["joint"]) for r in csv.DictReader(fh)]


def test_metrics_csv_keeps_rows_as_runs_finish_and_ends_in_configuration_order(tmp_path):
    configs = [make_config("no-load", name, seed, t_end=0.01)
               for name in ("pid", "nnpid-ac") for seed in (100, 101)]  # fmt: skip
    order = {c.run_id: i for i, c in enumerate(configs)}
    kept = [
        {
            **_result(configs[2], 0.0).rows[0],
            "run_id": configs[2].run_id,
            "scenario": "no-load",
            "controller": "nnpid-ac",
            "plant": "analytical",
            "seed": 100,
        }
    ]  # fmt: skip  (a resumed run's stored row)
    views = CsvViews(tmp_path, kept, order)
    finished = [configs[3], configs[0], configs[1]]  # the order the workers returned them
    for i, config in enumerate(finished):
        views.add(_result(config, 10.0 * i))
    # before close: every row is on disk already, in the order the runs finished
    arrived = _table(tmp_path / "metrics.csv")
    first_joint = [row[:2] for row in arrived if row[2] == "1"]
    assert first_joint == [("nnpid-ac", "100"), ("nnpid-ac", "101"), ("pid", "100"), ("pid", "101")]
    views.close([_result(c, 0.0) for c in finished])
    final = _table(tmp_path / "metrics.csv")
    first_joint = [row[:2] for row in final if row[2] == "1"]
    assert first_joint == [("pid", "100"), ("pid", "101"), ("nnpid-ac", "100"), ("nnpid-ac", "101")]
    assert [row[2] for row in final[:4]] == ["1", "2", "3", "4"]  # a run's joints in order
    assert sorted(final) == sorted(arrived)  # the same rows, only reordered
    with (tmp_path / "metrics.csv").open() as fh:
        assert fh.readline().strip().split(",") == list(COLUMNS)


@pytest.mark.parametrize("fmt", ["pdf", "svg"])
def test_a_saved_figure_carries_no_date(tmp_path, fmt):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nnpid_cosim.analysis.figures import save_figure as save_scenario_figure
    from nnpid_cosim.commands.outputs import save_figure

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    text = save_figure(fig, tmp_path / f"a.{fmt}").read_bytes()
    assert b"CreationDate" not in text and b"<dc:date>" not in text
    if fmt == "pdf":
        paths = save_scenario_figure(fig, tmp_path / "b")
        pdf = next(p for p in paths if p.suffix == ".pdf").read_bytes()
        assert b"CreationDate" not in pdf
