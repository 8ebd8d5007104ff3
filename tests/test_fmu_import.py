"""FMUBlock on FMI 2.0 and 3.0 FMUs, Co-Simulation and Model Exchange, with events and types.

The FMUs are built here (``tests/fmu_models``: C against fmpy's headers, gcc): ``Ball2``
(FMI 2.0 ME: a bouncing ball, a tick timer, a step event, Integer/Boolean/String variables),
``Tank3`` (FMI 3.0 ME + CS: an array state, array input and output, Int32/Int64/
Float32/Boolean/String variables, a time and a state event), ``Stair3`` (FMI 3.0 ME + CS: a
time-event counter) and ``Switch3`` (FMI 3.0 ME: a state that a time event stops), plus the
project's ``RobotArm4.fmu`` through its Model Exchange interface. Every result is checked against
fmpy's own ``simulate_fmu`` on the same FMU, and against closed forms where there are some.
"""

from __future__ import annotations

import math
import re
import shutil
import sys
import warnings

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from fmu_models import BALL2, STAIR3, SWITCH3, TANK3, build_fmu  # noqa: E402

from nnpid_cosim.blocks import Constant, Step  # noqa: E402
from nnpid_cosim.blocks.fmu import FMUBlock, FMUError  # noqa: E402
from nnpid_cosim.diagram import Diagram  # noqa: E402

H = 1e-3  # communication step of these tests (s)


def _needs_gcc() -> None:
    if not sys.platform.startswith("linux") or shutil.which("gcc") is None:
        pytest.skip("the test FMUs are built with gcc on Linux")


@pytest.fixture(scope="session")
def ball2(tmp_path_factory):
    _needs_gcc()
    return build_fmu(BALL2, tmp_path_factory.mktemp("ball2"))


@pytest.fixture(scope="session")
def tank3(tmp_path_factory):
    _needs_gcc()
    return build_fmu(TANK3, tmp_path_factory.mktemp("tank3"))


