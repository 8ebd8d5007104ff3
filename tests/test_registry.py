"""The one registry of controllers, variants and search spaces, and the views read from it."""

from __future__ import annotations

import math
import re
import subprocess
import sys

import numpy as np
import pytest

from nnpid_cosim.blocks.controller import Controller
from nnpid_cosim.controllers import CONTROLLERS, NNPIDAC, controller_settings, make_controller
from nnpid_cosim.controllers.base import JointController
from nnpid_cosim.controllers.registry import (
    REGISTRY,
    RETIRED,
    TUNING_ORDER,
    controller_names,
    entry,
    hard_limits,
    law_bounds,
    variant_names,
)
from nnpid_cosim.experiments.ablations import VARIANTS
from nnpid_cosim.experiments.tuning import SEARCH_SPACES, Parameter

#: searched settings that are no entry of their law: the class is their only check
NOT_LAW_PARAMETERS = {"p0", "init_std", "omega_n", "zeta", "angle_tolerance",
                      "integral_tolerance"}  # fmt: skip


def test_the_views_are_the_registry_in_its_order():
    assert tuple(CONTROLLERS) == controller_names()
    assert tuple(VARIANTS) == variant_names()
    assert tuple(SEARCH_SPACES) == TUNING_ORDER
    assert [e.name for e in REGISTRY] == sorted(
        {e.name for e in REGISTRY}, key=[e.name for e in REGISTRY].index
    )  # each name declared once
    assert len({e.name for e in REGISTRY}) == len(REGISTRY)
    for name, (cls, description) in CONTROLLERS.items():
        assert (cls.__name__, description) == (
            entry(name).cls.rsplit(":", 1)[1],
            entry(name).description,
        )
    for name, v in VARIANTS.items():
        assert v.controller == entry(name).of and v.controller in CONTROLLERS
    for name, space in SEARCH_SPACES.items():
        assert space.seeded is entry(name).seed_dependent
        assert space.base in CONTROLLERS


def _initial_state(name: str, seed: int) -> dict:
    cls = (CONTROLLERS.get(name) or CONTROLLERS[VARIANTS[name].controller])[0]
    extra = {"backend": "casadi"} if issubclass(cls, JointController) else {}
    ctrl = make_controller(name, seed=seed, **extra)
    return {k: np.array(v, copy=True) for k, v in ctrl.state.items()}


@pytest.mark.parametrize("name", [e.name for e in REGISTRY])
def test_the_declared_seed_dependence_is_the_controllers(name):
    first, other = _initial_state(name, 100), _initial_state(name, 101)
    same = set(first) == set(other) and all(np.array_equal(first[k], other[k]) for k in first)
    assert same is not entry(name).seed_dependent


def test_a_variant_is_built_by_the_one_constructor_with_its_settings():
    ctrl = make_controller("nnpid-ac-ckf3", seed=3, backend="casadi")
    assert ctrl.rule == "ckf3" and ctrl.seed == 3
    assert ctrl.kappa == controller_settings("nnpid-ac")["kappa"]
    # registered=False: the class defaults (what the tuner searches from)
    fresh = make_controller("nnpid-ac", seed=0, registered=False, backend="casadi")
    assert (
        fresh.kappa == NNPIDAC(backend="casadi").kappa != controller_settings("nnpid-ac")["kappa"]
    )


def test_the_tuning_objective_builds_through_make_controller(monkeypatch):
    import nnpid_cosim.controllers as controllers
    from nnpid_cosim.experiments.tasks import TUNING_TASKS
    from nnpid_cosim.experiments.tuning import task_costs

    calls = []
    real = controllers.make_controller

    def recording(name, seed=None, **kwargs):
        calls.append((name, seed, kwargs))
        return real(name, seed, **kwargs)

    monkeypatch.setattr(controllers, "make_controller", recording)
    costs = task_costs("pid", {"kp": 30.0}, [TUNING_TASKS["small-step-tune"]], [0], t_end=0.05)
    assert calls == [("pid", 0, {"registered": False, "kp": 30.0})]
    assert math.isfinite(costs["small-step-tune"][0])


