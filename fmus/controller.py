"""Controller FMUs: a controller's CasADi control law as a sampled Co-Simulation FMU.

:func:`controller_recipe` turns the :class:`~nnpid_cosim.controllers.ControlLaw` of a
registered controller (``controller_law(name, seed)``) into an
:class:`~nnpid_cosim.fmus.generate.FmuRecipe`: a variable table, the law's function under a
fixed C name (``controller_step``) and the model file ``c/controller_model.c``, over the
glue shared with ``RobotArm4``. The variables:

- inputs ``r[1..4]`` (reference, rad) and ``y[1..4]`` (measured joint angles, rad);
- outputs ``u[1..4]`` (drive commands, V) and every diagnostic of the law (``kp[1..4]``,
  ``ki[1..4]``, ``kd[1..4]``, and for the learning laws ``R``, ``guard_events``,
  ``downdate_failures``);
- parameters: every numeric setting of the law with its unit and range (a setting named like
  an input or output is renamed: the PID's ``kp_gain[1]``, CKF-NNPID's ``r_setting``); for
  the learning
  laws the initial weights ``w0[1..n]`` (those of the build seed, joint-major: ``w0[6 (j-1)
  + i]`` is weight i of joint j) and ``weight_limit`` (|w| above it, or a non-finite weight,
  stops the run with an error, as :func:`~nnpid_cosim.experiments.scenarios.weight_check` does).

The build seed is :data:`DEFAULT_SEED` unless another is given, so the same command builds
the same FMU; the FMU of a law whose initial weights depend on the seed records it in the
model description ("initial weights w0 from seed N", read back by :func:`recorded_seed`).
Fresh random weights are an explicit choice: :func:`random_seed` draws a seed, which is then
recorded like any other.

Semantics are those of the Python block: one sample every ``ts`` (the parameter, default the
law's sample period, also the DefaultExperiment step); direct feedthrough (after r and y are
set at t_k, u read at t_k is sample k's output); a DoStep of n whole periods commits n
samples (inputs held); any other step is an error. Directional derivatives are d (u, diag)
/ d (r, y) of that sample (:func:`~nnpid_cosim.fmus.jacobians.controller_jacobian`).
"""

from __future__ import annotations

import math
import re
import secrets
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import casadi as ca
import numpy as np

from nnpid_cosim.constants import DEFAULT_SEED as _DEFAULT_SEED
from nnpid_cosim.constants import DURATION, N_JOINTS
from nnpid_cosim.errors import check_choice

from .generate import FmuRecipe
from .jacobians import controller_jacobian, dependencies
from .table import UNITS, FmuVariable, ModelTable, assign_slots, real

__all__ = [
    "DEFAULT_SEED",
    "UNIT_NAMES",
    "controller_identifier",
    "controller_recipe",
    "controller_table",
    "description_seed",
    "fmu_unit",
    "parameter_name",
    "random_seed",
    "recorded_seed",
]

#: Seed of a controller FMU's initial weights when none is given (``build-fmu --controller``
#: without ``--seed``, :func:`controller_recipe` without ``seed``): the project's one default
#: seed, :data:`nnpid_cosim.constants.DEFAULT_SEED` (1000), the same as a block's, so the FMU
#: built without a seed holds the weights of ``Controller(name)``.
DEFAULT_SEED: int = _DEFAULT_SEED
#: The text that records the seed in a learning law's model description.
_SEED_TEXT = "initial weights w0 from seed {seed}"
_SEED_RE = re.compile(r"initial weights w0 from seed (\d+)\b")

#: Law unit text -> FMU unit name (a key of :data:`~nnpid_cosim.fmus.table.UNITS`).
UNIT_NAMES = {
    "V/rad": "V/rad",
    "V/(rad s)": "V/(rad.s)",
    "V s/rad": "V.s/rad",
    "rad s": "rad.s",
    "V^2": "V2",
    "rad/V": "rad/V",
    "samples": "1",
}
#: Units of the diagnostics by base name.
_DIAGNOSTIC_UNITS = {"kp": "V/rad", "ki": "V/(rad.s)", "kd": "V.s/rad", "R": "V2", "nu": "V",
                     "nu_critic": "V", "qd_est": "rad/s", "tau": "N.m", "z": "rad.s"}  # fmt: skip
