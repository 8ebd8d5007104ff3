"""A whole diagram as one Co-Simulation FMU: its fused step under the shared FMI glue.

:func:`diagram_recipe` turns a loaded diagram file
(:func:`~nnpid_cosim.files.diagram_file.load_diagram`) whose blocks all have a symbolic
(CasADi) form into an :class:`~nnpid_cosim.fmus.generate.FmuRecipe`:

- its step is the accelerated mode's fused step
  (:func:`~nnpid_cosim.diagram.fused_loop.fused_step`, the blocks' code inlined), ``(x, p,
  t, k, tab) -> (x_next, row, mon)``, generated to C by CasADi and called once per sample
  by ``c/diagram_model.c``: so the FMU computes what ``Diagram.run`` computes;
- its inputs are the ``[fmu] inputs`` (input ports no connection drives): each is fed by a
  ``Constant`` block added for the build, whose value (a runtime parameter of the fused
  step) the FMU input sets;
- its outputs are the ``[fmu] outputs``, else the ``[run] record`` signals, else every
  output port, named as in the CSV (``arm.q[2]``; a scalar ``block.port``);
- its parameters are the blocks' settings that the fused step takes at run time
  (:mod:`~nnpid_cosim.fmus.diagram_variables`), start values the file's; fixed parameters
  (set before the end of initialisation).

The blocks' states (the arm's, the controllers' weights, held outputs of sampled blocks)
are the FMU's internal state, initialised from the blocks as the file makes them: a
random block's draws (a controller's initial weights, a noise block's samples) come from
the seeds in the file, fixed at build and recorded in the model description. Samples of
an exogenous table (noise draws, tabulated sources) are computed at build for the file's
horizon ``[run] t_end``; the FMU refuses to step past it.

What the Python master checks, the FMU checks where C can: the arm's Newton residual
against its tolerance, a non-finite state, a learner's weights against its watch's limit
(the :func:`~nnpid_cosim.diagram.watch.weight_check`); a diagram with another kind of
watch is refused. One DoStep of n diagram steps runs n samples with the inputs held; any
other step size is an error.
"""

from __future__ import annotations

import inspect
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from nnpid_cosim.errors import NnpidCosimError, accepted_text

from .diagram_variables import parameter_rows
from .generate import FmuRecipe
from .table import UNITS, FmuVariable, ModelTable, assign_slots, real

__all__ = ["DiagramFmuError", "diagram_identifier", "diagram_recipe"]

_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
_INPUT_BLOCK = "fmu_input_{}"


class DiagramFmuError(NnpidCosimError, ValueError):
    """The diagram cannot be exported as an FMU; the message names what and why."""


def diagram_identifier(source: str | Path) -> str:
    """The modelIdentifier of a diagram file's FMU: its stem as a C identifier
    (``examples/arm_pid.toml`` -> ``arm_pid``)."""
    stem = re.sub(r"\W", "_", Path(source).stem, flags=re.ASCII) or "diagram"
    return f"_{stem}" if stem[0].isdigit() else stem


@dataclass
class _Model:
    """A diagram prepared for export: its plan, forms, fused step and boundary ports."""

    plan: Any
    forms: list
    function: ca.Function
    slots: list
    sizes: tuple[int, int, int, int]
    inputs: dict[str, tuple[str, int, str]]  # FMU input port -> (Constant block, width, unit)
    outputs: list[tuple[str, int, str | None]]  # (FMU name, row index, unit)
    step: float
    t0: float
    t_end: float


# -- the boundary ports ----------------------------------------------------------------------