def quiet(*args, **kwargs) -> FMUBlock:
    """FMUBlock without the warning about the test models' String output."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return FMUBlock(*args, **kwargs)


@pytest.fixture(scope="session")
def stair3(tmp_path_factory):
    _needs_gcc()
    return build_fmu(STAIR3, tmp_path_factory.mktemp("stair3"))


def test_the_test_fmus_are_valid_for_fmpy(ball2, tank3, stair3):
    from fmpy.validation import validate_fmu

    for fmu in (ball2, tank3, stair3):
        assert validate_fmu(str(fmu)) == [], fmu.name


@pytest.mark.parametrize("interface", ["co-simulation", "model-exchange"])
def test_an_integer_output_alone_is_a_port_and_counts_time_events(stair3, interface):
    # a Stair-like FMU: no inputs, no continuous states, one Int32 output
    block = FMUBlock(stair3, interface=interface)
    assert {n: (p.width, p.kind) for n, p in block.output_ports.items()} == {
        "counter": (1, "integer")
    }
    d = Diagram(step=0.2)
    d.add("stair", block)
    r = d.run(10.0)
    ref = fmpy.simulate_fmu(
        str(stair3), fmi_type="CoSimulation" if interface == "co-simulation" else "ModelExchange",
        stop_time=10.0, output_interval=0.2, output=["counter"], record_events=False,
    )  # fmt: skip
    np.testing.assert_array_equal(r["stair.counter"], ref["counter"].astype(float))
    np.testing.assert_array_equal(r["stair.counter"], 1 + np.floor(r.time + 1e-9))
    if interface == "model-exchange":
        assert block.event_counts["time"] == 10


@pytest.mark.parametrize("interface", ["co-simulation", "model-exchange"])
def test_an_fmi3_fmu_starts_at_the_diagrams_t0(stair3, interface):
    # the counter goes up every 1 s after the start time given to fmi3EnterInitializationMode
    d = Diagram(step=0.2, t0=1.0)
    d.add("stair", FMUBlock(stair3, interface=interface))
    r = d.run(3.4)
    np.testing.assert_array_equal(r.time, 1.0 + 0.2 * np.arange(13))
    # started at 1.0: raised at 2.0 and 3.0 (from 0.0 it would be raised at 1.2 already)
    np.testing.assert_array_equal(r["stair.counter"], 1 + np.floor(r.time - 1.0 + 1e-9))


def test_a_time_event_inside_a_model_exchange_step_is_handled_at_its_time(tmp_path):
    _needs_gcc()
    from fmpy.validation import validate_fmu

    fmu = build_fmu(SWITCH3, tmp_path)
    assert validate_fmu(str(fmu)) == []
    block = FMUBlock(fmu)
    assert block.interface == "model-exchange"
    d = Diagram(step=0.1)  # the event at 0.25 s lies inside the step from 0.2 to 0.3 s
    d.add("switch", block)
    r = d.run(0.6)
    # x integrates 1 up to the event and 0 after it: x = min(t, 0.25), not min(t, 0.3)
    np.testing.assert_allclose(r["switch.x"], np.minimum(r.time, 0.25), rtol=0, atol=1e-12)
    assert block.event_counts["time"] == 1


# --------------------------------------------------------------------------- Tank3 (FMI 3.0)


def _tank_run(fmu, u, n_in, t_end=1.0, **kwargs):
    block = quiet(fmu, **kwargs)
    d = Diagram(step=H)
    d.add("u", Constant(u, unit="m"))
    d.add("n", Constant([n_in]))
    d.add("tank", block)
    d.connect("u.y", "tank.u")
    d.connect("n.y", "tank.n_in")
    return d.run(t_end), block


def _tank_reference(fmu, fmi_type, u, n_in, t_end=1.0, **kwargs):
    signal = np.array(
        [(0.0, tuple(u), n_in), (t_end, tuple(u), n_in)],
        dtype=[("time", float), ("u", float, (3,)), ("n_in", np.int32)],
    )
    return fmpy.simulate_fmu(
        str(fmu), fmi_type=fmi_type, stop_time=t_end, output_interval=H, input=signal,
        output=["x", "ticks", "flag", "n_out", "y32", "crossings"], record_events=False,
        **kwargs,
    )  # fmt: skip


def test_fmi3_ports_arrays_types_and_the_unmapped_string(tank3):
    with pytest.warns(UserWarning, match=r"Tank3.fmu: these variables have no port .*label "
                      r"\(String output\)"):  # fmt: skip
        block = FMUBlock(tank3)
    assert block.interface == "co-simulation"  # the default where the FMU has both
    ins = {n: (p.width, p.unit, p.kind) for n, p in block.input_ports.items()}
    outs = {n: (p.width, p.unit, p.kind) for n, p in block.output_ports.items()}
    assert ins == {"u": (3, "m", "real"), "n_in": (1, "1", "integer")}
    assert outs == {
        "x": (3, "m", "real"),
        "ticks": (1, "1", "integer"),
        "flag": (1, "1", "boolean"),
        "n_out": (1, "1", "integer"),
        "y32": (1, "m", "real"),
        "crossings": (1, "1", "integer"),
    }
    assert block.port_map["x"].type == "Float64" and block.port_map["n_out"].type == "Int64"
    assert block.unmapped == [("label", "String", "output")]
    assert "no port: label (String)" in repr(block)
    assert "FMI 3.0 co-simulation" in repr(block) and "n_in[1]:integer" in repr(block)
    assert block.direct_feedthrough is True  # n_out depends on n_in
    assert block.feedthrough_outputs == frozenset({"n_out"})  # and nothing else does


def test_fmi3_co_simulation_equals_simulate_fmu_and_the_closed_form(tank3):
    u, n_in = [1.0, 2.0, -1.0], 2
    r, _ = _tank_run(tank3, u, n_in)
    ref = _tank_reference(tank3, "CoSimulation", u, n_in)
    assert len(ref) == len(r.time)
    np.testing.assert_allclose(r["tank.x"], ref["x"], rtol=0, atol=1e-13)
    for name in ("ticks", "flag", "n_out", "y32", "crossings"):
        np.testing.assert_array_equal(r[f"tank.{name}"], ref[name].astype(float))
    exact = np.outer(1 - np.exp(-r.time / 0.1), u)
    np.testing.assert_allclose(r["tank.x"], exact, rtol=0, atol=1e-12)
    assert r["tank.n_out"][-1] == 6 and r["tank.ticks"][-1] == 4


@pytest.mark.parametrize("solver", ["cvode", "radau"])
def test_fmi3_model_exchange_events_agree_with_simulate_fmu(tank3, solver):
    u, n_in = [1.0, 2.0, -1.0], -7
    r, block = _tank_run(tank3, u, n_in, interface="model-exchange", solver=solver,
                         tolerance=1e-9)  # fmt: skip
    ref = _tank_reference(tank3, "ModelExchange", u, n_in, relative_tolerance=1e-9)
    assert len(ref) == len(r.time)
    exact = np.outer(1 - np.exp(-r.time / 0.1), u)
    np.testing.assert_allclose(r["tank.x"], exact, rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["tank.x"], ref["x"], rtol=0, atol=1e-6)
    for name in ("ticks", "flag", "n_out", "crossings"):
        np.testing.assert_array_equal(r[f"tank.{name}"], ref[name].astype(float))
    # four time events (0.25 .. 1 s), one state event: x[2] = 0.5 at t = tau ln(4/3)
    assert block.event_counts["time"] == 4 and block.event_counts["state"] == 1
    t_cross = 0.1 * math.log(4 / 3)
    first = np.flatnonzero(r["tank.crossings"] == 1)[0]
    assert r.time[first - 1] < t_cross <= r.time[first]
    assert r["tank.n_out"][-1] == -21


def test_a_clocked_fmu_is_refused_and_output_clocks_are_listed(tank3, tmp_path):
    xml = TANK3.model_description()
    clock = '    <Clock name="tick" valueReference="16" causality="{}" {}/>\n  </ModelVariables>'
    inputs = xml.replace(
        "  </ModelVariables>", clock.format("input", 'intervalVariability="triggered"')
    )
    with pytest.raises(FMUError, match=r"Tank3.fmu has input clocks \(tick\) that the importer "
                       "must activate; clocks are not supported"):  # fmt: skip
        FMUBlock(build_fmu(TANK3, tmp_path / "in", xml=inputs))
    outputs = xml.replace(
        "  </ModelVariables>", clock.format("output", 'intervalVariability="triggered"')
    )
    with pytest.warns(UserWarning, match=r"label \(String output\), tick \(Clock output\)"):
        block = FMUBlock(build_fmu(TANK3, tmp_path / "out", xml=outputs))
    assert ("tick", "Clock", "output") in block.unmapped and "tick (Clock)" in repr(block)
    se = '<ScheduledExecution modelIdentifier="Tank3"/>'
    scheduled = re.sub(r"<ModelExchange.*?/>\s*<CoSimulation.*?/>", se, xml, flags=re.S)
    with pytest.raises(FMUError, match=r"Tank3.fmu has neither a Co-Simulation nor a Model "
                       r"Exchange interface \(it has Scheduled Execution only, which is driven by "
                       r"clocks; clocks are not supported\)"):  # fmt: skip
        FMUBlock(build_fmu(TANK3, tmp_path / "se", xml=scheduled))


def test_fmi3_array_parameters_and_integer_inputs_are_checked(tank3):
    with pytest.raises(FMUError, match=r"'u' is an array of 3 elements, got \[1.0, 2.0\]"):
        quiet(tank3, parameters={"u": [1.0, 2.0]})
    with pytest.raises(FMUError, match=r"'x' cannot be set \(causality output.*Settable "
                       "parameters: k, period, tau, threshold"):  # fmt: skip
        quiet(tank3, parameters={"x": [1.0, 2.0, 3.0]})
    block = quiet(tank3, parameters={"u": [0.5, 0.25, 0.0], "tau": 0.2})
    block.initialize(0.0)
    try:
        assert block.outputs(0.0, {"u": np.zeros(3), "n_in": np.array([4.0])})["n_out"] == 12
        with pytest.raises(FMUError, match=r"input 'n_in' is an Int32 port and got \[2.5\]; it "
                           r"takes whole numbers in \[-2147483648, 2147483647\]"):  # fmt: skip
            block.step(0.0, H, {"u": np.zeros(3), "n_in": np.array([2.5])})
        with pytest.raises(FMUError, match=r"got \[2147483648.0\]"):
            block.step(0.0, H, {"u": np.zeros(3), "n_in": np.array([2.0**31])})
    finally:
        block.terminate()


# --------------------------------------------------------------------------- Ball2 (FMI 2.0)


def _ball_run(fmu, t_end=2.0, **kwargs):
    block = quiet(fmu, **kwargs)
    d = Diagram(step=H)
    d.add("n", Step(time=0.3, initial=0.0, final=1_000_000_007.0))
    d.add("b", Step(time=0.6, initial=0.0, final=1.0))
    d.add("ball", block)
    d.connect("n.y", "ball.n_in")
    d.connect("b.y", "ball.b_in")
    return d.run(t_end), block


def _bounce_times(t_end: float, h0=1.0, g=9.81, e=0.7) -> list[float]:
    """Closed form: fall time sqrt(2 h0 / g), then flights 2 v_k / g with v_k = e^k v_1."""
    t = math.sqrt(2 * h0 / g)
    v = g * t
    times = []
    while t <= t_end:
        times.append(t)
        v *= e
        t += 2 * v / g
    return times


@pytest.mark.parametrize(
    ("solver", "tolerance", "atol"),
    [("cvode", 1e-10, 1e-7), ("bdf", 1e-9, 5e-6), ("radau", 1e-9, 1e-6)],
)  # scipy's solvers restart at every communication step: less accurate for a tolerance
def test_fmi2_model_exchange_state_time_and_step_events(ball2, solver, tolerance, atol):
    r, block = _ball_run(ball2, solver=solver, tolerance=tolerance,
                         parameters={"step_time": 0.5005})  # fmt: skip
    assert block.interface == "model-exchange"  # the FMU has no Co-Simulation
    # state events: one bounce per closed-form bounce time, counted at the right step
    times = _bounce_times(2.0)
    assert block.event_counts["state"] == len(times) == 4
    for k, t_k in enumerate(times, start=1):
        first = np.flatnonzero(r["ball.bounces"] >= k)[0]
        assert r.time[first - 1] < t_k <= r.time[first] + 1e-9
    # the height between bounces against the closed-form parabola
    t1 = times[0]
    before = r.time < t1
    np.testing.assert_allclose(r["ball.h"][before], 1 - 9.81 * r.time[before] ** 2 / 2,
                               rtol=0, atol=atol)  # fmt: skip
    # time events every 0.25 s: ticks and the Boolean lit
    np.testing.assert_array_equal(r["ball.ticks"], np.floor(r.time / 0.25 + 1e-9))
    np.testing.assert_array_equal(r["ball.lit"], np.floor(r.time / 0.25 + 1e-9) % 2)
    # one step event, at the first communication point after step_time
    np.testing.assert_array_equal(r["ball.step_events"], (r.time > 0.5005) * 1.0)
    # Integer and Boolean inputs cross exactly; they are input events of the ME FMU
    expected = 2 * 1_000_000_007 * (r.time >= 0.3) + 1 * (r.time >= 0.6)
    np.testing.assert_array_equal(r["ball.n_out"], expected)
    assert block.event_counts["input"] == 3  # the first inputs, then two changes


def test_fmi2_model_exchange_agrees_with_simulate_fmu(ball2):
    r, _ = _ball_run(ball2, tolerance=1e-10)
    t_in = np.array([0.0, 0.3, 0.3, 0.6, 0.6, 2.0])
    signal = np.array(
        list(zip(t_in, [0, 0] + [1_000_000_007] * 4, [0, 0, 0, 0, 1, 1], strict=True)),
        dtype=[("time", float), ("n_in", np.int32), ("b_in", np.bool_)],
    )
    ref = fmpy.simulate_fmu(
        str(ball2), stop_time=2.0, output_interval=H, input=signal, relative_tolerance=1e-10,
        output=["h", "v", "bounces", "ticks", "lit", "step_events", "n_out"],
        record_events=False,
    )  # fmt: skip
    assert len(ref) == len(r.time)
    np.testing.assert_allclose(r["ball.h"], ref["h"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["ball.v"], ref["v"], rtol=0, atol=1e-5)
    for name in ("bounces", "ticks", "lit", "step_events", "n_out"):
        np.testing.assert_array_equal(r[f"ball.{name}"], ref[name].astype(float))


def test_boolean_inputs_take_zero_or_one(ball2):
    block = quiet(ball2)
    block.initialize(0.0)
    try:
        with pytest.raises(FMUError, match=r"input 'b_in' is a Boolean port and got \[2.0\]; it "
                           r"takes 0 \(false\) or 1 \(true\)"):  # fmt: skip
            block.step(0.0, H, {"n_in": np.array([0.0]), "b_in": np.array([2.0])})
    finally:
        block.terminate()


# --------------------------------------------------------------------------- RobotArm4.fmu ME


def _arm(fmu, parameters=None, **kwargs):
    u = np.array([1.0, 2.0, -1.0, 0.5])
    d = Diagram(step=H)
    d.add("u", Step(time=0.02, initial=0.0, final=u, unit="V"))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.add("arm", FMUBlock(fmu, parameters=parameters or {"payload": 2.0}, **kwargs))
    d.connect("u.y", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d.run(0.1)


def test_robot_arm_model_exchange_agrees_with_its_co_simulation(robot_arm_fmu):
    cs = _arm(robot_arm_fmu)
    cvode = _arm(robot_arm_fmu, interface="model-exchange", tolerance=1e-8)
    radau = _arm(robot_arm_fmu, interface="model-exchange", solver="radau", tolerance=1e-8)
    assert np.ptp(cs["arm.q"][:, 1]) > 1e-3  # it moved
    # two independent stiff solvers on the ME interface agree to their tolerance (1e-8)
    np.testing.assert_allclose(cvode["arm.q"], radau["arm.q"], rtol=0, atol=5e-8)
    np.testing.assert_allclose(cvode["arm.i"], radau["arm.i"], rtol=0, atol=1e-5)
    # and with the FMU's own Co-Simulation scheme (its error bound: about 1e-7 rad here)
    np.testing.assert_allclose(cvode["arm.q"], cs["arm.q"], rtol=0, atol=1e-7)
    np.testing.assert_allclose(cvode["arm.qd"], cs["arm.qd"], rtol=0, atol=1e-4)


def test_robot_arm_quasi_static_model_exchange_by_its_integer_parameter(robot_arm_fmu):
    full = _arm(robot_arm_fmu, interface="model-exchange", tolerance=1e-8)
    quasi = _arm(robot_arm_fmu, interface="model-exchange", tolerance=1e-8,
                 parameters={"payload": 2.0, "model": 2})  # fmt: skip
    # 8 states instead of 12; the joint angles differ by about eps |q''|, eps = L/R = 0.42 us
    err = np.abs(quasi["arm.q"] - full["arm.q"]).max()
    assert 0 < err < 1e-6


# --------------------------------------------------------------------------- RobotArm4, FMI 3.0


@pytest.fixture(scope="session")
def robot_arm_fmu3(tmp_path_factory):
    """The project's RobotArm4.fmu exported as FMI 3.0 (CS + ME)."""
    if not sys.platform.startswith("linux") or shutil.which("gcc") is None:
        pytest.skip("RobotArm4.fmu is built with gcc on Linux")
    from nnpid_cosim.fmus import build_fmu as build_robot_arm

    out = tmp_path_factory.mktemp("robot_arm_fmu3") / "RobotArm4.fmu"
    return build_robot_arm(out, fmi_version=3)


