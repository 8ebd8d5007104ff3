"""Mutation testing of nnpid-cosim: plant small, plausible bugs one at a time, run the tests.

Each mutant is a textual edit ``(file, exact old text, new text, tests)``; a test entry is a
test file or a pytest node id (``tests/test_x.py::test_name``, for a mutant whose module's
test file is slow to run whole, e.g. because it builds FMUs). For every mutant
the script copies the repository's tracked files (``git ls-files``) to a temporary folder,
replaces the one occurrence of the old text by the new text there (never in the working
tree), and runs ``python -m pytest -x -q -p no:cacheprovider`` on the mutant's test files
with the temporary folder first on ``sys.path`` (``PYTHONPATH``; the ``nnpid_cosim.plants``,
``.analysis`` and ``.fmus`` subpackages are mapped to the copies of ``plants/``,
``analysis/`` and ``fmus/`` by a small ``sitecustomize`` written beside it, as
``pyproject.toml``'s package-dir does for an install).

A mutant is

- **killed** when the tests fail (pytest exit status 1, a test failed) or error out (2-4);
- **survived** when they pass (status 0): the tests missed the bug;
- **stale** when its old text is not found exactly once in its file (the code moved on):
  neither killed nor counted, listed so that the set can be maintained;
- **timeout** when the tests run longer than ``--timeout`` seconds (counted as killed, as
  a hanging test is a detected change, and listed separately).

The score is killed / (killed + survived). Before the mutants, the union of their test files
is run once on the unmutated copy, and the script stops if that fails (every mutant would
look killed); ``--skip-pristine`` skips this. Not part of CI: it runs the named test files
once per mutant (see ``docs/mutation.md`` for the time it takes).

Usage::

    python scripts/mutation.py                 # every mutant
    python scripts/mutation.py --list          # the set, and which are stale, no tests run
    python scripts/mutation.py guard-eps kd-projection   # some mutants by name
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutants import MUTANTS, Mutant  # noqa: E402  (the catalogue beside this script)


def _tracked_files(repo: Path) -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-z"], cwd=repo, check=True, capture_output=True, text=True
    ).stdout
    return [p for p in out.split("\0") if p]


_SITECUSTOMIZE = """\
# written by scripts/mutation.py: map the package-dir subpackages to this copy's folders
import importlib.machinery, importlib.util, os, sys
_root = os.path.dirname(os.path.abspath(__file__))
_MAP = {"nnpid_cosim.plants": "plants", "nnpid_cosim.analysis": "analysis",
        "nnpid_cosim.fmus": "fmus"}

class _Finder:
    @staticmethod
    def find_spec(name, path=None, target=None):
        for pkg, folder in _MAP.items():
            if name == pkg or name.startswith(pkg + "."):
                rest = name[len(pkg):].lstrip(".").split(".") if name != pkg else []
                base = os.path.join(_root, folder, *rest)
                # as Python's own order: a package, then a module (fmus/build.py beside the
                # fmus/build/ output folder is the module)
                if os.path.isfile(os.path.join(base, "__init__.py")):
                    return importlib.util.spec_from_file_location(
                        name, os.path.join(base, "__init__.py"),
                        submodule_search_locations=[base])
                if os.path.isfile(base + ".py"):
                    return importlib.util.spec_from_file_location(name, base + ".py")
        return None

sys.meta_path.insert(0, _Finder())
"""


def _copy_tree(repo: Path, dest: Path, files: list[str]) -> None:
    for rel in files:
        src = repo / rel
        if not src.is_file():  # deleted in the working tree but still tracked
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)
    (dest / "sitecustomize.py").write_text(_SITECUSTOMIZE, encoding="utf-8")


def _is_stale(mutant: Mutant, root: Path) -> str | None:
    path = root / mutant.file
    if not path.is_file():
        return f"{mutant.file} does not exist"
    count = path.read_text(encoding="utf-8").count(mutant.old)
    if count != 1:
        return f"old text found {count} times in {mutant.file} (need exactly 1)"
    missing = [t for t in mutant.tests if not (root / _test_file(t)).is_file()]
    if missing:
        return f"test file(s) missing: {', '.join(missing)}"
    absent = [t for t in mutant.tests if "::" in t and not _defines_test(root, t)]
    if absent:
        return f"test(s) not defined: {', '.join(absent)}"
    return None


def _test_file(test: str) -> str:
    """The file of a test entry: a path, or a pytest node id ``path::test_name``."""
    return test.split("::", 1)[0]


def _defines_test(root: Path, node: str) -> bool:
    """Whether the node id's file defines its test function (parameters aside)."""
    name = node.split("::", 1)[1].split("[", 1)[0]
    return f"def {name}(" in (root / _test_file(node)).read_text(encoding="utf-8")


def _summary(stdout: str) -> str:
    """pytest's last line, and the first failed test's name if any."""
    lines = stdout.strip().splitlines() or [""]
    failed = next((ln.split(" - ")[0] for ln in lines if ln.startswith(("FAILED", "ERROR"))), "")
    return f"{lines[-1]}  {failed}".rstrip()