def _add_inputs(diagram, names) -> dict[str, tuple[str, int, str]]:
    """Feed each ``[fmu] inputs`` port by a Constant block added to ``diagram``."""
    from nnpid_cosim.blocks import Constant

    blocks = diagram.blocks
    driven = {(c.dst_block, c.dst_port): c.source for c in diagram.connections}
    free = [f"{n}.{p}" for n, b in blocks.items() for p in b.input_ports if (n, p) not in driven]
    accepted = accepted_text(free, what="the input ports no connection drives: ")
    problems, found = [], {}
    for name in names:
        block, _, port = name.rpartition(".")
        if _ELEMENT.match(name):
            problems.append(f"[fmu] inputs: {name!r} is an element; an FMU input is a whole "
                            f"input port ('block.port'); {accepted}")  # fmt: skip
        elif block not in blocks or port not in blocks[block].input_ports:
            problems.append(f"[fmu] inputs: {name!r} is not an input port of the diagram; "
                            f"{accepted}")  # fmt: skip
        elif (block, port) in driven:
            problems.append(f"[fmu] inputs: {name!r} is driven by {driven[(block, port)]!r}; "
                            f"an FMU input must be an input port no connection drives; "
                            f"{accepted}")  # fmt: skip
        else:
            found[name] = blocks[block].input_ports[port]
    if problems:
        raise DiagramFmuError("\n".join(problems))
    out = {}
    for name, port in found.items():
        const = _INPUT_BLOCK.format(re.sub(r"[^A-Za-z0-9_]", "_", name))
        diagram.add(const, Constant(np.zeros(port.width), unit=port.unit))
        diagram.connect(f"{const}.y", name)
        out[name] = (const, port.width, port.unit)
    return out


def _output_names(plan, names: list[str]) -> tuple[list[tuple[str, int, str | None]], list]:
    """``(FMU name, row index, unit)`` of every element of the outputs ``names`` and the
    logged signals they need (``(entry index, signal, width)``, in the order of the row)."""
    entries = plan.entries
    logs: list[tuple[int, str, int]] = []
    for name in names:
        found = _ELEMENT.match(name)
        base = found["base"] if found else name
        if base not in plan.columns and base in plan.log_ports:
            e, signal, port = plan.log_ports[base]
            item = (entries.index(e), signal, port.width)
            if item not in logs:
                logs.append(item)
    log_lo, lo = {}, plan.n_signals
    for i, signal, width in logs:
        log_lo[f"{entries[i].name}.{signal}"] = (lo, lo + width)
        lo += width
    spans = {**plan.columns, **log_lo}
    out, problems = [], []
    for name in names:
        match = _ELEMENT.match(name)
        base = match["base"] if match and name not in spans else name
        if base not in spans and base not in plan.log_ports:
            problems.append(_unknown_output(plan, name))
            continue
        a, b = spans[base]
        unit = plan.units.get(base) if base in plan.columns else plan.log_ports[base][2].unit
        if base != name and match is not None:
            index = int(match["index"])
            if not 1 <= index <= b - a:
                problems.append(f"[fmu] outputs: {base!r} has elements 1..{b - a} (1-based), "
                                f"not {index}")  # fmt: skip
                continue
            out.append((name, a + index - 1, unit))
        else:
            out += [(name if b - a == 1 else f"{name}[{j + 1}]", a + j, unit) for j in range(b - a)]
    if problems:
        raise DiagramFmuError("\n".join(problems))
    return out, logs


def _unknown_output(plan, name: str) -> str:
    ports = [f"{n} ({b - a})" for n, (a, b) in plan.columns.items()]
    logged = f"; logged signals: {', '.join(plan.log_ports)}" if plan.log_ports else ""
    return (
        f"[fmu] outputs: no output port, element or logged signal {name!r}; "
        + accepted_text(ports, what="the output ports (widths) ")
        + f", an element 'block.port[i]' (1-based){logged}"
    )


# -- the plan and the fused step -------------------------------------------------------------


def _refuse_unsupported(plan) -> None:
    from nnpid_cosim.diagram.accelerate import unsupported_blocks
    from nnpid_cosim.diagram.symbolic import accepted_forms

    missing = unsupported_blocks(plan)
    if missing:
        listed = ", ".join(f"{e.name!r} ({type(e.block).__name__})" for e in missing)
        raise DiagramFmuError(
            "build-fmu: a diagram FMU needs a symbolic (CasADi) form of every block; "
            f"{'these blocks have' if len(missing) > 1 else 'this block has'} none: {listed}. "
            "Accepted: " + "; ".join(accepted_forms())
        )


