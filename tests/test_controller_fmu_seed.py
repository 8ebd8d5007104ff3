"""The seed of a controller FMU (``build-fmu --controller NAME [--seed N|random]``).

Without ``--seed`` the same command builds the same FMU (the default seed
``DEFAULT_SEED``); the seed is recorded in the model description and printed on stderr;
``--seed N`` and ``--seed random`` change the weights, and the weights the FMU's binary
starts from are those of the Python block with the recorded seed.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from reference import make_reference  # noqa: E402
from test_controller_fmu import Slave  # noqa: E402

from nnpid_cosim.cli import main  # noqa: E402
from nnpid_cosim.constants import EVALUATION_SEEDS  # noqa: E402
from nnpid_cosim.fmus import controller as controller_fmus  # noqa: E402
from nnpid_cosim.fmus.controller import (  # noqa: E402
    DEFAULT_SEED,
    controller_recipe,
    recorded_seed,
)

NAME = "nnpid-ac"


def _build(capsys, out: Path, *extra: str) -> str:
    """Build the NNPID-AC FMU at ``out`` through the CLI; return its stderr."""
    assert main(["build-fmu", "--controller", NAME, "--out", str(out), *extra]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out.resolve())  # stdout: the path only
    return captured.err


def _entries(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _binary_start_weights(path: Path, tmp: Path) -> np.ndarray:
    """The w0 values the compiled FMU holds after instantiation (its start values)."""
    slave = Slave(path, tmp)
    variables = slave.model_description.modelVariables
    refs = [v.valueReference for v in variables if v.name.startswith("w0[")]
    values = np.array(slave.fmu.getReal(refs))
    slave.fmu.freeInstance()
    return values


def _block_weights(seed: int) -> np.ndarray:
    return np.asarray(make_reference(NAME, seed=seed).state["w"]).ravel()


def test_the_default_seed_is_neither_an_evaluation_nor_a_tuning_seed():
    assert DEFAULT_SEED not in EVALUATION_SEEDS and DEFAULT_SEED not in range(5)


def test_two_builds_without_seed_are_the_same_fmu(tmp_path, capsys):
    a, b = tmp_path / "a" / "NNPIDAC.fmu", tmp_path / "b" / "NNPIDAC.fmu"
    err = _build(capsys, a)
    assert f"NNPIDAC.fmu: initial weights w0 from seed {DEFAULT_SEED} (the default" in err
    _build(capsys, b)
    first, second = _entries(a), _entries(b)
    assert first["modelDescription.xml"] == second["modelDescription.xml"]
    assert {n: t for n, t in first.items() if n.startswith("sources/")} == {
        n: t for n, t in second.items() if n.startswith("sources/")
    }
    assert a.read_bytes() == b.read_bytes()  # binary and zip too, on one machine and gcc
    # the seed is recorded, and it is the one the weights were drawn with
    assert recorded_seed(a) == DEFAULT_SEED
    md = fmpy.read_model_description(str(a))
    assert f"initial weights w0 from seed {DEFAULT_SEED}" in md.description
    expected = _block_weights(DEFAULT_SEED)
    starts = [float(v.start) for v in md.modelVariables if v.name.startswith("w0[")]
    np.testing.assert_array_equal(starts, expected)
    wa = _binary_start_weights(a, tmp_path / "ua")
    wb = _binary_start_weights(b, tmp_path / "ub")
    np.testing.assert_array_equal(wa, wb)
    np.testing.assert_array_equal(wa, expected)


def test_a_given_or_random_seed_changes_the_weights_and_is_recorded(tmp_path, capsys, monkeypatch):
    path = tmp_path / "NNPIDAC.fmu"
    _build(capsys, path)
    default = _binary_start_weights(path, tmp_path / "u0")
    mtime = path.stat().st_mtime_ns
    # --if-stale rebuilds an FMU built with another seed ...
    err = _build(capsys, path, "--seed", "7", "--if-stale")
    assert "initial weights w0 from seed 7 (--seed)" in err
    assert path.stat().st_mtime_ns != mtime and recorded_seed(path) == 7
    seven = _binary_start_weights(path, tmp_path / "u7")
    np.testing.assert_array_equal(seven, _block_weights(7))
    assert not np.array_equal(seven, default)
    # ... and keeps one built with the same seed
    mtime = path.stat().st_mtime_ns
    err = _build(capsys, path, "--seed", "7", "--if-stale")
    assert path.stat().st_mtime_ns == mtime and "seed 7" in err
    # --seed random draws a seed, then records and prints it like any other
    monkeypatch.setattr(controller_fmus, "random_seed", lambda: 424242)
    err = _build(capsys, path, "--seed", "random")
    assert "initial weights w0 from seed 424242 (drawn by --seed random)" in err
    assert recorded_seed(path) == 424242
    np.testing.assert_array_equal(
        _binary_start_weights(path, tmp_path / "ur"), _block_weights(424242)
    )


def test_random_seeds_differ_and_are_in_range():
    seeds = {controller_fmus.random_seed() for _ in range(8)}
    assert len(seeds) > 1 and all(0 <= s < 2**32 for s in seeds)


@pytest.mark.parametrize("bad", ["-1", "seven", "1.5"])
def test_a_seed_that_is_not_an_int_or_random_is_a_usage_error(bad, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["build-fmu", "--controller", NAME, "--out", str(tmp_path / "X.fmu"), "--seed", bad])
    assert exc.value.code == 2
    assert f"expected an int >= 0 or 'random', got '{bad}'" in capsys.readouterr().err
    assert not (tmp_path / "X.fmu").exists()


def test_random_seed_with_if_stale_is_a_usage_error(capsys, tmp_path):
    argv = ["--out", str(tmp_path / "X.fmu"), "--seed", "random", "--if-stale"]
    assert main(["build-fmu", "--controller", NAME, *argv]) == 2
    assert "--seed random draws new weights on every build" in capsys.readouterr().err
    assert not (tmp_path / "X.fmu").exists()


def test_recipe_refuses_a_seed_that_is_not_an_int():
    for bad in (None, -3, 1.5, True):
        with pytest.raises(ValueError, match=r"seed must be an int >= 0.*random_seed\(\)"):
            controller_recipe(NAME, seed=bad)


def test_a_law_whose_initial_state_does_not_depend_on_the_seed_records_no_seed():
    for name in ("pid", "nnpid"):  # no weights; NNPID's warm start from the PID gains
        a, b = controller_recipe(name, seed=3).table, controller_recipe(name).table
        assert a.description == b.description and "seed" not in a.description
        assert [v.start for v in a.variables] == [v.start for v in b.variables]
    assert (
        "the same for every seed" in controller_recipe("nnpid").table.variable("w0[1]").description
    )
    learning = controller_recipe(NAME, seed=3).table
    assert learning.description.endswith("; initial weights w0 from seed 3")
    assert "from seed 3" in learning.variable("w0[1]").description


def test_recorded_seed_refuses_a_file_that_is_not_an_fmu(tmp_path):
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    with pytest.raises(ValueError, match="is not an FMU"):
        recorded_seed(junk)
