"""``Diagram.run_batch`` against ``Diagram.apply`` + ``Diagram.run``, and the modular compile.

A batch runs variants of one diagram structure through one call of the compiled loop; each
result must be the one ``Diagram.run`` gives for the same variant, to the last bit (the same
C arithmetic on the same inputs), in the order of the variants, with failures in their
place. Short horizons keep this fast; the timings are in benchmarks/bench_modes.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant
from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.blocks.controller import Controller
from nnpid_cosim.diagram import Diagram, DiagramError, DivergenceError, SimulationError, accelerate
from nnpid_cosim.experiments.scenarios import weight_check
from nnpid_cosim.plants import Q_REF, compiled

H = 1e-3
T_END = 0.3


def _loop(name: str = "nnpid-ac") -> Diagram:
    d = Diagram(step=H)
    d.add("ref", Constant(Q_REF, unit="rad"))
    d.add("ctl", Controller(name, seed=100))
    d.add("arm", ArmPlantBlock())
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.connect("ref.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d


def _identical(a, b) -> None:
    assert a.signals == b.signals and a.units == b.units
    np.testing.assert_array_equal(a.time, b.time)
    for s in a.signals:
        np.testing.assert_array_equal(a[s], b[s], err_msg=s)


def _one_by_one(d: Diagram, variants, mode: str, **kw):
    out = []
    for v in variants:
        undo = d.apply(v)
        try:
            out.append(d.run(T_END, mode=mode, **kw))
        except SimulationError as exc:
            out.append(exc)
        finally:
            d.apply(undo)
    return out


VARIANTS = [
    {"ctl.seed": 105, "arm.payload": 1.5},
    {},
    {"ctl.seed": 7, "ctl.kappa": 12.0},
    {"ref.value": [0.1, -0.2, 0.3, 0.0], "arm.payload": 0.0},
    {"ctl.seed": 105, "arm.payload": 1.5},  # a repeat gives the same again
]


@pytest.mark.parametrize("mode", ["accelerated", "normal"])
def test_each_result_of_a_batch_is_the_run_of_its_variant_bit_for_bit(mode):
    d = _loop()
    record = ["arm.q", "ctl.u", "ctl.kp"]
    batch = d.run_batch(T_END, VARIANTS, record=record, mode=mode)
    single = _one_by_one(d, VARIANTS, "normal", record=record)
    assert len(batch) == len(VARIANTS)
    for a, b in zip(batch, single, strict=True):
        _identical(a, b)
    # the variants did change the runs, and a repeated variant gives the same run
    q = [r["arm.q"][-1] for r in batch]
    assert not np.array_equal(q[0], q[1]) and not np.array_equal(q[1], q[2])
    assert not np.array_equal(q[1], q[3])
    np.testing.assert_array_equal(q[0], q[4])


def test_a_batch_leaves_the_settings_as_they_were_and_runs_in_two_threads_the_same():
    d = _loop()
    payload = d.blocks["arm"].payload
    before = d.run(T_END, mode="accelerated")
    two = d.run_batch(T_END, VARIANTS[:4], jobs=2)
    one = d.run_batch(T_END, VARIANTS[:4], jobs=1)
    for a, b in zip(one, two, strict=True):
        _identical(a, b)
    assert d.blocks["ctl"].seed == 100 and d.blocks["arm"].payload == payload
    _identical(d.run(T_END, mode="accelerated"), before)


def test_a_failing_variant_gives_its_error_in_its_place_with_the_partial_result():
    d = _loop()
    d.watch("ctl", weight_check(4.0))  # seed 100's weights pass 4 in 0.3 s, not at kappa 500
    variants = [{"ctl.kappa": 5000.0}, {}, {"ctl.kappa": 500.0}]
    batch = d.run_batch(T_END, variants)
    single = _one_by_one(d, variants, "normal")
    assert isinstance(single[1], DivergenceError)
    assert isinstance(batch[1], DivergenceError)
    assert str(batch[1]) == str(single[1])
    _identical(batch[1].result, single[1].result)
    assert not batch[1].result.complete and batch[1].result.time[-1] < T_END
    _identical(batch[0], single[0])
    _identical(batch[2], single[2])


@pytest.mark.parametrize(
    ("variants", "words"),
    [
        ([{"nope.seed": 1}], ["no block 'nope'", "blocks: ref, ctl, arm, tau"]),
        ([{"seed": 1}], ["expected 'block.setting'"]),
        ([{"arm.colour": 1}], ["has no setting 'colour'", "accepted:", "payload"]),
        ([{"tau.value": 1.0}, {"ctl.rule": "x"}], ["variant 1", "'rule'", "seed, u_max"]),
        ([{"ctl.ts": 0.01}], ["no setting 'ts'", "accepted: seed, u_max"]),  # its structure
        ({"ctl.seed": 1}, ["expected a list of dicts"]),
        ([3], ["variant 0: expected a dict"]),
    ],
)
def test_a_bad_variant_key_is_refused_naming_it_and_what_is_accepted(variants, words):
    d = _loop("pid")
    with pytest.raises(DiagramError) as info:
        d.run_batch(T_END, variants)
    for w in words:
        assert w in str(info.value)


@pytest.mark.parametrize(
    ("variant", "words"),
    [
        ({"ctl.seed": 1.5}, ["'ctl.seed'", "seed must be an int >= 0", "1.5"]),
        ({"arm.payload": float("nan")}, ["'arm.payload'", "finite number"]),
        ({"arm.payload": 99.0}, ["variant 'arm.payload': ", "out of range", "[0, 50] kg"]),
        ({"ref.value": [1.0, 2.0]}, ["'ref.value'", "4 finite value(s)"]),
    ],
)
def test_a_bad_variant_value_is_refused_and_nothing_is_left_changed(variant, words):
    d = _loop()
    payload = d.blocks["arm"].payload
    with pytest.raises(DiagramError) as info:
        d.apply({"ctl.seed": 9, **variant})
    for w in words:
        assert w in str(info.value)
    assert d.blocks["ctl"].seed == 100 and d.blocks["arm"].payload == payload
    np.testing.assert_array_equal(d.blocks["ref"].value, Q_REF)


def test_the_fused_loop_links_the_blocks_libraries_and_is_not_recompiled(monkeypatch):
    d = _loop()
    seen = []
    real = compiled.compile_source

    def spy(source, name, *args, **kwargs):
        seen.append((source, [str(p) for p in kwargs.get("libraries", ())]))
        return real(source, name, *args, **kwargs)

    monkeypatch.setattr(compiled, "compile_source", spy)
    accelerate._LOOPS.clear()  # as a new process: only the library on disk is left
    d.run(T_END, mode="accelerated")
    source, libraries = seen[-1]
    names = [lib.rsplit("/", 1)[-1] for lib in libraries]
    assert any(n.startswith("arm_radau_substep_") for n in names)
    assert any(n.startswith("nnpid_ac_") for n in names)
    # the arm's step and the law are declared and called, not compiled again here
    assert "arm_radau_substep(arg, res, iw, w, mem)" in source
    assert len(source) < 30_000

    def no_gcc(*args, **kwargs):
        raise AssertionError("gcc ran for a structure whose library is cached")

    monkeypatch.setattr(compiled.CompiledFunction, "_compile", staticmethod(no_gcc))
    accelerate._LOOPS.clear()
    again = d.run_batch(T_END, [{"ctl.seed": 1}, {"ctl.seed": 2}])
    assert all(r.complete for r in again)


def test_compile_is_checked():
    with pytest.raises(ValueError, match="compile must be one of 'modular', 'inline'"):
        _loop("pid").run(T_END, mode="accelerated", compile="fast")


@pytest.mark.parametrize(("scenario", "controller"), [("sensor-noise", "nnpid-ac"),
                                                      ("payload-change", "pid")])  # fmt: skip
def test_a_scenario_batch_over_seeds_is_run_scenario_of_each_seed(scenario, controller):
    from nnpid_cosim.experiments.scenario_batch import run_scenario_batch
    from nnpid_cosim.experiments.scenarios import run_scenario

    seeds = [101, 100, 7]
    batch = run_scenario_batch(scenario, controller, seeds, t_end=T_END, jobs=2)
    assert [r.seed for r in batch] == seeds
    for run in batch:
        one = run_scenario(scenario, controller, seed=run.seed, t_end=T_END, mode="normal")
        for name in ("time", "r", "q", "y", "u", "tau_d"):
            np.testing.assert_array_equal(getattr(run, name), getattr(one, name), err_msg=name)
        assert (run.diverged, run.failed, run.error) == (one.diverged, one.failed, one.error)
    # the seeds did matter (the noise, and a learner's initial weights)
    assert not np.array_equal(batch[0].y, batch[1].y) or controller == "pid"


def test_the_inline_build_gives_the_modular_build_and_the_normal_run_bit_for_bit():
    import control

    from nnpid_cosim.blocks import LinearPlant
    from nnpid_cosim.controllers import PID

    # four decoupled first-order joints (exact products: diagonal matrices), a PID on each
    plant = control.ss(-2.0 * np.eye(4), np.eye(4), np.eye(4), np.zeros((4, 4)))
    d = Diagram(step=H)
    d.add("ref", Constant(Q_REF, unit="rad"))
    d.add("ctl", PID())
    d.add("joints", LinearPlant(plant, input_unit="V", output_unit="rad"))
    d.connect("ref.y", "ctl.r")
    d.connect("joints.y", "ctl.y")
    d.connect("ctl.u", "joints.u")
    normal = d.run(T_END, mode="normal")
    modular = d.run(T_END, mode="accelerated")
    inline = d.run(T_END, mode="accelerated", compile="inline")
    _identical(modular, normal)
    _identical(inline, normal)
    assert np.ptp(normal["joints.y"]) > 0