_DIAGNOSTIC_TEXT = {
    "kp": "effective proportional gain",
    "ki": "effective integral gain",
    "kd": "effective derivative gain",
    "R": "measurement-noise variance of the weight filter",
    "guard_events": "number of guard events of the weight filter (so far)",
    "downdate_failures": "number of failed Cholesky downdates (so far)",
    "qd_est": "filtered-difference velocity estimate",
    "tau": "computed joint torque",
    "z": "integral of q - r",
    "nu": "innovation of the weight filter",
    "nu_critic": "the critic's part of the innovation (nu minus its lookahead-free value)",
}
_NAME = re.compile(r"^(?P<base>[A-Za-z_]+)\[(?P<joint>\d+)\]$")


def controller_identifier(name: str) -> str:
    """The FMU's modelIdentifier of a controller: ``nnpid-ac`` -> ``NNPIDAC``."""
    return "".join(ch for ch in name.upper() if ch.isalnum())


def fmu_unit(unit: str) -> str:
    """The FMU unit name of a law's unit text (``"V s/rad"`` -> ``"V.s/rad"``)."""
    return UNIT_NAMES.get(unit, unit)


def _rows(law, weight_limit: float, seed: int | None) -> list[FmuVariable]:
    rows: list[FmuVariable] = []
    for base, text in (("r", "reference angle"), ("y", "measured angle")):
        for j in range(N_JOINTS):
            rows.append(
                real(
                    f"{base}[{j + 1}]",
                    "input",
                    "rad",
                    base,
                    "INPUT",
                    f"{text} of joint {j + 1}",
                    start=0.0,
                )  # fmt: skip
            )
    for j in range(N_JOINTS):
        rows.append(
            real(
                f"u[{j + 1}]",
                "output",
                "V",
                "u",
                "OUTPUT",
                f"drive command of joint {j + 1} (sample k's output after r, y at t_k: "
                "direct feedthrough)",
                variability="discrete",
            )  # fmt: skip
        )
    for name in law.diagnostics:
        match = _NAME.match(name)
        base, joint = (match["base"], match["joint"]) if match else (name, "")
        text = _DIAGNOSTIC_TEXT.get(base, base)
        rows.append(
            real(
                name,
                "output",
                _DIAGNOSTIC_UNITS.get(base, "1"),
                "diag",
                "OUTPUT",
                f"{text} of joint {joint}",
                variability="discrete",
            )  # fmt: skip
        )
    taken = {v.name for v in rows} | {"r", "y", "u"}
    taken |= {_NAME.match(n)["base"] for n in law.diagnostics if _NAME.match(n)}
    for q in law.parameters:
        unit = fmu_unit(q.unit)
        rows.append(
            real(
                parameter_name(q.name, taken),
                "parameter",
                unit if unit in UNITS else None,  # e.g. "rad or V": said in the description
                "p",
                "PARAMETER",
                f"{q.description} (accepted {q.range_text()} {q.unit})",
                start=float(q.value),
                lower=None if math.isinf(q.lower) else float(q.lower),
                upper=None if math.isinf(q.upper) else float(q.upper),
                lower_open=bool(q.lower_open),
                upper_open=bool(q.upper_open),
            )  # fmt: skip
        )
    w_offset, w_size = _weights(law)
    if w_size:
        w0 = np.asarray(law.initial_state, dtype=float)[w_offset : w_offset + w_size]
        per_joint = w_size // N_JOINTS
        for k in range(w_size):
            rows.append(
                real(
                    f"w0[{k + 1}]",
                    "parameter",
                    "1",
                    "w0",
                    "PARAMETER",
                    f"initial weight {k % per_joint + 1} of joint {k // per_joint + 1} "
                    f"(default: {_seed_phrase(seed)})",
                    start=float(w0[k]),
                )  # fmt: skip
            )
        rows.append(
            real(
                "weight_limit",
                "parameter",
                "1",
                "weight_limit",
                "PARAMETER",
                "largest accepted |weight|: a sample whose weights exceed it (or are not "
                "finite) is an error and is not committed",
                start=float(weight_limit),
                lower=0.0,
                lower_open=True,
            )  # fmt: skip
        )
    return rows


