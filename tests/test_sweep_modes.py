"""The run mode of a sweep: the spec's ``[run] mode``, ``nnpid-cosim sweep --mode``, the mode
stored with every run, and why resuming in the other mode mixes nothing: the two modes give
the same stored results bit for bit. No timing here: see benchmarks/bench_sweep.py."""

from __future__ import annotations

import io
import json
import textwrap

import numpy as np
import pytest

from nnpid_cosim import cli
from nnpid_cosim.experiments.sweep import ResultStore, SpecError, expand, loads_spec, run_sweep

pq = pytest.importorskip("pyarrow.parquet")

#: 4 runs: PID and NNPID-AC, 2 seeds, 0.5 s with the disturbance pulse at 0.2 s
SPEC = """\
name = "modes"
controllers = ["pid", "nnpid-ac"]
scenarios = ["disturbance"]
seeds = {seeds}

[run]
t_end = 0.5
{mode}

[fixed]
disturbance_start = 0.2
"""

#: columns that differ between two executions of the same runs (time, process, the mode)
VOLATILE = ("wall_time_s", "worker", "mode")


def _spec(mode: str = "", seeds: str = "[1, 2]", **kwargs):
    text = SPEC.format(mode=mode, seeds=seeds)
    return loads_spec(textwrap.dedent(text), source="spec.toml", **kwargs)


def _table(out):
    table = ResultStore(out).read_results()
    return table.sort_by([("run_id", "ascending"), ("joint", "ascending")])


def test_the_spec_reads_the_mode_and_configs_carry_it():
    assert _spec().mode == "auto"  # the default
    spec = _spec('mode = "accelerated"')
    assert spec.mode == "accelerated"
    fast, normal = expand(spec), expand(_spec('mode = "normal"'))
    assert [c.mode for c in fast] == ["accelerated"] * 4
    # the same runs: the mode is not part of a run's identity
    assert [c.run_id for c in fast] == [c.run_id for c in normal]


@pytest.mark.parametrize(
    ("mode", "words"),
    [
        ('mode = "fast"', "unknown run mode 'fast'; accepted: auto, normal, accelerated"),
        ("mode = true", "unknown run mode True; accepted: auto, normal, accelerated"),
        ('mode = "accelerated"\nplant = "fmu"', "'plant' (FMUBlock"),
    ],
)
def test_a_bad_mode_names_the_line_and_what_is_accepted(mode, words):
    text = SPEC.format(mode=mode, seeds="[1]")
    line = text.splitlines().index(mode.splitlines()[0]) + 1
    with pytest.raises(SpecError) as caught:
        loads_spec(text, source="spec.toml")
    message = str(caught.value)
    assert message.startswith(f"spec.toml:{line}: ") and words in message


def test_sweep_mode_on_the_command_line(tmp_path, capsys):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.format(mode="", seeds="[1]"))
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "o"), "--dry-run"]) == 0
    assert "auto mode" in capsys.readouterr().out
    argv = ["sweep", str(path), "--out", str(tmp_path / "o"), "--dry-run", "--mode",
            "accelerated"]  # fmt: skip
    assert cli.main(argv) == 0
    assert "accelerated mode" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        cli.main(["sweep", str(path), "--out", str(tmp_path / "o"), "--mode", "fast"])
    assert stop.value.code == 2
    assert "'auto', 'normal', 'accelerated'" in capsys.readouterr().err
    fmu = tmp_path / "fmu.toml"
    fmu.write_text(SPEC.format(mode='plant = "fmu"', seeds="[1]"))
    argv = ["sweep", str(fmu), "--out", str(tmp_path / "f"), "--mode", "accelerated"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "--mode accelerated:" in err and "'plant' (FMUBlock" in err
    assert not (tmp_path / "f").exists()  # nothing ran


def test_both_modes_store_the_same_results_and_resume_says_which_ran(tmp_path):
    normal_dir, mixed_dir = tmp_path / "normal", tmp_path / "mixed"
    reference = run_sweep(_spec('mode = "normal"', seeds="[1, 2, 3]"), normal_dir, jobs=1,
                          progress=False, summary=False)  # fmt: skip
    assert reference.complete
    # a campaign begun in accelerated mode (2 seeds), resumed in normal mode (+1 seed)
    first = run_sweep(_spec('mode = "accelerated"'), mixed_dir, jobs=1, progress=False,
                      summary=False)  # fmt: skip
    assert first.complete and len(first.results) == 4
    assert json.loads((mixed_dir / "sweep.json").read_text())["mode"] == "accelerated"
    notices = io.StringIO()
    second = run_sweep(_spec('mode = "normal"', seeds="[1, 2, 3]"), mixed_dir, jobs=1,
                       resume=True, progress=False, stream=notices, summary=False)  # fmt: skip
    assert second.skipped == 4 and len(second.results) == 2  # not run again
    said = notices.getvalue()
    assert "holds runs computed in accelerated mode; this session runs normal mode" in said
    a, b = _table(normal_dir), _table(mixed_dir)
    assert a.num_rows == b.num_rows == 6 * 4
    modes = b.column("mode").to_pylist()
    assert modes.count("accelerated") == 16 and modes.count("normal") == 8
    for name in a.column_names:
        if name in VOLATILE:
            continue
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype == np.float64:  # bit patterns: NaN == NaN, -0.0 != 0.0
            assert np.array_equal(x.view(np.int64), y.view(np.int64)), name
        else:
            assert list(x) == list(y), name


def test_runs_of_one_mode_resumed_in_the_same_mode_say_nothing(tmp_path):
    out = tmp_path / "o"
    run_sweep(_spec(seeds="[1]"), out, jobs=1, progress=False, summary=False)
    notices = io.StringIO()
    run_sweep(_spec(seeds="[1, 2]"), out, jobs=1, resume=True, progress=False, stream=notices,
              summary=False)  # fmt: skip
    assert "mode" not in notices.getvalue()
    # the spec's default "auto", stored as what it ran: accelerated on the analytical arm
    assert ResultStore(out).modes() == {"accelerated"}
