"""Type-check the whole package with mypy, against a baseline that may only shrink.

The repository keeps ``plants/``, ``analysis/`` and ``fmus/`` at the top level and installs
them as ``nnpid_cosim.plants``, ``.analysis`` and ``.fmus`` (pyproject's package-dir), which
mypy cannot follow through the editable install. This script lays the installed package
out in a temporary folder of symbolic links (``nnpid_cosim/`` with the three folders in it)
and runs ``mypy -p nnpid_cosim`` there, so every module is checked under its installed name.

Each error is reduced to ``path: [code]`` (no line number, so unrelated edits do not move it,
and no message, whose wording depends on how the third-party stubs resolve) and the counts are
compared with ``scripts/mypy-baseline.txt``, the errors that were there when the check was
added. More errors of a code in a file than the baseline holds fail (exit 1), with that
file's messages printed; fewer are reported, and ``--update`` rewrites the baseline.

Usage: ``python scripts/typecheck.py [--update]`` (in CI: ``.ci/run``).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "scripts" / "mypy-baseline.txt"
MAPPED = ("plants", "analysis", "fmus")
_ERROR = re.compile(r"^(?P<path>[^:]+):\d+: error: (?P<message>.*?)\s+\[(?P<code>[a-z-]+)\]$")


def _layout(tmp: Path) -> None:
    """The installed package as symbolic links under ``tmp/nnpid_cosim``."""
    package = tmp / "nnpid_cosim"
    package.mkdir()
    for entry in (ROOT / "nnpid_cosim").iterdir():
        if entry.name != "__pycache__":
            os.symlink(entry, package / entry.name)
    for name in MAPPED:
        os.symlink(ROOT / name, package / name)


def errors() -> tuple[collections.Counter[str], list[str]]:
    """The mypy errors of the package: ``path: [code]`` counts, and the full lines."""
    with tempfile.TemporaryDirectory(prefix="nnpid-typecheck-") as tmp:
        _layout(Path(tmp))
        command = [
            sys.executable, "-m", "mypy", "-p", "nnpid_cosim",
            "--ignore-missing-imports", "--exclude", "nnpid_cosim/fmus/build",
            "--cache-dir", str(ROOT / ".mypy_cache"), "--no-error-summary",
        ]  # fmt: skip
        done = subprocess.run(command, cwd=tmp, capture_output=True, text=True)
    if done.returncode not in (0, 1):
        sys.exit(f"mypy failed to run (exit {done.returncode}):\n{done.stdout}{done.stderr}")
    found: collections.Counter[str] = collections.Counter()
    lines = [line for line in done.stdout.splitlines() if ": error:" in line]
    for line in lines:
        match = _ERROR.match(line)
        found[f"{match['path']}: [{match['code']}]" if match else line] += 1
    return found, lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--update", action="store_true", help="rewrite the baseline")
    args = parser.parse_args(argv)
    found, lines = errors()
    if args.update:
        BASELINE.write_text("".join(f"{e}\n" for e in sorted(found.elements())))
        print(f"typecheck: baseline written, {sum(found.values())} errors")
        return 0
    baseline = collections.Counter(BASELINE.read_text().splitlines())
    new = found - baseline
    gone = baseline - found
    for error in sorted(gone.elements()):
        print(f"fixed (run --update to drop it from the baseline): {error}")
    for key in sorted(new):
        path = key.split(":", 1)[0]
        print(f"new type error ({new[key]} more than the baseline): {key}")
        for line in lines:
            if line.startswith(path + ":") and f"[{key.rsplit('[', 1)[1]}" in line:
                print(f"    {line}")
    print(
        f"typecheck: {sum(found.values())} errors, {sum(baseline.values())} in the baseline, "
        f"{sum(new.values())} new, {sum(gone.values())} fixed"
    )
    return 1 if new else 0


if __name__ == "__main__":
    sys.exit(main())