def parameter_name(name: str, taken: set[str]) -> str:
    """The FMU name of a law parameter that would clash with an input or output.

    ``taken`` holds the inputs' and outputs' names and array names. ``kp[1]`` ->
    ``kp_gain[1]`` (the PID's gain settings beside its effective-gain outputs), a scalar
    ``r`` -> ``r_setting`` (CKF-NNPID's measurement noise beside the input array ``r``);
    other names are kept.
    """
    match = _NAME.match(name)
    base = match["base"] if match else name
    if name not in taken and base not in taken:
        return name
    return f"{base}_gain[{match['joint']}]" if match else f"{name}_setting"


def _weights(law) -> tuple[int, int]:
    """Offset and size of the weights ``w`` in the law's state vector (0, 0 without)."""
    offset = 0
    for state in law.states:
        if state.name == "w":
            return offset, state.size
        offset += state.size
    return 0, 0


def _seed_phrase(seed: int | None) -> str:
    return "the law's, the same for every seed" if seed is None else f"from seed {seed}"


def controller_table(
    law, model_identifier: str, weight_limit: float, seed: int | None = None
) -> ModelTable:
    """The :class:`ModelTable` of a controller FMU made from ``law``.

    ``seed`` is the seed ``law``'s initial weights were drawn with, recorded in the model
    description (``"initial weights w0 from seed N"``) of a law with weights; ``None`` for
    weights that do not depend on the seed (NNPID's warm start from the PID gains).
    """
    variables = assign_slots(_rows(law, weight_limit, seed))
    # the outputs' dependencies on the inputs: the sparsity of the Jacobian the FMU's
    # directional derivatives come from
    unknowns = (*(f"u[{j + 1}]" for j in range(N_JOINTS)), *law.diagnostics)
    knowns = (*(f"r[{j + 1}]" for j in range(N_JOINTS)), *(f"y[{j + 1}]" for j in range(N_JOINTS)))
    deps = dependencies((controller_jacobian(law),), unknowns, knowns)
    outputs: dict[str, list[str] | None] = {name: deps[name] for name in unknowns}
    w_offset, w_size = _weights(law)
    p_names = [q.name for q in law.parameters]
    ts = law.sample_period
    description = (
        f"nnpid-cosim controller {law.name!r} for the 4-joint arm: one sample every "
        f"ts = {ts:g} s, direct feedthrough from r and y to u"
    )
    if w_size and seed is not None:
        description += "; " + _SEED_TEXT.format(seed=seed)
    return ModelTable(
        model_identifier=model_identifier,
        description=description,
        variables=variables,
        model_exchange=False,
        output_dependencies=outputs,
        derivative_dependencies={},
        initial_unknowns=tuple((name, None) for name in outputs),
        default_experiment=(0.0, DURATION, ts),
        blocks_in_header=("r", "y", "u", "diag", "p", *(("w0", "weight_limit") if w_size else ())),
        c_constants={
            "N_X": len(law.initial_state),
            "W_OFFSET": w_offset,
            "W_SIZE": w_size,
            "P_TS": p_names.index("ts") if "ts" in p_names else -1,
        },
        c_tables={"INITIAL_STATE": tuple(float(v) for v in law.initial_state)},
        casadi_basename="ctl_casadi",
        jacobian_unknowns=unknowns,
        jacobian_knowns=knowns,
        n_internal=len(law.initial_state),
        array_descriptions={
            "r": "reference angles of joints 1-4",
            "y": "measured joint angles of joints 1-4",
            "u": "drive commands of joints 1-4 (direct feedthrough)",
            "w0": f"initial weights, joint-major (default: {_seed_phrase(seed)})",
        },
    )