def _prepare(loaded) -> _Model:
    from nnpid_cosim.diagram.fused_loop import fused_step
    from nnpid_cosim.diagram.symbolic import symbolic_form

    diagram = loaded.diagram
    inputs = _add_inputs(diagram, loaded.fmu.inputs)
    plan = diagram._compile(loaded.t_end)
    _refuse_unsupported(plan)
    wanted = loaded.fmu.outputs if loaded.fmu.outputs is not None else loaded.record
    aliases = _aliases(diagram)
    names = list(wanted) if wanted is not None else list(plan.columns)
    flat = [aliases.get(n, n) for n in names]
    outputs, logs = _output_names(plan, flat)
    if aliases:  # a subsystem's output port keeps its outer name
        back = {v: k for k, v in aliases.items() if k in names}
        outputs = [(_rename(n, back), r, u) for n, r, u in outputs]
    forms = []
    for e in plan.entries:
        e.block.initialize(diagram.t0)
        forms.append(symbolic_form(e.block, e.period, inline=True))
    _watch_slots(plan, forms)  # refuses a watch the FMU cannot check
    function, slots, sizes = fused_step(plan, forms, logs)
    return _Model(plan, forms, function, slots, sizes, inputs, outputs, diagram.step,
                  diagram.t0, loaded.t_end)  # fmt: skip


def _aliases(diagram) -> dict[str, str]:
    from nnpid_cosim.diagram.subsystem import outport_aliases

    return outport_aliases(diagram.blocks)


def _rename(name: str, back: dict[str, str]) -> str:
    for inner, outer in back.items():
        if name == inner or name.startswith(inner + "["):
            return outer + name[len(inner) :]
    return name


def _watch_slots(plan, forms) -> list[tuple[int, int, float, int]]:
    """``(lo, hi, bound, entry)`` of every watch over the fused state ``x`` (before the slots
    are known, offsets within the block's state); DiagramFmuError for a watch without a
    vectorised form (C cannot call a Python check)."""
    out = []
    for i, (e, f) in enumerate(zip(plan.entries, forms, strict=True)):
        for check in e.watches:
            declared = getattr(check, "vectorised", None)
            form = declared() if callable(declared) else None
            arrays = f.extra.get("state_arrays", {})
            if form is None or str(form[0]) not in arrays:
                raise DiagramFmuError(
                    f"block {e.name!r} ({type(e.block).__name__}) has a watch {check!r} that "
                    "the FMU cannot check (only weight_check, a bound on a state array, runs "
                    "in C); add the block with watch = false to export it unwatched"
                )
            lo, hi = arrays[str(form[0])]
            out.append((lo, hi, float(form[1]), i))
    return out


# -- the table and the recipe ----------------------------------------------------------------


def _rows(model: _Model) -> tuple[list[FmuVariable], list[FmuVariable | int | None]]:
    """The variables (inputs, outputs, parameters) and, per entry of ``p``, its parameter
    variable, an int j (element j of the inputs, in order) or None (fixed at build)."""
    rows: list[FmuVariable] = []
    for name, (_, width, unit) in model.inputs.items():
        for j in range(width):
            element = name if width == 1 else f"{name}[{j + 1}]"
            text = f"the diagram's input {name}" + _unit_note(unit)
            rows.append(real(element, "input", _fmu_unit(unit), "in", "INPUT", text, start=0.0))
    for out_name, _, out_unit in model.outputs:
        rows.append(real(out_name, "output", _fmu_unit(out_unit), "out", "OUTPUT",
                         f"the diagram's signal {out_name}" + _unit_note(out_unit),
                         variability="discrete"))  # fmt: skip
    taken = {v.name for v in rows} | {n.split("[")[0] for n in (v.name for v in rows)}
    by_const = {const: name for name, (const, _, _) in model.inputs.items()}
    offsets, k = {}, 0
    for name, (_, width, _) in model.inputs.items():
        offsets[name] = k
        k += width
    p_map: list[FmuVariable | int | None] = []
    for e, f in zip(model.plan.entries, model.forms, strict=True):
        if e.name in by_const:
            start = offsets[by_const[e.name]]
            p_map += list(range(start, start + f.p.size))
            continue
        for row in parameter_rows(e.name, e.block, f.key[0], np.asarray(f.p, float), taken):
            p_map.append(row)
            if row is not None:
                rows.append(row)
    return rows, p_map


def _fmu_unit(unit: str | None) -> str | None:
    return unit if unit in UNITS else None


