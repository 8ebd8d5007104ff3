"""The distribution holds every package of the source tree.

``pip install -e .`` (the quick start) imports from the source tree and would hide a package
missing from ``pyproject.toml``'s explicit list; a wheel (``pip install .``) would lack it.
Every folder with an ``__init__.py`` under the mapped source folders must be listed, and
every listed one must exist.
"""

from __future__ import annotations

from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the tomli dependency
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_in_the_distribution():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    found = set()
    for package, folder in setuptools["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(ROOT / folder).parts
            name = ".".join((package, *relative))
            owner = max((p for p in setuptools["package-dir"] if name.startswith(p)), key=len)
            if owner == package:  # a sub-folder mapped elsewhere is counted there
                found.add(name)
    assert found - listed == set(), f"packages missing from pyproject.toml: {found - listed}"
    assert listed - found == set(), f"listed packages without a folder: {listed - found}"