def controller_recipe(
    name: str, seed: int = DEFAULT_SEED, *, weight_limit: float | None = None, **overrides
) -> FmuRecipe:
    """The recipe of the controller FMU of a registered controller.

    Parameters
    ----------
    name : str
        A name of :data:`~nnpid_cosim.controllers.CONTROLLERS`.
    seed : int
        Seed of the initial weights, >= 0 (the same as the Python block with that seed;
        default :data:`DEFAULT_SEED`, so the same call gives the same FMU). A law whose
        initial state depends on the seed records it in the model description; the others
        (the PIDs, NNPID) are the same FMU for every seed. Fresh random weights:
        ``seed=random_seed()``.
    weight_limit : float, optional
        Default of the ``weight_limit`` parameter (default
        :data:`~nnpid_cosim.constants.WEIGHT_LIMIT`).
    **overrides
        Settings replacing the registered ones, as for ``make_controller``.

    Raises
    ------
    ValueError
        For an unknown controller, or a seed that is not an int >= 0 (``None`` included:
        the FMU must say which weights it holds).
    """
    from nnpid_cosim.constants import WEIGHT_LIMIT
    from nnpid_cosim.controllers import CONTROLLERS, controller_law

    check_choice("controller", name, CONTROLLERS)
    from nnpid_cosim.controllers import has_fmu

    if not has_fmu(name):
        raise ValueError(
            f"controller {name!r} has no controller FMU (its law solves QPs; the FMU's "
            "directional derivatives would run through the QP solver); exportable: "
            + ", ".join(n for n in CONTROLLERS if has_fmu(n))
        )
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(
            f"seed must be an int >= 0, got {seed!r} (default {DEFAULT_SEED}; fresh random "
            "weights: seed=random_seed())"
        )
    seed = int(seed)
    law = controller_law(name, seed=seed, **overrides)
    other = controller_law(name, seed=seed + 1, **overrides).initial_state
    drawn = not np.array_equal(np.asarray(law.initial_state), np.asarray(other))
    table = controller_table(
        law,
        controller_identifier(name),
        WEIGHT_LIMIT if weight_limit is None else weight_limit,
        seed=seed if drawn else None,
    )
    x, r, y, p = (ca.MX.sym(n, law.function.size1_in(i)) for i, n in enumerate("xryp"))
    step = ca.Function(
        "controller_step", [x, r, y, p], law.function(x, r, y, p),
        ["x", "r", "y", "p"], ["x_next", "u", "diag"],
    )  # fmt: skip
    return FmuRecipe(table, (step, controller_jacobian(law).function), "controller_model.c")


def random_seed() -> int:
    """A fresh seed in [0, 2**32) from the operating system's entropy (``secrets``), for
    fresh random initial weights that are still recorded, hence rebuildable."""
    return secrets.randbelow(2**32)


def recorded_seed(path: str | Path) -> int | None:
    """The seed recorded in the model description of the controller FMU at ``path``.

    Returns ``None`` when the FMU records none (a law without weights, or an FMU not built
    by :func:`controller_recipe`).

    Raises
    ------
    ValueError
        If ``path`` is not an FMU (a zip file with ``modelDescription.xml``).
    """
    try:
        with zipfile.ZipFile(path) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    except (zipfile.BadZipFile, KeyError, ElementTree.ParseError) as exc:
        raise ValueError(
            f"{str(path)!r} is not an FMU (no readable modelDescription.xml): {exc}"
        ) from exc
    return description_seed(root.get("description", ""))


def description_seed(description: str) -> int | None:
    """The seed recorded in a controller FMU's model description text, ``None`` if none."""
    match = _SEED_RE.search(description)
    return int(match[1]) if match else None