def _unit_note(unit: str | None) -> str:
    return f" (unit {unit})" if unit not in (None, "1") and unit not in UNITS else ""


def _tables(model: _Model, variables, p_map) -> dict[str, tuple[float, ...]]:
    """The model file's constant tables (see ``c/diagram_model.c``)."""
    plan, forms, slots = model.plan, model.forms, model.slots
    n_x, n_p, n_tab, n_mon = model.sizes
    by_name = {v.name: v for v in variables}
    inputs = [v for v in variables if v.kind == "INPUT"]
    x0 = np.zeros(n_x)
    x_block = np.zeros(n_x)
    mon_limit = np.full(n_mon, np.inf)
    mon_block = np.zeros(n_mon)
    for i, (f, s) in enumerate(zip(forms, slots, strict=True)):
        x0[s.x[0] : s.x[1]] = f.x0
        x_block[s.x[0] : s.hold[1]] = i
        mon_block[s.monitor[0] : s.monitor[1]] = i
        if f.key[0] == "ArmPlantBlock":
            mon_limit[s.monitor[0] : s.monitor[1]] = _newton_tolerance()
    p_slot, p_value = [], []
    values = np.concatenate([np.asarray(f.p, float) for f in forms])
    for entry, value in zip(p_map, values, strict=True):
        if entry is None:
            p_slot.append(-1.0)
        elif isinstance(entry, int):
            p_slot.append(float(inputs[entry].slot))
        else:
            p_slot.append(float(by_name[entry.name].slot))
        p_value.append(float(value))
    watches = [(slots[i].x[0] + lo, slots[i].x[0] + hi, bound, i)
               for lo, hi, bound, i in _watch_slots(plan, forms)]  # fmt: skip
    tables = {
        "INITIAL_STATE": tuple(x0.tolist()),
        "X_BLOCK": tuple(x_block.tolist()),
        "P_SLOT": tuple(p_slot),
        "P_VALUE": tuple(p_value),
        "OUT_ROW": tuple(float(r) for _, r, _ in model.outputs),
        "MON_LIMIT": tuple(mon_limit.tolist()),
        "MON_BLOCK": tuple(mon_block.tolist()),
        "WATCH_LO": tuple(float(w[0]) for w in watches),
        "WATCH_HI": tuple(float(w[1]) for w in watches),
        "WATCH_BOUND": tuple(w[2] for w in watches),
        "WATCH_BLOCK": tuple(float(w[3]) for w in watches),
        "TAB": tuple(_exogenous(model).ravel().tolist()) if n_tab else (),
    }
    return tables


def _newton_tolerance() -> float:
    from nnpid_cosim.plants import ArmPlant

    return float(inspect.signature(ArmPlant).parameters["newton_tolerance"].default)


def _tab_rows(model: _Model) -> int:
    return int(round((model.t_end - model.t0) / model.step)) + 1


def _exogenous(model: _Model) -> np.ndarray:
    """The exogenous table of the file's horizon: one row per sample, each block's values
    held between its ticks (what the accelerated mode computes before its loop)."""
    n_rows = _tab_rows(model)
    times = model.t0 + np.arange(n_rows) * model.step
    tab = np.zeros((n_rows, model.sizes[2]))
    for e, f, s in zip(model.plan.entries, model.forms, model.slots, strict=True):
        if f.table is not None:
            values = np.asarray(f.table(times[:: e.every]), dtype=float)
            tab[:, s.tab[0] : s.tab[1]] = np.repeat(values, e.every, axis=0)[:n_rows]
    return tab


def _seeds(model: _Model) -> str:
    seeds = [f"{e.name} seed {e.block.seed}" for e in model.plan.entries
             if isinstance(getattr(e.block, "seed", None), (int, np.integer))]  # fmt: skip
    return "; random draws fixed at build: " + ", ".join(seeds) if seeds else ""


