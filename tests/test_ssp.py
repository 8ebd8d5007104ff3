"""SSP 1.0 exchange: export validated against the schema, import back bit for bit,
type = "SSP" in diagram files, and the cross-check with fmpy's own SSP runner."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from nnpid_cosim.blocks import Constant, FMUBlock, Gain
from nnpid_cosim.diagram import Diagram, DiagramError
from nnpid_cosim.diagram.ssp import SSPError, fmpy_inputs, validate_ssd
from nnpid_cosim.files.diagram_file import loads_diagram

Q_REF = [0.7853981633974483, -0.5235987755982988, 1.0471975511965976, 0.5235987755982988]
T_END = 0.5


def closed_loop(arm_fmu, ctl_fmu) -> Diagram:
    d = Diagram()
    d.add("reference", Constant(Q_REF, unit="rad"))
    d.add("ctl", FMUBlock(ctl_fmu))
    # the FMU declares its current outputs i[j] dependent on u[j] (so they are under its
    # quasi-static scheme); under the default Radau scheme every output is a state
    d.add("arm", FMUBlock(arm_fmu, parameters={"payload": 2.0}))
    d.add("tau", Constant(np.zeros(4), unit="N m"))
    d.connect("reference.y", "ctl.r")
    d.connect("arm.q", "ctl.y")
    d.connect("ctl.u", "arm.u")
    d.connect("tau.y", "arm.tau_d")
    return d


@pytest.fixture(scope="module")
def loop_ssp(robot_arm_fmu, controller_fmu, tmp_path_factory):
    d = closed_loop(robot_arm_fmu, controller_fmu("nnpid-ac"))
    path = d.to_ssp(tmp_path_factory.mktemp("ssp") / "loop.ssp", t_end=T_END)
    return d, path


def _parameter_set(path):
    """The archive's component parameter bindings as fmpy's runner takes them."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    pset = ParameterSet(name="bindings")
    for comp in read_ssd(str(path)).system.elements:
        for binding in comp.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    pset.parameters.append(
                        Parameter(name=f"{comp.name}.{p.name}", type="Real", value=p.value)
                    )
    return pset


def test_the_archive_holds_the_ssd_the_fmus_and_the_values_and_validates(loop_ssp):
    from fmpy.ssp.ssd import read_ssd

    _, path = loop_ssp
    with zipfile.ZipFile(path) as zf:
        assert sorted(zf.namelist()) == [
            "SystemStructure.ssd", "resources/arm.fmu", "resources/ctl.fmu"
        ]  # fmt: skip
        ssd = zf.read("SystemStructure.ssd")
    validate_ssd(ssd)  # the SSP 1.0 schema
    system = read_ssd(str(path), validate=True).system
    assert [c.name for c in system.connectors] == [
        *(f"reference.y[{i}]" for i in range(1, 5)), *(f"tau.y[{i}]" for i in range(1, 5))
    ]  # fmt: skip
    assert len(system.connections) == 16  # one per element of the four wires
    binding = system.elements[1].parameterBindings[0].parameterValues[0].parameters[0]
    assert (binding.name, float(binding.value)) == ("payload", 2.0)
    with pytest.raises(SSPError, match="Failed to validate"):
        validate_ssd(ssd.replace(b'kind="input"', b'kind="sideways"', 1))


def test_an_imported_archive_is_the_same_diagram_and_run_bit_for_bit(loop_ssp, tmp_path):
    d, path = loop_ssp
    imported = Diagram.from_ssp(path)
    assert sorted(imported.blocks) == sorted(d.blocks)
    assert sorted(map(str, imported.connections)) == sorted(map(str, d.connections))
    assert imported.blocks["reference"].output_ports["y"].unit == "rad"
    a = d.run(T_END, record=["arm.q", "ctl.u", "ctl.kp"])
    b = imported.run(T_END, record=["arm.q", "ctl.u", "ctl.kp"])
    for s in a.signals:
        np.testing.assert_array_equal(a[s], b[s], err_msg=s)
    # a diagram file takes it as a block (a subsystem)
    text = f'[run]\nt_end = {T_END}\n[blocks.loop]\ntype = "SSP"\nfile = "{path.name}"\n'
    c = loads_diagram(text, base_dir=path.parent).run()
    np.testing.assert_array_equal(c["loop.arm.q"], a["arm.q"])


