"""Shared libraries checked before any dlopen: a truncated, foreign or garbage library in an
FMU or in the compiled-code cache is refused (FMU) or rebuilt (cache), never loaded (which
would end the process with SIGBUS or a loader message that names the wrong problem).
"""

from __future__ import annotations

import os
import re
import warnings
import zipfile

import casadi as ca
import numpy as np
import pytest

from nnpid_cosim.blocks.fmu import FMUBlock, FMUError
from nnpid_cosim.plants import compiled
from nnpid_cosim.plants.compiled import CacheWarning, CompiledFunction
from nnpid_cosim.plants.sharedlib import SharedLibraryError, check_shared_library

BINARY = "binaries/linux64/RobotArm4.so"


def _a_library():
    """A shared library every CPython has: the _ctypes extension module."""
    import _ctypes

    return _ctypes.__file__


def _patched(data: bytes, offset: int, new: bytes) -> bytes:
    return data[:offset] + new + data[offset + len(new) :]


def test_the_checks_name_the_file_and_the_reason(tmp_path):
    good = _a_library()
    assert check_shared_library(good) == __import__("pathlib").Path(good)
    data = open(good, "rb").read()
    cases = {
        "empty": (b"", r"it is empty \(0 bytes\)"),
        "garbage": (b"hello" * 100, r"it is not an ELF file \(it starts with b'hell'"),
        "aarch64": (_patched(data, 18, b"\xb7\x00"), "it is built for aarch64, 64-bit, "
                    "little-endian; this process is x86-64, 64-bit, little-endian"),
        "32-bit": (_patched(data, 4, b"\x01"), r"it is built for x86-64, 32-bit"),
        "exec": (_patched(data, 16, b"\x02\x00"), "it is an executable, not a shared object"),
        "1 KB": (data[:1024], rf"truncated: its section headers reach byte {len(data)}, the "
                 "file has 1024 bytes"),
        "half": (data[: len(data) // 2], rf"truncated: .* the file has {len(data) // 2} bytes"),
    }  # fmt: skip
    for name, (content, reason) in cases.items():
        path = tmp_path / f"{name.replace(' ', '')}.so"
        path.write_bytes(content)
        with pytest.raises(
            SharedLibraryError, match=rf"shared library {path} is refused: {reason}"
        ):
            check_shared_library(path)
    with pytest.raises(SharedLibraryError, match="does not exist"):
        check_shared_library(tmp_path / "none.so")


def _with_binary(fmu, out, data: bytes):
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, data if info.filename == BINARY else src.read(info))
    return out


def test_an_fmu_with_a_truncated_or_foreign_binary_is_refused_before_loading(
    robot_arm_fmu, tmp_path
):
    with zipfile.ZipFile(robot_arm_fmu) as z:
        data = z.read(BINARY)
    cases = {
        "kb": (data[:1024], f"truncated: its section headers reach byte {len(data)}, the file "
               "has 1024 bytes"),
        "half": (data[: len(data) // 2], f"truncated: its section headers reach byte "
                 f"{len(data)}, the file has {len(data) // 2} bytes"),
        "arm": (_patched(data, 18, b"\xb7\x00"), "it is built for aarch64, 64-bit, "
                "little-endian; this process is x86-64, 64-bit, little-endian"),
    }  # fmt: skip
    for name, (content, reason) in cases.items():
        fmu = _with_binary(robot_arm_fmu, tmp_path / f"{name}.fmu", content)
        with pytest.raises(FMUError, match=rf"FMUBlock: {name}.fmu: its shared library "
                           rf"{re.escape(BINARY)} is refused: {re.escape(reason)}$"):  # fmt: skip
            FMUBlock(fmu)


def _square():
    x = ca.SX.sym("x", 3)
    return ca.Function("hostile_square", [x], [x * x + 1])


def test_a_corrupt_cache_entry_is_rebuilt_once_with_a_note(tmp_path):
    first = CompiledFunction(_square(), tmp_path)
    library = first.library_path
    record = library.with_name(library.name + ".sha256")
    size, digest = record.read_text().split()
    assert int(size) == library.stat().st_size and len(digest) == 64
    good = library.read_bytes()
    wrong = open(_a_library(), "rb").read()  # a sound library, but not this entry
    cases = {
        "empty": (b"", "it is empty"),
        "1 KB": (good[:1024], "truncated: its section headers reach byte"),
        "garbage": (b"\0" * len(good), "it is not an ELF file"),
        "wrong": (wrong, "does not match its record (size and SHA-256:"),
    }
    for name, (content, reason) in cases.items():
        _replace(library, content)
        with pytest.warns(CacheWarning, match=rf"compiled-code cache: {re.escape(str(library))} "
                          rf"{re.escape(reason)}.*; rebuilding it"):  # fmt: skip
            again = CompiledFunction(_square(), tmp_path)
        assert again(np.array([1.0, 2.0, 3.0]))[0].tolist() == [2.0, 5.0, 10.0], name
        assert library.read_bytes() == good or _entry_sound(library)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # rebuilt once: the next load is quiet
            CompiledFunction(_square(), tmp_path)


def _replace(library, content: bytes) -> None:
    """Put ``content`` at ``library``'s path as a new file: this process has the library
    mapped, and writing into a mapped file (truncating it) would kill the process."""
    tmp = library.with_name("replacement.tmp")
    tmp.write_bytes(content)
    os.replace(tmp, library)


def _entry_sound(library) -> bool:
    return compiled._entry_problem(library) is None


def test_an_entry_without_a_record_is_rebuilt_quietly(tmp_path):
    library = CompiledFunction(_square(), tmp_path).library_path
    library.with_name(library.name + ".sha256").unlink()
    _replace(library, open(_a_library(), "rb").read())  # an older version's entry, or wrong
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = CompiledFunction(_square(), tmp_path)
    assert again(np.ones(3))[0].tolist() == [2.0, 2.0, 2.0] and _entry_sound(library)


def test_a_cache_path_that_is_not_a_writable_folder_falls_back_with_a_warning(
    tmp_path, monkeypatch
):
    a_file = tmp_path / "cache"
    a_file.write_text("not a folder")
    for root, why in ((a_file, "is not a folder"), (a_file / "sub", "cannot be written")):
        monkeypatch.setenv("NNPID_COSIM_CACHE", str(root))
        compiled._usable_cache.cache_clear()
        message = rf"the compiled-code cache {re.escape(str(root))} {why}.*; using the temporary"
        with pytest.warns(CacheWarning, match=message + r" cache (\S+) for this process"):
            folder = compiled.cache_dir()
        assert folder.is_dir() and folder != root
        assert compiled.cache_dir() == folder  # one fallback per process, warned once
    compiled._usable_cache.cache_clear()
    assert a_file.read_text() == "not a folder"