def test_robot_arm_fmi3_co_simulation_equals_fmi2_and_simulate_fmu(robot_arm_fmu, robot_arm_fmu3):
    block = FMUBlock(robot_arm_fmu3, parameters={"payload": 2.0})
    assert block.fmi_version == "3.0" and block.interface == "co-simulation"
    assert {k: p.width for k, p in block.input_ports.items()} == {"u": 4, "tau_d": 4}
    assert block.port_map["u"].variables == ("u",)  # one FMI 3.0 array, not u[1]..u[4]
    fmi3 = _arm(robot_arm_fmu3)
    fmi2 = _arm(robot_arm_fmu)
    for port in ("q", "qd", "i"):
        np.testing.assert_allclose(fmi3[f"arm.{port}"], fmi2[f"arm.{port}"], rtol=1e-12, atol=1e-12)
    u = [1.0, 2.0, -1.0, 0.5]
    signal = np.array(
        [(0.0, (0.0,) * 4), (0.02, (0.0,) * 4), (0.02, tuple(u)), (0.1, tuple(u))],
        dtype=[("time", float), ("u", float, (4,))],
    )
    ref = fmpy.simulate_fmu(
        str(robot_arm_fmu3), fmi_type="CoSimulation", stop_time=0.1, output_interval=H,
        input=signal, start_values={"payload": 2.0}, output=["q", "i"],
    )  # fmt: skip
    np.testing.assert_allclose(fmi3["arm.q"], ref["q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fmi3["arm.i"], ref["i"], rtol=0, atol=1e-9)


def test_robot_arm_fmi3_model_exchange_agrees_with_its_co_simulation(robot_arm_fmu3):
    cs = _arm(robot_arm_fmu3)
    full = _arm(robot_arm_fmu3, interface="model-exchange", tolerance=1e-8)
    assert np.ptp(cs["arm.q"][:, 1]) > 1e-3  # it moved
    np.testing.assert_allclose(full["arm.q"], cs["arm.q"], rtol=0, atol=1e-7)
    np.testing.assert_allclose(full["arm.qd"], cs["arm.qd"], rtol=0, atol=1e-4)
    with pytest.raises(FMUError, match=r"parameter 'model' = 3 .*is out of range; accepted: "
                       r"\[1, 2\]"):  # fmt: skip
        FMUBlock(robot_arm_fmu3, parameters={"model": 3})


def test_robot_arm_fmi3_quasi_static_model_exchange(robot_arm_fmu3):
    full = _arm(robot_arm_fmu3, interface="model-exchange", tolerance=1e-8)
    quasi = _arm(robot_arm_fmu3, interface="model-exchange", tolerance=1e-8,
                 parameters={"payload": 2.0, "model": 2})  # fmt: skip
    # the quasi-static model (8 states; model = 2, a fixed Integer parameter)
    # differs from the full one by about eps |q''| with eps = L/R = 0.42 us
    err = np.abs(quasi["arm.q"] - full["arm.q"]).max()
    assert 0 < err < 1e-5


# --------------------------------------------------------------------------- failures


def test_a_model_exchange_fmu_failing_inside_the_solver_reports_and_keeps_the_result(ball2):
    from nnpid_cosim.diagram import SimulationError

    for solver in ("cvode", "radau"):
        block = quiet(ball2, parameters={"fail_time": 0.3}, solver=solver)
        d = Diagram(step=H)
        d.add("n", Constant([0.0]))
        d.add("ball", block)
        d.connect("n.y", "ball.n_in", "ball.b_in")
        with pytest.raises(SimulationError) as info:
            d.run(1.0)
        err = info.value
        msg = str(err)
        # the step from 0.299 s fails where the solver reaches t = 0.3 s
        assert "block 'ball' (FMUBlock) failed in step() at t = 0.299 s" in msg
        assert "fmi2GetDerivatives failed with status 3 (error) at t = 0.3 s" in msg
        assert "deliberate failure of fmi2GetDerivatives at t = 0.3 s" in msg
        assert isinstance(err.__cause__, FMUError) and err.__cause__.status == 3
        assert err.result is not None and len(err.result.time) == 300  # 0 .. 0.299 s kept
        assert not block.instantiated


def test_array_dimensions_follow_a_structural_parameter(tank3, tmp_path):
    xml = TANK3.model_description().replace(
        '    <Float64 name="k"',
        '    <UInt64 name="n" valueReference="20" causality="structuralParameter" '
        'variability="fixed" start="3"/>\n    <Float64 name="k"',
    )
    xml = xml.replace(
        'name="u" valueReference="3" causality="input" variability="continuous" unit="m" '
        'start="0 0 0">\n      <Dimension start="3"/>',
        'name="u" valueReference="3" causality="input" variability="continuous" unit="m" '
        'start="0">\n      <Dimension valueReference="20"/>',
    )
    assert 'Dimension valueReference="20"' in xml
    fmu = build_fmu(TANK3, tmp_path, xml=xml)
    assert quiet(fmu).input_ports["u"].width == 3
    assert quiet(fmu, parameters={"n": 5}).input_ports["u"].width == 5


def test_a_diagram_file_chooses_the_interface_and_solver(ball2, tmp_path):
    from nnpid_cosim.files.diagram_file import DiagramFileError, loads_diagram

    text = f"""connections = ["n.y -> ball.n_in", "n.y -> ball.b_in"]
[run]
step = 1e-3
t_end = 0.6
[blocks.n]
type = "Constant"
value = 0.0
[blocks.ball]
type = "FMUBlock"
path = "{ball2}"
interface = "model-exchange"
solver = "radau"
tolerance = 1e-8
"""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = loads_diagram(text, source="d.toml").run()
        assert r["ball.bounces"][-1] == 1 and r["ball.ticks"][-1] == 2
        expected = r"d.toml:8: block 'ball' \(FMUBlock\): ValueError: FMUBlock: solver 'rk4'; "
        with pytest.raises(DiagramFileError, match=expected + "accepted: cvode, bdf, radau"):
            loads_diagram(text.replace('"radau"', '"rk4"'), source="d.toml")


def test_a_port_kind_outside_the_three_is_refused():
    from nnpid_cosim.blocks import Port

    assert Port(2, "1", kind="integer").kind == "integer" and Port().kind == "real"
    with pytest.raises(
        ValueError, match="Port kind must be one of real, integer, boolean, got 'text'"
    ):
        Port(1, kind="text")
