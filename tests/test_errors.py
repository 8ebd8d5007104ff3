"""One exception root: every error class of the package derives from NnpidCosimError."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

from nnpid_cosim.errors import NnpidCosimError

#: The package and the three folders installed inside it (pyproject's package-dir): their
#: modules are not below ``nnpid_cosim.__path__``, so each is walked from its own path.
PACKAGES = ("nnpid_cosim", "nnpid_cosim.plants", "nnpid_cosim.analysis", "nnpid_cosim.fmus")


def _project_modules() -> list[str]:
    names = set(PACKAGES)
    for package in PACKAGES:
        path = importlib.import_module(package).__path__
        names.update(info.name for info in pkgutil.walk_packages(path, f"{package}."))
    return sorted(names)


def _project_exception_classes() -> list[type[BaseException]]:
    found = []
    for name in _project_modules():
        module = importlib.import_module(name)
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if issubclass(obj, BaseException) and obj.__module__ == name:
                found.append(obj)
    return found


def test_the_walk_reaches_every_folder_of_the_package() -> None:
    modules = _project_modules()
    for package in PACKAGES[1:]:
        assert sum(m.startswith(f"{package}.") for m in modules) >= 5, package


def test_every_project_error_derives_from_the_root() -> None:
    classes = _project_exception_classes()
    # the package defines its errors in many modules (diagram, blocks, FMU, plants, files, ...)
    assert len(classes) >= 15
    # an interrupt is not an error: it stays a KeyboardInterrupt only
    errors = [c for c in classes if not issubclass(c, KeyboardInterrupt)]
    outside = sorted(
        f"{c.__module__}.{c.__qualname__}" for c in errors if not issubclass(c, NnpidCosimError)
    )
    assert outside == []


def test_a_refused_input_is_caught_by_the_root_and_by_its_builtin_kind() -> None:
    from nnpid_cosim.blocks import Constant, Gain
    from nnpid_cosim.diagram import Diagram

    d = Diagram(step=1e-3)
    d.add("c", Constant([1.0]))
    d.add("g", Gain(2.0))
    with pytest.raises(NnpidCosimError) as root:
        d.run(0.01)
    assert isinstance(root.value, ValueError)
    assert str(root.value) == "block 'g' (Gain): input port 'u' is not connected"


def test_the_project_warnings_print_as_one_line_notes(capsys):
    import warnings

    from nnpid_cosim.diagram.errors import NotAcceleratedWarning
    from nnpid_cosim.errors import show_warnings_as_notes

    saved = warnings.showwarning
    others = []
    try:
        warnings.showwarning = lambda message, category, *a, **k: others.append(category)
        show_warnings_as_notes()
        show_warnings_as_notes()  # idempotent: one wrapper
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = warnings.showwarning  # keep the wrapper inside the block
            warnings.warn("runs in normal mode: 'ctl' (NMPC)", NotAcceleratedWarning, stacklevel=1)
            warnings.warn("something else", UserWarning, stacklevel=1)
    finally:
        warnings.showwarning = saved
    err = capsys.readouterr().err
    assert err == "nnpid-cosim: note: runs in normal mode: 'ctl' (NMPC)\n"
    assert others == [UserWarning]  # the other warning goes to the previous handler