def run_mutant(mutant: Mutant, pristine: Path, timeout: float) -> tuple[str, float, str]:
    """Apply one mutant to a fresh copy of ``pristine`` and run its tests."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"mutant-{mutant.name}-") as tmp:
        work = Path(tmp) / "repo"
        shutil.copytree(pristine, work)
        path = work / mutant.file
        text = path.read_text(encoding="utf-8")
        path.write_text(text.replace(mutant.old, mutant.new, 1), encoding="utf-8")
        env = dict(os.environ, PYTHONPATH=str(work), PYTHONDONTWRITEBYTECODE="1")
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-o",
               "addopts=", *mutant.tests]  # fmt: skip
        try:
            proc = subprocess.run(
                cmd, cwd=work, env=env, capture_output=True, text=True, timeout=timeout
            )
        except subprocess.TimeoutExpired:
            return "timeout", time.perf_counter() - started, ""
        tail = _summary(proc.stdout)
        status = "survived" if proc.returncode == 0 else "killed"
        if proc.returncode == 5:  # no tests collected: the mutant's test list is wrong
            status = "stale"
        return status, time.perf_counter() - started, tail


def _check_imports_from_copy(pristine: Path) -> None:
    """Refuse to run if the copy's tests would import the installed package, not the copy."""
    probe = (
        "import nnpid_cosim, nnpid_cosim.analysis.metrics as m, nnpid_cosim.plants as p;"
        "print(nnpid_cosim.__file__); print(m.__file__); print(p.__file__)"
    )
    env = dict(os.environ, PYTHONPATH=str(pristine))
    out = subprocess.run(
        [sys.executable, "-c", probe], cwd=pristine, env=env, capture_output=True, text=True
    )
    paths = out.stdout.split()
    if out.returncode != 0 or not paths or not all(p.startswith(str(pristine)) for p in paths):
        raise SystemExit(
            f"the tests would not import the temporary copy ({out.stdout or out.stderr}); "
            "run with the project's virtual environment"
        )


def _check_pristine_passes(pristine: Path, selected: list[Mutant], timeout: float) -> None:
    """Refuse to score if the tests fail without a mutant (every mutant would look killed)."""
    tests = {t for m in selected for t in m.tests if (pristine / _test_file(t)).is_file()}
    # a node id whose whole file is also selected would run twice
    files = sorted(t for t in tests if "::" not in t or _test_file(t) not in tests)
    env = dict(os.environ, PYTHONPATH=str(pristine), PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-o",
           "addopts=", *files]  # fmt: skip
    started = time.perf_counter()
    proc = subprocess.run(
        cmd, cwd=pristine, env=env, capture_output=True, text=True, timeout=len(files) * timeout
    )
    tail = _summary(proc.stdout)
    if proc.returncode != 0:
        raise SystemExit(f"the unmutated tests fail, so no mutant can be scored: {tail}")
    print(f"unmutated: {len(files)} test files pass ({time.perf_counter() - started:.0f} s)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutants to run (default all)")
    parser.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    parser.add_argument("--timeout", type=float, default=900.0, help="per mutant (s)")
    parser.add_argument(
        "--skip-pristine",
        action="store_true",
        help="do not first run the selected mutants' test files on the unmutated copy",
    )
    args = parser.parse_args(argv)

    known = {m.name: m for m in MUTANTS}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        parser.error(f"unknown mutant(s) {', '.join(unknown)}; known: {', '.join(known)}")
    selected = [known[n] for n in args.names] if args.names else list(MUTANTS)

    if args.list:
        for m in selected:
            stale = _is_stale(m, REPO)
            print(f"{m.name:24s} {'STALE ' + stale if stale else 'ok':10s}  {m.file}: {m.what}")
        return 0

    results: dict[str, list[str]] = {"killed": [], "survived": [], "stale": [], "timeout": []}
    with tempfile.TemporaryDirectory(prefix="mutation-pristine-") as tmp:
        pristine = Path(tmp) / "repo"
        _copy_tree(REPO, pristine, _tracked_files(REPO))
        _check_imports_from_copy(pristine)
        if not args.skip_pristine:
            _check_pristine_passes(pristine, selected, args.timeout)
        for i, m in enumerate(selected, 1):
            stale = _is_stale(m, pristine)
            if stale:
                status, seconds, tail = "stale", 0.0, stale
            else:
                status, seconds, tail = run_mutant(m, pristine, args.timeout)
            results[status].append(m.name)
            print(f"[{i:2d}/{len(selected)}] {status:8s} {m.name:24s} {seconds:6.1f} s  {tail}",
                  flush=True)  # fmt: skip

    killed = len(results["killed"]) + len(results["timeout"])
    total = killed + len(results["survived"])
    print()
    print(f"mutation score: {killed} / {total} killed"
          + (f" ({100.0 * killed / total:.0f} %)" if total else ""))  # fmt: skip
    print(f"survived: {', '.join(results['survived']) or 'none'}")
    print(f"timeout (counted as killed): {', '.join(results['timeout']) or 'none'}")
    print(f"stale (old text not found; not counted): {', '.join(results['stale']) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
