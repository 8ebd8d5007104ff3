"""FMUBlock on a small FMI 2.0 Co-Simulation FMU the test builds itself.

The test FMU ``Lag2`` (C, compiled with gcc against fmpy's FMI headers) is two first-order
lags ``tau x' = k u - x`` stepped exactly over each ``fmi2DoStep`` (zero-order hold of u):
``x <- a x + (1 - a) k u`` with ``a = exp(-h / tau)``; outputs ``y[1..2] = x`` (no direct
feedthrough) and ``n_steps``, the number of ``fmi2DoStep`` calls, also as the Integer output
``count = n_steps + offset`` (``offset`` an Integer parameter) and the Boolean output
``odd``. ``fail_time`` makes ``fmi2DoStep`` fail (with a logged message) from that time on;
``tau <= 0`` makes ``fmi2ExitInitializationMode`` fail. The binary also exports
``lag2_live_instances()`` so the tests can see that every instance is freed.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from nnpid_cosim.blocks import Constant, Gain, Step, Sum  # noqa: E402
from nnpid_cosim.blocks.fmu import FMUBlock, FMUError, _has_feedthrough  # noqa: E402
from nnpid_cosim.diagram import Diagram, SimulationError  # noqa: E402

GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"

C_SOURCE = r"""
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    double u[2], x[2], k, tau, fail_time, n_steps;
    int failed, offset;
} Comp;

static int live = 0;

__attribute__((visibility("default"))) int lag2_live_instances(void) { return live; }

