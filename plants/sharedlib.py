"""Check a shared library before it is loaded: a bad one is refused, never mapped.

``dlopen`` of a truncated library maps pages that the file does not have, and the first
touch of one kills the process with SIGBUS: no exception, no message, in a sweep the whole
campaign. A library built for another CPU is reported by the loader as "No such file or
directory". :func:`check_shared_library` reads the ELF header (and the program and section
header tables) and refuses, naming the file and the reason:

- not an ELF file (``\\x7fELF`` magic missing; empty);
- another class (32-bit against this 64-bit process) or byte order;
- another machine ("built for aarch64, this process is x86-64");
- not a shared object (an executable or an object file);
- truncated: the file is shorter than what its program headers map or its section
  headers need (``e_shoff + e_shnum * e_shentsize``, each section's ``sh_offset +
  sh_size``).

On systems whose libraries are not ELF (macOS, Windows) only the existence of the file is
checked.
"""

from __future__ import annotations

import functools
import os
import struct
import sys
from pathlib import Path

from nnpid_cosim.errors import NnpidCosimError

__all__ = ["SharedLibraryError", "check_shared_library", "elf_machine_name"]

_MAGIC = b"\x7fELF"
#: e_machine values of the common CPUs (the ELF specification's names)
_MACHINES = {
    3: "x86 (i386)",
    8: "mips",
    20: "powerpc",
    21: "powerpc64",
    22: "s390",
    40: "arm (32-bit)",
    62: "x86-64",
    183: "aarch64",
    243: "riscv",
    258: "loongarch",
}
_ET_DYN = 3
_SHT_NOBITS = 8
_PT_LOAD = 1


class SharedLibraryError(NnpidCosimError, OSError):
    """A shared library that must not be loaded (the message names the file and why)."""


def elf_machine_name(machine: int) -> str:
    """The CPU of an ELF ``e_machine`` value (``62`` -> ``"x86-64"``)."""
    return _MACHINES.get(machine, f"machine {machine}")


@functools.lru_cache(maxsize=1)
def _this_process() -> tuple[int, int, int] | None:
    """(class, byte order, machine) of the running interpreter's ELF file, or None."""
    for candidate in ("/proc/self/exe", sys.executable):
        try:
            with open(candidate, "rb") as fh:
                head = fh.read(20)
        except OSError:
            continue
        if len(head) == 20 and head[:4] == _MAGIC:
            order = "<" if head[5] == 1 else ">"
            return head[4], head[5], struct.unpack(order + "H", head[18:20])[0]
    return None


def _describe(elf_class: int, data: int, machine: int) -> str:
    bits = {1: "32-bit", 2: "64-bit"}.get(elf_class, f"class {elf_class}")
    order = {1: "little-endian", 2: "big-endian"}.get(data, f"byte order {data}")
    return f"{elf_machine_name(machine)}, {bits}, {order}"


def _needed_size(head: bytes, fh, size: int) -> tuple[int, str]:
    """The bytes the headers of an ELF file need, and what needs the most."""
    order = "<" if head[5] == 1 else ">"
    if head[4] == 2:
        phoff, shoff = struct.unpack(order + "QQ", head[32:48])
        phentsize, phnum, shentsize, shnum = struct.unpack(order + "HHHH", head[54:62])
        ph_fmt, sh_fmt = order + "IIQQQQ", order + "IIQQQQ"
    else:
        phoff, shoff = struct.unpack(order + "II", head[28:36])
        phentsize, phnum, shentsize, shnum = struct.unpack(order + "HHHH", head[42:50])
        ph_fmt, sh_fmt = order + "IIIIII", order + "IIIIII"
    needs = [(phoff + phnum * phentsize, "its program headers"),
             (shoff + shnum * shentsize, "its section headers")]  # fmt: skip
    if needs[0][0] <= size and phentsize >= struct.calcsize(ph_fmt):
        fh.seek(phoff)
        table = fh.read(phnum * phentsize)
        for k in range(phnum):
            entry = struct.unpack_from(ph_fmt, table, k * phentsize)
            if entry[0] != _PT_LOAD:
                continue
            # 64-bit: type, flags, offset, vaddr, paddr, filesz; 32-bit: type, offset, vaddr,
            # paddr, filesz, memsz
            offset, filesz = (entry[2], entry[5]) if head[4] == 2 else (entry[1], entry[4])
            needs.append((offset + filesz, f"its loadable segment {k}"))
    if needs[1][0] <= size and shentsize >= struct.calcsize(sh_fmt):
        fh.seek(shoff)
        table = fh.read(shnum * shentsize)
        for k in range(shnum):
            entry = struct.unpack_from(sh_fmt, table, k * shentsize)
            # name, type, flags, addr, offset, size (64-bit and 32-bit alike, widths differ)
            if entry[1] != _SHT_NOBITS:
                needs.append((entry[4] + entry[5], f"its section {k}"))
    return max(needs)


def check_shared_library(path: str | os.PathLike[str]) -> Path:
    """Refuse a file that is not a shared library this process can load; return its path.

    Parameters
    ----------
    path : path-like
        The library (``.so``).

    Raises
    ------
    SharedLibraryError
        Naming the file and the reason: missing, empty, not ELF, another class, byte order
        or machine than this process, not a shared object, or truncated (with the size the
        headers need and the size of the file, in bytes).
    """
    path = Path(path)
    if not path.is_file():
        raise SharedLibraryError(f"shared library {path} does not exist (or is not a file)")
    size = path.stat().st_size
    process = _this_process()
    if process is None:  # not an ELF system: the loader's own checks apply
        return path
    with path.open("rb") as fh:
        head = fh.read(64)
        if size == 0:
            raise SharedLibraryError(f"shared library {path} is refused: it is empty (0 bytes)")
        if head[:4] != _MAGIC:
            raise SharedLibraryError(
                f"shared library {path} is refused: it is not an ELF file (it starts with "
                f"{head[:4]!r}, not {_MAGIC!r})"
            )
        if len(head) < 64 or head[4] not in (1, 2) or head[5] not in (1, 2):
            raise SharedLibraryError(
                f"shared library {path} is refused: truncated: its ELF header is cut short "
                f"or invalid ({size} bytes)"
            )
        order = "<" if head[5] == 1 else ">"
        e_type, machine = struct.unpack(order + "HH", head[16:20])
        mine = _describe(*process)
        theirs = _describe(head[4], head[5], machine)
        if (head[4], head[5], machine) != process:
            raise SharedLibraryError(
                f"shared library {path} is refused: it is built for {theirs}; this process "
                f"is {mine}"
            )
        if e_type != _ET_DYN:
            kinds = {1: "a relocatable object file", 2: "an executable", 4: "a core dump"}
            kind = kinds.get(e_type, f"ELF type {e_type}")
            raise SharedLibraryError(
                f"shared library {path} is refused: it is {kind}, not a shared object"
            )
        needed, what = _needed_size(head, fh, size)
    if needed > size:
        raise SharedLibraryError(
            f"shared library {path} is refused: truncated: {what} reach byte {needed}, the "
            f"file has {size} bytes"
        )
    return path