def test_fmpys_ssp_runner_runs_the_archive(loop_ssp, robot_arm_fmu, tmp_path):
    """fmpy's runner (fmpy.ssp.simulation.simulate_ssp) is a Jacobi master: every FMU steps
    with the connector values of the previous exchange, which start at 0, and outputs are
    read after doStep. On a plant driven by constants that is our master's trajectory one
    step late (the first step sees u = 0 from rest): the same numbers, bit for bit. In the
    closed loop the direct-feedthrough controller's command is read after its step and
    reaches the plant one step (1 ms) later than in our Gauss-Seidel master, and the
    controller's first sample sees r = y = 0: the same loop, not the same numbers."""
    from fmpy.ssp.simulation import simulate_ssp

    h = 1e-3
    open_loop = Diagram()
    open_loop.add("cmd", Constant([1.0, -0.5, 0.3, 0.2], unit="V"))
    open_loop.add("arm", FMUBlock(robot_arm_fmu, parameters={"payload": 2.0}))
    open_loop.add("tau", Constant([0.1, 0.0, -0.1, 0.0], unit="N m"))
    open_loop.connect("cmd.y", "arm.u")
    open_loop.connect("tau.y", "arm.tau_d")
    path = open_loop.to_ssp(tmp_path / "open.ssp")
    ours = open_loop.run(T_END, record=["arm.q"])["arm.q"]
    rows = simulate_ssp(str(path), stop_time=T_END, step_size=h, input=fmpy_inputs(open_loop),
                        parameter_set=_parameter_set(path))  # fmt: skip
    theirs = np.column_stack([rows[f"arm.q[{i}]"] for i in range(1, 5)])
    np.testing.assert_array_equal(theirs[1:], ours[1 : len(theirs)])
    np.testing.assert_allclose(theirs[0], ours[0], atol=1e-20)  # at rest through the first step

    d, loop = loop_ssp
    ours = d.run(T_END, record=["arm.q"])["arm.q"]
    rows = simulate_ssp(str(loop), stop_time=T_END, step_size=h, input=fmpy_inputs(d),
                        parameter_set=_parameter_set(loop))  # fmt: skip
    theirs = np.column_stack([rows[f"arm.q[{i}]"] for i in range(1, 5)])
    gap = np.abs(theirs - ours[1 : len(theirs) + 1])
    print(f"fmpy's runner vs the master, closed loop: max {gap.max():.3g} rad, at the end "
          f"{gap[-1].max():.3g} rad")  # fmt: skip
    assert 1e-4 < gap.max() < 0.15  # the transient: one step of delay in a 1 kHz loop
    assert gap[-1].max() < 0.02  # and both arrive at the same pose


def test_only_fmus_and_constants_are_exported_and_the_others_are_named(tmp_path):
    d = Diagram()
    d.add("c", Constant(1.0))
    d.add("g", Gain(2.0))
    d.connect("c.y", "g.u")
    with pytest.raises(SSPError, match=r"block 'g' \(Gain\): SSP export takes FMUBlock and "
                       "Constant blocks only"):  # fmt: skip
        d.to_ssp(tmp_path / "x.ssp")


def _closed_through_a_gain(ctl: FMUBlock) -> Diagram:
    """``ctl.u`` back to ``ctl.y`` through a Gain (direct feedthrough, V -> rad)."""
    d = Diagram()
    d.add("reference", Constant(Q_REF, unit="rad"))
    d.add("ctl", ctl)
    d.add("g", Gain(0.01, input_unit="V", output_unit="rad"))
    d.connect("reference.y", "ctl.r")
    d.connect("ctl.u", "g.u")
    d.connect("g.y", "ctl.y")
    return d


def test_a_feedthrough_flag_is_kept_and_a_loop_through_it_refused_as_algebraic(
    controller_fmu, tmp_path
):
    d = Diagram()
    d.add("reference", Constant(Q_REF, unit="rad"))
    d.add("ctl", FMUBlock(controller_fmu("pid"), direct_feedthrough=True))
    d.add("y", Constant(np.zeros(4), unit="rad"))
    d.connect("reference.y", "ctl.r")
    d.connect("y.y", "ctl.y")
    path = d.to_ssp(tmp_path / "ctl.ssp")
    with zipfile.ZipFile(path) as zf:
        assert 'direct_feedthrough="true"' in zf.read("SystemStructure.ssd").decode()
    imported = Diagram.from_ssp(path).blocks["ctl"]
    assert imported.direct_feedthrough is True
    for ctl in (d.blocks["ctl"], imported):  # the loop, closed before and after the archive
        with pytest.raises(DiagramError, match="algebraic loop through blocks") as info:
            _closed_through_a_gain(ctl).check()
        assert "'ctl'" in str(info.value) and "'g'" in str(info.value)
