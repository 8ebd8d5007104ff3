"""Hostile numbers: NaN and Inf at block inputs, diverging controller weights, plant
parameters out of range, step sizes that do not fit. Each stops with the block, the port
and the time (keeping the samples before it), or is refused before the run."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from nnpid_cosim.blocks import (
    Block,
    Constant,
    Gain,
    LinearPlant,
    MeasurementNoise,
    Port,
    Saturation,
    SensorDropout,
    StuckActuator,
    Sum,
    UnitDelay,
)
from nnpid_cosim.blocks.arm import ArmPlantBlock
from nnpid_cosim.controllers import PID
from nnpid_cosim.diagram import (
    Diagram,
    DiagramError,
    DivergenceError,
    NonFiniteSignalError,
    SimulationError,
)
from nnpid_cosim.experiments.scenarios import (
    PayloadChangeFault,
    Scenario,
    build_diagram,
    run_scenario,
    with_overrides,
)
from nnpid_cosim.experiments.sweep import make_config, run_campaign

H = 1e-3
T_BAD = 0.007  # the bad value appears at sample k = 7


class Bad(Block):
    """A source: ``good`` until ``T_BAD``, then ``bad`` (NaN or Inf) in element ``index``."""

    def __init__(self, bad: float, width: int = 1, unit: str = "1", index: int = 0) -> None:
        self.bad, self.index = bad, index
        self.output_ports = {"y": Port(width, unit)}
        self.width = width

    def outputs(self, t, inputs):
        y = np.zeros(self.width)
        if t >= T_BAD - 1e-12:
            y[self.index] = self.bad
        return {"y": y}


def _sink(d: Diagram, block_name: str, block: Block, port: str, width: int, unit: str) -> None:
    """Feed ``block.port`` from Bad and every other input from zeros."""
    d.add(block_name, block)
    for p, spec in block.input_ports.items():
        if p == port:
            continue
        d.add(f"zero_{p}", Constant(np.zeros(spec.width), unit=spec.unit))
        d.connect(f"zero_{p}.y", f"{block_name}.{p}")
    d.connect("bad.y", f"{block_name}.{port}")


SINKS = [
    ("gain", lambda: Gain(2.0), "u", 1, "1"),
    ("sum", lambda: Sum("+-"), "u2", 1, "1"),
    ("sat", lambda: Saturation(-1.0, 1.0), "u", 1, "1"),
    ("delay", lambda: UnitDelay(), "u", 1, "1"),
    ("lin", lambda: LinearPlant.from_data(num=[1.0], den=[0.1, 1.0]), "u", 1, "1"),
    ("noise", lambda: MeasurementNoise(0.1, 3), "u", 1, "1"),
    ("dropout", lambda: SensorDropout(0.0, 1.0, width=4, unit="rad"), "u", 4, "rad"),
    ("stuck", lambda: StuckActuator(0.5, 1.0, width=4), "u", 4, "V"),
    ("arm", lambda: ArmPlantBlock(), "u", 4, "V"),
    ("arm", lambda: ArmPlantBlock(), "tau_d", 4, "N m"),
    ("pid", lambda: PID(), "y", 4, "rad"),
    ("pid", lambda: PID(), "r", 4, "rad"),
]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # a feedthrough block computes first
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize(("name", "make", "port", "width", "unit"), SINKS,
                         ids=[f"{s[0]}.{s[2]}" for s in SINKS])  # fmt: skip
def test_a_non_finite_value_at_any_block_input_stops_with_block_port_and_time(
    name, make, port, width, unit, bad
):
    d = Diagram(step=H)
    d.add("bad", Bad(bad, width, unit, index=width - 1))
    block = make()
    _sink(d, name, block, port, width, unit)
    with pytest.raises(NonFiniteSignalError) as info:
        d.run(0.02)
    err = info.value
    shown = ", ".join(["0.0"] * (width - 1) + [repr(bad)])
    assert str(err).startswith(
        f"non-finite value [{shown}] at input '{name}.{port}' ({type(block).__name__}) at "
        "t = 0.007 s, coming from 'bad.y'"
    )
    assert (err.block, err.port, err.source) == (name, port, "bad.y")
    assert err.time == pytest.approx(T_BAD)
    assert len(err.result.time) == 8 and not err.result.complete  # t = 0 .. 0.007 s kept
    record = err.to_dict()
    assert record["error"] == "NonFiniteSignalError" and record["samples"] == 8
    assert record["value"][-1] == repr(bad)
    json.dumps(record)  # plain data
    if isinstance(block, ArmPlantBlock):
        assert np.all(np.isfinite(block.state))  # the plant never stepped with it


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_state_that_overflows_is_reported_where_its_output_arrives():
    d = Diagram(step=0.1)
    d.add("z", Constant(0.0))
    d.add("unstable", LinearPlant.from_data(A=[[1e200]], B=[[0.0]], C=[[1.0]], dt=0.1, x0=[1.0]))
    d.add("g", Gain(1.0))
    d.connect("z.y", "unstable.u")
    d.connect("unstable.y", "g.u")
    with pytest.raises(NonFiniteSignalError, match=r"non-finite value \[inf\] at input 'g.u' "
                       r"\(Gain\) at t = 0.2 s, coming from 'unstable.y'"):  # fmt: skip
        d.run(1.0)


# --------------------------------------------------------------------------- divergence


#: settings no learning rule survives (passed as controller_options)
ABSURD = {
    "nnpid": {"eta_out": 1e12, "eta_hidden": 1e12},
    "ckf-nnpid": {"p0": 1e300},
    "nnpid-ac": {"p0": 1e300},
    "nnpid-ac-stroud": {"p0": 1e300},
}


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("controller", sorted(ABSURD))
def test_diverging_weights_stop_the_run_with_the_time(controller):
    run = run_scenario("no-load", controller, t_end=0.5, controller_options=ABSURD[controller])
    assert run.diverged and not run.failed
    assert f"block 'controller' ({type(run.controller_block).__name__}) diverged at t = " in (
        run.error
    )
    assert "its weights diverged: weight " in run.error and "(limit |w| <= 1e+06)" in run.error
    record = run.error_record
    assert record["error"] == "DivergenceError" and record["block"] == "controller"
    assert 0 < record["time_s"] < 0.5 and "weights diverged" in record["check"]
    assert len(run.time) == record["samples"] >= 1  # the trace up to the divergence is kept
    assert np.all(np.isfinite(run.q))


def test_sane_learners_are_not_flagged():
    for controller in ABSURD:
        run = run_scenario("no-load", controller, t_end=0.3)
        assert not run.diverged and not run.failed, run.error
        assert np.max(np.abs(run.controller_block.weights)) < 1e3


def test_a_nan_command_marks_the_run_diverged():
    class NaNController(PID):
        def outputs(self, t, inputs):
            out = super().outputs(t, inputs)
            return {"u": out["u"] * (np.nan if t >= 0.1 else 1.0)}

    run = run_scenario("no-load", NaNController(), t_end=0.3)
    assert run.diverged and not run.failed
    assert (
        "at input 'plant.u' (ArmPlantBlock) at t = 0.1 s, coming from 'controller.u'" in run.error
    )
    assert len(run.time) == 101


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_diverged_run_is_marked_in_metrics_csv_and_the_campaign_goes_on(tmp_path):
    specs = [
        make_config("no-load", "nnpid", 100, t_end=0.3, controller_options=ABSURD["nnpid"]),
        make_config("no-load", "pid", 100, t_end=0.3),
    ]  # fmt: skip
    result = run_campaign(specs, tmp_path, jobs=1, progress=False)
    assert result.failures == [] and not result.interrupted
    (diverged,) = result.diverged
    assert diverged.config.controller == "nnpid" and "diverged at t = " in diverged.error
    rows = _rows(tmp_path / "metrics.csv")
    assert [(r["controller"], r["diverged"]) for r in rows] == [("nnpid", "True")] * 4 + [
        ("pid", "False")
    ] * 4
    assert all(r["iae_deg_s"] == "nan" for r in rows[:4])
    assert all(math.isfinite(float(r["iae_deg_s"])) for r in rows[4:])
    assert (tmp_path / "traces" / "no-load_nnpid_seed100.csv").exists()
    assert not (tmp_path / "failures.json").exists()


# --------------------------------------------------------------------------- plant ranges


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"payload": -1.0}, r"ArmParameters.payload = -1.0 kg is out of range; accepted: \[0, "),
        ({"payload": 60.0}, r"ArmParameters.payload = 60.0 kg is out of range; accepted: \[0, "),
        ({"parameters": {"gear_ratio": -100.0}},
         r"ArmParameters.gear_ratio = -100.0 1 is out of range; accepted: \(0, inf\)"),
        ({"parameters": {"upper_arm_length": math.nan}},
         r"ArmParameters.upper_arm_length = nan m is out of range; accepted: \(0, inf\)"),
        ({"parameters": {"stall_torque": 1e-9}}, "the motor figures are inconsistent"),
        ({"parameters": {"mass": 1.0}}, r"unknown plant parameters \['mass'\]; accepted: "),
        ({"q0": [0.0, math.inf, 0.0, 0.0]}, "q0 must be 4 finite angles"),
    ],
)  # fmt: skip
def test_plant_parameters_out_of_range_are_refused_naming_the_field(kwargs, expected):
    with pytest.raises(ValueError, match=expected):
        ArmPlantBlock(**kwargs)


def test_scenario_settings_out_of_range_are_refused():
    with pytest.raises(
        ValueError,
        match=r"^scenario 'x': payload = -2.0 kg is out of range; accepted: \[0, 50\] kg$",
    ):
        Scenario("x", "bad", payload=-2.0)
    with pytest.raises(
        ValueError, match=r"payload = nan kg is out of range; accepted: \[0, 50\] kg$"
    ):
        with_overrides("no-load", payload=math.nan)
    with pytest.raises(ValueError, match="noise_sigma_deg must be >= 0 deg"):
        with_overrides("no-load", noise_sigma_deg=-1.0)
    with pytest.raises(ValueError, match=r"payload = 60.0 kg is out of range; accepted: \[0, 50\]"):
        run_scenario(with_overrides("no-load", payload=60.0), "pid", t_end=0.01)
    with pytest.raises(ValueError, match=r"PayloadChange payload = 51.0 kg is out of range"):
        PayloadChangeFault(time=1.0, payload=51.0)


def _arm(d: Diagram, plant: ArmPlantBlock) -> None:
    d.add("u", Constant(np.zeros(4), unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", plant)
    d.connect("u.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")


def test_a_payload_input_out_of_range_fails_the_run_with_value_and_time():
    class Load(Block):  # a finite but absurd payload from T_BAD on
        output_ports = {"y": Port(1, "kg")}

        def outputs(self, t, inputs):
            return {"y": np.array([75.0 if t >= T_BAD - 1e-12 else 1.0])}

    d = Diagram(step=H)
    _arm(d, ArmPlantBlock(payload_input=True))
    d.add("load", Load())
    d.connect("load.y", "arm.payload")
    with pytest.raises(SimulationError) as info:
        d.run(0.02)
    err = info.value
    assert not isinstance(err, (NonFiniteSignalError, DivergenceError))
    assert "block 'arm' (ArmPlantBlock) failed in step() at t = 0.007 s" in str(err)
    assert "input payload = 75.0 kg at t = 0.007 s is out of range; accepted: [0, 50] kg" in str(
        err
    )
    assert len(err.result.time) == 8


# --------------------------------------------------------------------------- step sizes


@pytest.mark.parametrize("step", [0.0, -1e-3, math.nan, math.inf, "1e-3"])
def test_a_bad_step_is_refused(step):
    with pytest.raises(ValueError, match=r"step must be a finite number > 0 \(s\), got "):
        Diagram(step=step)


def test_end_times_that_are_not_whole_steps_name_the_nearest_ones():
    d = build_diagram("no-load", "pid")
    with pytest.raises(DiagramError, match=r"t_end = 0.0105 s is not t0 \+ a whole number of "
                       r"steps of 0.001 s \(nearest: 0.01 s or 0.011 s\)"):  # fmt: skip
        d.run(0.0105)
    with pytest.raises(DiagramError, match="must be at least one step"):
        d.run(0.0)
    with pytest.raises(DiagramError, match="t_end must be a finite number"):
        d.run(math.nan)


def test_steps_that_do_not_divide_the_sample_periods_are_refused():
    with pytest.raises(DiagramError) as info:
        run_scenario("no-load", "nnpid-ac", step=3e-4, t_end=0.003)
    assert "block 'controller' (NNPIDAC): sample_period 0.001 s is not an integer multiple of " in (
        str(info.value)
    )
    assert "the step 0.0003 s (nearest: 0.0009 s or 0.0012 s)" in str(info.value)
    # a plant built for one step and run at another
    d = Diagram(step=1e-3)
    _arm(d, ArmPlantBlock(h=5e-4))
    with pytest.raises(SimulationError, match=r"ArmPlantBlock was built for h = 0.0005 s but is "
                       r"stepped with h = 0.001 s"):  # fmt: skip
        d.run(0.01)


def test_a_campaign_records_a_run_with_bad_settings_and_goes_on(tmp_path):
    specs = [
        make_config("no-load", "pid", 100, t_end=0.0105),
        make_config("no-load", "pid", 101, t_end=0.01),
    ]
    result = run_campaign(specs, tmp_path, jobs=1, progress=False)
    (failure,) = result.failures
    assert "DiagramError: t_end = 0.0105 s is not t0 + a whole number of steps" in failure.error
    (record,) = json.loads((tmp_path / "failures.json").read_text())
    assert record["seed"] == 100 and "t_end = 0.0105 s" in record["error"]
    assert [r["seed"] for r in _rows(tmp_path / "metrics.csv")] == ["101"] * 4