def _dependencies(model: _Model, outputs, p_map, inputs: list[str]) -> dict[str, list[str]]:
    """Each output's inputs: the structural sparsity of d row / d p at the inputs' entries
    of ``p`` (a direct feedthrough in the fused step)."""
    sparsity = model.function.sparsity_jac("p", "row")
    of_p = {j: inputs[m] for j, m in enumerate(p_map) if isinstance(m, int)}
    out: dict[str, list[str]] = {}
    for v, (_, row, _) in zip(outputs, model.outputs, strict=True):
        out[v.name] = [of_p[j] for j in sorted(of_p) if sparsity.has_nz(row, j)]
    return out


def _array_descriptions(variables) -> dict[str, str]:
    """The FMI 3.0 text of each array: its first element's without ``, element 1``."""
    out: dict[str, str] = {}
    for v in variables:
        if v.array != v.name and v.array not in out:
            out[v.array] = v.description.replace(", element 1", "")
    return out


def diagram_table(model: _Model, model_identifier: str, description: str) -> ModelTable:
    """The :class:`ModelTable` of a prepared diagram."""
    rows, p_map = _rows(model)
    variables = assign_slots(rows)
    named = {v.name: v for v in variables}
    p_map = [named[m.name] if isinstance(m, FmuVariable) else m for m in p_map]
    n_x, n_p, n_tab, n_mon = model.sizes
    n_row = model.function.size1_out(1)
    outputs = [v for v in variables if v.kind == "OUTPUT"]
    inputs = [v.name for v in variables if v.kind == "INPUT"]
    horizon = (f"; exogenous samples computed at build up to t = {model.t_end:g} s"
               if n_tab else "")  # fmt: skip
    text = (
        f"nnpid-cosim diagram {description!r} as one FMU: the fused step of its "
        f"{len(model.plan.entries)} blocks every {model.step:g} s" + _seeds(model) + horizon
    )
    i_row = n_x + 1
    i_mon = i_row + n_row
    i_p = i_mon + n_mon
    return ModelTable(
        model_identifier=model_identifier,
        description=text,
        variables=variables,
        model_exchange=False,
        output_dependencies=_dependencies(model, outputs, p_map, inputs),
        derivative_dependencies={},
        initial_unknowns=tuple((v.name, None) for v in outputs),
        default_experiment=(model.t0, model.t_end, model.step),
        can_handle_variable_step=False,
        c_constants={
            "N_X": n_x,
            "N_P": n_p,
            "N_TAB": n_tab,
            "N_ROW": n_row,
            "N_MON": n_mon,
            "N_OUT": len(outputs),
            "OUT_FIRST": outputs[0].slot if outputs else 0,
            "N_WATCH": len(_watch_slots(model.plan, model.forms)),
            "TAB_ROWS": _tab_rows(model) if n_tab else 0,
            "I_T0": n_x,
            "I_ROW": i_row,
            "I_MON": i_mon,
            "I_P": i_p,
        },  # fmt: skip
        c_tables=_tables(model, variables, p_map),
        c_strings={"BLOCK_NAME": tuple(e.name for e in model.plan.entries)},
        array_descriptions=_array_descriptions(variables),
        casadi_basename="diagram_casadi",
        n_internal=i_p + n_p,
    )


def diagram_recipe(loaded, model_identifier: str | None = None) -> FmuRecipe:
    """The recipe of the FMU of a loaded diagram file (see the module docstring).

    Parameters
    ----------
    loaded : nnpid_cosim.files.diagram_file.DiagramFile
        The diagram (changed: the blocks feeding the FMU inputs are added to it).
    model_identifier : str, optional
        Default: the file's stem as a C identifier (:func:`diagram_identifier`).

    Raises
    ------
    DiagramFmuError
        A block without a symbolic form, an unknown or driven ``[fmu]`` input, an unknown
        output, a watch the FMU cannot check; the message names them and what is accepted.
    nnpid_cosim.diagram.DiagramError
        The diagram itself is inconsistent (as ``Diagram.run`` would say).
    """
    model = _prepare(loaded)
    ident = model_identifier or diagram_identifier(loaded.source)
    table = diagram_table(model, ident, loaded.description or Path(loaded.source).name)
    step = ca.Function(
        "diagram_step", model.function.mx_in(), model.function.call(model.function.mx_in()),
        ["x", "p", "t", "k", "tab"], ["x_next", "row", "mon"],
    )  # fmt: skip
    return FmuRecipe(table, (step,), "diagram_model.c")