static void log_error(Comp *c, const char *fmt, double a, double b) {
    if (c->cb.logger) c->cb.logger(c->cb.componentEnvironment, c->name, fmi2Error, "logError", fmt, a, b);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (type != fmi2CoSimulation || strcmp(guid, "GUID") != 0) return NULL;
    Comp *c = (Comp*)calloc(1, sizeof(Comp));
    if (!c) return NULL;
    c->cb = *cb;
    strncpy(c->name, name, sizeof(c->name) - 1);
    c->k = 1.0; c->tau = 0.1; c->fail_time = 1e300;
    live++;
    return c;
}
void fmi2FreeInstance(fmi2Component c) { if (c) { free(c); live--; } }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) { return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component cc) {
    Comp *c = (Comp*)cc;
    if (!(c->tau > 0)) { log_error(c, "tau = %g s must be > 0 (%g)", c->tau, 0.0); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component cc) { Comp *c = (Comp*)cc; c->x[0] = c->x[1] = 0; c->n_steps = 0; return fmi2OK; }

static double *ref(Comp *c, fmi2ValueReference vr) {
    switch (vr) {
    case 0: return &c->u[0]; case 1: return &c->u[1];
    case 2: return &c->x[0]; case 3: return &c->x[1];
    case 4: return &c->k; case 5: return &c->tau; case 6: return &c->fail_time;
    case 7: return &c->n_steps;
    default: return NULL;
    }
}
fmi2Status fmi2GetReal(fmi2Component cc, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Comp *c = (Comp*)cc;
    for (size_t i = 0; i < n; i++) { double *p = ref(c, vr[i]); if (!p) return fmi2Error; v[i] = *p; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component cc, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Comp *c = (Comp*)cc;
    for (size_t i = 0; i < n; i++) { double *p = ref(c, vr[i]); if (!p || vr[i] == 2 || vr[i] == 3 || vr[i] == 7) return fmi2Error; *p = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component cc, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Comp *c = (Comp*)cc;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 0: v[i] = c->offset; break;  case 1: v[i] = (int)c->n_steps + c->offset; break;
        default: return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component cc, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    Comp *c = (Comp*)cc;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; v[i] = ((int)c->n_steps) % 2; }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component cc, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Comp *c = (Comp*)cc;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 0) return fmi2Error; c->offset = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na,
    const fmi2ValueReference b[], size_t nb, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2DoStep(fmi2Component cc, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    Comp *c = (Comp*)cc;
    if (t >= c->fail_time) { log_error(c, "deliberate failure at t = %g s (fail_time = %g s)", t, c->fail_time); return fmi2Error; }
    double a = exp(-h / c->tau);
    for (int i = 0; i < 2; i++) c->x[i] = a * c->x[i] + (1.0 - a) * c->k * c->u[i];
    c->n_steps += 1.0;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* v) { return fmi2Error; }
""".replace('"GUID"', f'"{GUID}"')  # noqa: E501 - C source, one function per line


def model_description(y_dependencies: str = "") -> str:
    """The XML; ``y_dependencies`` is the ``dependencies`` attribute of the y outputs."""
    dep = "" if y_dependencies is None else f' dependencies="{y_dependencies}"'
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Lag2" guid="{GUID}"
    variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Lag2" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="V"/><Unit name="rad"/><Unit name="s"/><Unit name="rad/V"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="u[1]" valueReference="0" causality="input" variability="continuous">
      <Real start="0" unit="V"/></ScalarVariable>
    <ScalarVariable name="u[2]" valueReference="1" causality="input" variability="continuous">
      <Real start="0" unit="V"/></ScalarVariable>
    <ScalarVariable name="y[1]" valueReference="2" causality="output" variability="continuous"
        initial="exact"><Real start="0" unit="rad"/></ScalarVariable>
    <ScalarVariable name="y[2]" valueReference="3" causality="output" variability="continuous"
        initial="exact"><Real start="0" unit="rad"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="4" causality="parameter" variability="fixed"
        initial="exact"><Real start="1" unit="rad/V"/></ScalarVariable>
    <ScalarVariable name="tau" valueReference="5" causality="parameter" variability="fixed"
        initial="exact"><Real start="0.1" unit="s"/></ScalarVariable>
    <ScalarVariable name="fail_time" valueReference="6" causality="parameter"
        variability="fixed" initial="exact"><Real start="1e300" unit="s"/></ScalarVariable>
    <ScalarVariable name="n_steps" valueReference="7" causality="output" variability="discrete"
        initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="offset" valueReference="0" causality="parameter" variability="fixed"
        initial="exact"><Integer start="0" min="-1000000000"/></ScalarVariable>
    <ScalarVariable name="count" valueReference="1" causality="output" variability="discrete"
        initial="exact"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="odd" valueReference="0" causality="output" variability="discrete"
        initial="exact"><Boolean start="false"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"{dep}/>
      <Unknown index="4"{dep}/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def _fmpy_include() -> Path:
    return Path(fmpy.__file__).parent / "c-code"


@pytest.fixture(scope="session")
def lag2_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build Lag2.fmu (gcc against fmpy's FMI 2.0 headers) and validate it with fmpy."""
    if not sys.platform.startswith("linux") or fmpy.platform != "linux64":
        pytest.skip("the test FMU is built for linux64 only")
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is needed to build the test FMU")
    root = tmp_path_factory.mktemp("lag2")
    src = root / "sources" / "lag2.c"
    src.parent.mkdir()
    src.write_text(C_SOURCE)
    binary = root / "binaries" / "linux64" / "Lag2.so"
    binary.parent.mkdir(parents=True)
    subprocess.run(
        [gcc, "-O2", "-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter", "-Werror",
         "-fPIC", "-shared", "-fvisibility=hidden",
         f"-I{_fmpy_include()}", str(src), "-o", str(binary), "-lm"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    (root / "modelDescription.xml").write_text(model_description())
    fmu = root / "Lag2.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        for f in (root / "modelDescription.xml", binary, src):
            z.write(f, f.relative_to(root).as_posix())
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    assert problems == [], problems
    return fmu


def live_instances(block: FMUBlock) -> int:
    """Instances alive in the block's copy of the binary (loaded again by ctypes)."""
    lib = ctypes.CDLL(str(block.unzip_directory / "binaries" / "linux64" / "Lag2.so"))
    return lib.lag2_live_instances()


def lag_closed_form(u: np.ndarray, h: float, k: float, tau: float) -> np.ndarray:
    """y_(j+1) = a y_j + (1 - a) k u_j, y_0 = 0 (independent of the FMU)."""
    a = math.exp(-h / tau)
    y = np.zeros_like(u)
    for j in range(len(u) - 1):
        y[j + 1] = a * y[j] + (1 - a) * k * u[j]
    return y


def test_ports_units_and_feedthrough_come_from_the_model_description(lag2_fmu):
    block = FMUBlock(lag2_fmu)
    assert {n: (p.width, p.unit) for n, p in block.input_ports.items()} == {"u": (2, "V")}
    assert {n: (p.width, p.unit) for n, p in block.output_ports.items()} == {
        "y": (2, "rad"),
        "n_steps": (1, "1"),
        "count": (1, "1"),
        "odd": (1, "1"),
    }
    assert block.output_ports["count"].kind == "integer"
    assert block.output_ports["odd"].kind == "boolean"
    assert block.port_map["u"].variables == ("u[1]", "u[2]")
    assert block.port_map["y"].value_references == (2, 3)
    assert block.direct_feedthrough is False


@pytest.mark.parametrize(
    ("deps", "expected"), [("", False), ("5", False), ("1", True), (None, True)]
)
def test_feedthrough_follows_the_output_dependencies(tmp_path, deps, expected):
    xml = tmp_path / "modelDescription.xml"
    xml.write_text(model_description(deps))
    md = fmpy.read_model_description(str(xml), validate=False)
    assert _has_feedthrough(md, {"y[1]", "y[2]"}) is expected


def test_co_simulation_feedthrough_follows_the_xml_unless_overridden(tmp_path, lag2_fmu):
    with zipfile.ZipFile(lag2_fmu) as z:
        z.extractall(tmp_path)
    (tmp_path / "modelDescription.xml").write_text(model_description(None))
    block = FMUBlock(tmp_path)  # no dependencies attribute: depends on everything
    assert block.direct_feedthrough is True and block.feedthrough_outputs == {"y"}
    assert FMUBlock(tmp_path, direct_feedthrough=False).direct_feedthrough is False
    (tmp_path / "modelDescription.xml").write_text(model_description(""))
    assert FMUBlock(tmp_path).direct_feedthrough is False  # depends on nothing


def test_fmu_in_a_diagram_agrees_with_fmpy_simulate_fmu(lag2_fmu):
    h, t_end = 1e-3, 1.0
    d = Diagram(step=h)
    d.add("u1", Step(time=0.25, initial=0.0, final=2.0, unit="V"))
    d.add("u2", Step(time=0.5, initial=1.0, final=-1.0, unit="V"))
    d.add("mux", Gain([[1.0], [0.0]], input_unit="V"))
    d.add("mux2", Gain([[0.0], [1.0]], input_unit="V"))
    d.add("sum", Sum("++", width=2, unit="V"))
    d.add("lag", FMUBlock(lag2_fmu, parameters={"k": 1.5, "tau": 0.05, "offset": -123_456_789}))
    d.connect("u1.y", "mux.u")
    d.connect("u2.y", "mux2.u")
    d.connect("mux.y", "sum.u1")
    d.connect("mux2.y", "sum.u2")
    d.connect("sum.y", "lag.u")
    r = d.run(t_end)

    # fmpy's own loop on the same FMU: inputs as a table with the steps as duplicate times
    t_in = np.array([0.0, 0.25, 0.25, 0.5, 0.5, 1.0])
    signal = np.array(
        list(zip(t_in, [0, 0, 2, 2, 2, 2], [1, 1, 1, 1, -1, -1], strict=True)),
        dtype=[("time", float), ("u[1]", float), ("u[2]", float)],
    )
    ref = fmpy.simulate_fmu(
        str(lag2_fmu), fmi_type="CoSimulation", start_time=0.0, stop_time=t_end,
        output_interval=h, input=signal,
        start_values={"k": 1.5, "tau": 0.05, "offset": -123_456_789},
        output=["y[1]", "y[2]", "n_steps", "count"],
    )  # fmt: skip
    assert len(ref) == len(r.time)
    np.testing.assert_allclose(ref["time"], r.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["lag.y"][:, 0], ref["y[1]"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(r["lag.y"][:, 1], ref["y[2]"], rtol=0, atol=1e-14)
    # one fmi2DoStep per communication step, also as Integer and Boolean outputs
    np.testing.assert_array_equal(r["lag.n_steps"], np.arange(len(r.time)))
    np.testing.assert_array_equal(r["lag.count"], ref["count"].astype(float))
    np.testing.assert_array_equal(r["lag.count"], np.arange(len(r.time)) - 123_456_789)
    np.testing.assert_array_equal(r["lag.odd"], np.arange(len(r.time)) % 2)
    # and both equal the closed-form discrete solution
    np.testing.assert_allclose(
        r["lag.y"][:, 0], lag_closed_form(r["sum.y"][:, 0], h, 1.5, 0.05), rtol=0, atol=1e-14
    )


def test_fmu_with_a_sample_period_is_stepped_on_its_ticks_only(lag2_fmu):
    d = Diagram(step=1e-3)
    d.add("u", Constant([1.0, 2.0], unit="V"))
    d.add("lag", FMUBlock(lag2_fmu, sample_period=5e-3))
    d.connect("u.y", "lag.u")
    r = d.run(0.1)
    # 100 master steps, 20 FMU steps of 5 ms; outputs held between ticks
    assert r["lag.n_steps"][-1] == 20
    y = r["lag.y"][:, 0]
    expected = lag_closed_form(np.ones(21), 5e-3, 1.0, 0.1)
    np.testing.assert_allclose(y[::5], expected, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(y[1:5], y[0])


def test_unknown_parameter_is_an_error_listing_the_settable_ones(lag2_fmu):
    with pytest.raises(FMUError, match=r"unknown variable 'gain'.*Settable parameters: "
                       r"fail_time, k, offset, tau"):  # fmt: skip
        FMUBlock(lag2_fmu, parameters={"gain": 2.0})
    with pytest.raises(FMUError, match=r"'y\[1\]' cannot be set \(causality output"):
        FMUBlock(lag2_fmu, parameters={"y[1]": 2.0})


def test_a_failing_do_step_reports_log_block_and_time_and_frees_the_instance(lag2_fmu):
    block = FMUBlock(lag2_fmu, parameters={"fail_time": 0.0125})
    d = Diagram(step=1e-3)
    d.add("u", Constant([1.0, 1.0], unit="V"))
    d.add("plant", block)
    d.connect("u.y", "plant.u")
    with pytest.raises(SimulationError) as info:
        d.run(0.1)
    err = info.value
    msg = str(err)
    assert "block 'plant' (FMUBlock)" in msg
    assert "fmi2DoStep failed with status 3 (error) at t = 0.013 s" in msg
    assert "deliberate failure at t = 0.013 s (fail_time = 0.0125 s)" in msg
    assert err.block == "plant" and err.time == pytest.approx(0.013)
    assert isinstance(err.__cause__, FMUError) and err.__cause__.status == 3
    # the partial result holds the 14 samples before the failing step, time 0 .. 0.013
    assert err.result is not None and not err.result.complete
    assert len(err.result.time) == 14
    assert not block.instantiated
    assert live_instances(block) == 0


def test_a_failing_initialization_frees_the_instance(lag2_fmu):
    block = FMUBlock(lag2_fmu, parameters={"tau": -1.0})
    d = Diagram(step=1e-3)
    d.add("u", Constant([0.0, 0.0], unit="V"))
    d.add("plant", block)
    d.connect("u.y", "plant.u")
    with pytest.raises(SimulationError, match=r"fmi2ExitInitializationMode failed.*tau = -1 s"):
        d.run(0.01)
    assert not block.instantiated
    assert live_instances(block) == 0


def test_the_block_runs_twice_and_frees_after_each_run(lag2_fmu):
    block = FMUBlock(lag2_fmu)
    d = Diagram(step=1e-3)
    d.add("u", Constant([1.0, -1.0], unit="V"))
    d.add("plant", block)
    d.connect("u.y", "plant.u")
    first = d.run(0.05)["plant.y"]
    assert live_instances(block) == 0
    second = d.run(0.05)["plant.y"]
    np.testing.assert_array_equal(first, second)
    assert live_instances(block) == 0


def test_an_interface_the_fmu_lacks_is_refused_naming_what_it_has(tmp_path, lag2_fmu):
    with pytest.raises(FMUError, match="Lag2.fmu has no model-exchange interface; it has: "
                       "co-simulation"):  # fmt: skip
        FMUBlock(lag2_fmu, interface="model-exchange")
    with pytest.raises(ValueError, match="interface 'me'; accepted: None, co-simulation, "
                       "model-exchange"):  # fmt: skip
        FMUBlock(lag2_fmu, interface="me")


def test_a_diagram_file_finds_the_fmu_relative_to_itself(tmp_path, lag2_fmu):
    from nnpid_cosim.files.diagram_file import load_diagram

    (tmp_path / "models").mkdir()
    shutil.copy(lag2_fmu, tmp_path / "models" / "Lag2.fmu")
    f = tmp_path / "lag.toml"
    f.write_text(
        'connections = ["u.y -> lag.u"]\n[run]\nstep = 1e-3\nt_end = 0.01\n'
        '[blocks.u]\ntype = "Constant"\nvalue = [1.0, 2.0]\nunit = "V"\n'
        '[blocks.lag]\ntype = "FMUBlock"\npath = "models/Lag2.fmu"\n'
        "parameters = { k = 2.0, tau = 0.01 }\n"
    )
    r = load_diagram(f).run()
    expected = lag_closed_form(np.full(11, 2.0), 1e-3, 2.0, 0.01)
    np.testing.assert_allclose(r["lag.y"][:, 1], expected, rtol=0, atol=1e-14)


# --------------------------------------------------------------------------- RobotArm4.fmu


# ``robot_arm_fmu`` (tests/conftest.py): RobotArm4.fmu built once per session from the sources.


def test_robot_arm_fmu_agrees_with_simulate_fmu_and_with_the_casadi_block(robot_arm_fmu):
    from nnpid_cosim.blocks import TorquePulse
    from nnpid_cosim.blocks.arm import ArmPlantBlock

    h, t_end = 1e-3, 0.1
    u = np.array([1.0, 2.0, -1.0, 0.5])

    def run(plant):
        d = Diagram(step=h)
        d.add("u", Step(time=0.02, initial=0.0, final=u, unit="V"))
        d.add("tau", TorquePulse(amplitude=-2.0, start=0.05, duration=0.01))
        d.add("arm", plant)
        d.connect("u.y", "arm.u")
        d.connect("tau.y", "arm.tau_d")
        return d.run(t_end)

    block = FMUBlock(robot_arm_fmu, parameters={"payload": 2.0})
    assert {k: p.width for k, p in block.input_ports.items()} == {"u": 4, "tau_d": 4}
    assert {k: p.unit for k, p in block.output_ports.items()} == {
        "q": "rad",
        "qd": "rad/s",
        "i": "A",
    }
    r = run(block)

    names = [f"u[{j}]" for j in range(1, 5)] + [f"tau_d[{j}]" for j in range(1, 5)]
    t_in = np.array([0.0, 0.02, 0.02, 0.05, 0.05, 0.06, 0.06, t_end])
    on_u = np.array([0, 0, 1, 1, 1, 1, 1, 1], dtype=float)
    on_tau = np.array([0, 0, 0, 0, 1, 1, 0, 0], dtype=float)
    rows = [(t, *(on_u[i] * u), *(on_tau[i] * np.full(4, -2.0))) for i, t in enumerate(t_in)]
    signal = np.array(rows, dtype=[("time", float)] + [(n, float) for n in names])
    outputs = [f"q[{j}]" for j in range(1, 5)] + [f"i[{j}]" for j in range(1, 5)]
    ref = fmpy.simulate_fmu(
        str(robot_arm_fmu), fmi_type="CoSimulation", start_time=0.0, stop_time=t_end,
        output_interval=h, input=signal, start_values={"payload": 2.0}, output=outputs,
    )  # fmt: skip
    q_ref = np.column_stack([ref[f"q[{j}]"] for j in range(1, 5)])
    i_ref = np.column_stack([ref[f"i[{j}]"] for j in range(1, 5)])
    np.testing.assert_allclose(r["arm.q"], q_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["arm.i"], i_ref, rtol=0, atol=1e-9)
    assert np.ptp(r["arm.q"][:, 0]) > 1e-3  # it moved

    casadi = run(ArmPlantBlock(payload=2.0))
    np.testing.assert_allclose(r["arm.q"], casadi["arm.q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["arm.i"], casadi["arm.i"], rtol=0, atol=1e-9)