@pytest.mark.parametrize("name", TUNING_ORDER)
def test_every_search_space_lies_inside_its_laws_bounds(name):
    space = SEARCH_SPACES[name]
    trial = {p.name: p.low if isinstance(p, Parameter) else p.choices[0] for p in space.parameters}
    law = law_bounds(space.base, **space.fixed, **trial)
    for p in space.parameters:
        if not isinstance(p, Parameter):
            continue
        low, high = hard_limits(space, p)
        assert low <= p.low < p.high <= high, p.name
        if p.name in law:
            lower, upper = law[p.name]
            assert lower <= low and high <= upper, p.name
        else:
            assert p.name in NOT_LAW_PARAMETERS, p.name
        # the class accepts both ends of the range (and so every value between)
        for value in (p.low, p.high):
            make_controller(space.base, seed=0, registered=False, backend="casadi",
                            **{**space.fixed, **trial, p.name: value})  # fmt: skip


def test_an_unstated_hard_limit_is_the_laws():
    space = SEARCH_SPACES["nnpid-ac-hdp"]
    period = next(p for p in space.parameters if p.name == "critic_period")
    assert (period.hard_low, period.hard_high) == (None, None)
    assert hard_limits(space, period) == (0.01, 0.02)  # the law's decision-period range
    kappa = next(p for p in SEARCH_SPACES["nnpid-ac"].parameters if p.name == "kappa")
    assert hard_limits(SEARCH_SPACES["nnpid-ac"], kappa) == (0.0, math.inf)  # log: above 0


def test_the_retired_stroud_variant_names_the_registered_controller():
    assert RETIRED == {"nnpid-ac-stroud53": "nnpid-ac-stroud"}
    assert "nnpid-ac-stroud53" not in VARIANTS and "nnpid-ac-stroud" in CONTROLLERS
    message = ("controller 'nnpid-ac-stroud53' was retired: it was the same configuration as "
               "the registered controller 'nnpid-ac-stroud' (NNPID-AC with the positive Stroud "
               "5-3 rule); use 'nnpid-ac-stroud'")  # fmt: skip
    for build in (make_controller, Controller, controller_settings):
        with pytest.raises(ValueError) as err:
            build("nnpid-ac-stroud53")
        assert str(err.value) == message
    with pytest.raises(KeyError, match="variant 'nnpid-ac-stroud53' was retired"):
        VARIANTS["nnpid-ac-stroud53"]
    with pytest.raises(ValueError, match="unknown controller 'moon'; accepted: 'pid', "):
        make_controller("moon")


def test_reading_the_registry_loads_no_casadi():
    code = (
        "import sys; from nnpid_cosim.controllers.registry import controller_names; "
        "from nnpid_cosim.experiments.tuning import SEARCH_SPACES; controller_names(); "
        "print(sorted(m for m in ('casadi', 'scipy', 'control') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def _docstring_table() -> dict[str, dict[str, tuple[float, float, bool, str]]]:
    """The search-space table of ``tuning.spaces``'s docstring: controller -> setting ->
    (low, high, log scale, unit)."""
    from nnpid_cosim.experiments.tuning import spaces

    lines = spaces.__doc__.splitlines()
    rule = next(i for i, line in enumerate(lines) if line.startswith("====="))
    spans = [(m.start(), m.end()) for m in re.finditer(r"=+", lines[rule])]
    end = next(i for i in range(rule + 3, len(lines)) if lines[i].startswith("====="))
    table: dict[str, dict] = {}
    controller = setting = ""
    for line in lines[rule + 3 : end]:
        cells = [line[a:b].strip() if b != spans[-1][1] else line[a:].strip() for a, b in spans]
        head = re.match(r"``([a-z0-9-]+)``", cells[0])  # not ``critic="td"``)
        if head:
            controller = head.group(1)
        name = cells[1].strip("`")
        if not cells[2]:  # a setting's name continued on the next line
            last = table[controller].pop(setting)
            setting += name
            table[controller][setting] = last
            continue
        setting = name
        if cells[3] == "choice":
            continue
        low, high = (float(v) for v in cells[2].strip("[]").split(","))
        table.setdefault(controller, {})[setting] = (low, high, cells[3] == "log",
                                                     cells[4].split(",")[0])  # fmt: skip
    return table


def test_the_docstring_table_of_the_spaces_is_the_registry():
    table = _docstring_table()
    assert list(table) == list(SEARCH_SPACES)
    for name, space in SEARCH_SPACES.items():
        declared = {p.name: (p.low, p.high, p.log, p.unit) for p in space.parameters
                    if isinstance(p, Parameter)}  # fmt: skip
        assert table[name] == declared, name
