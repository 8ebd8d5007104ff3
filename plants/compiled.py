"""Run a CasADi function as compiled C, called through ctypes with no per-call conversion.

CasADi's virtual machine spends about 300 us on one Radau step of the arm and a call
through ``casadi.external`` about 70 us, mostly converting arguments. Here the function is
code-generated once, compiled with the system C compiler into a cache folder (keyed by a
hash of the generated source, so a changed model recompiles), loaded with :mod:`ctypes`,
and called with pointers into preallocated numpy buffers.

Cache folder: ``$NNPID_COSIM_CACHE`` if set, else ``~/.cache/nnpid-cosim``. Several
processes may share it (the workers of a sweep): a library is compiled in a temporary
folder beside its final name and renamed into place (atomic, so no process ever loads half
a file), and an exclusive lock on ``<library>.lock`` makes a process that needs a library
another one is compiling wait for it instead of compiling it a second time. Each library
has its size and SHA-256 in ``<library>.sha256``, checked (with the ELF checks of
:mod:`nnpid_cosim.plants.sharedlib`) before it is loaded: a truncated, garbage or replaced
entry is rebuilt once, with a :class:`CacheWarning`, never loaded. A cache path that is
not a writable folder falls back to a temporary cache, with a warning.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from nnpid_cosim.errors import NnpidCosimError

__all__ = [
    "CacheWarning",
    "CompiledFunction",
    "VirtualMachineFunction",
    "CompilerNotFoundError",
    "cache_dir",
    "compile_function",
    "compile_source",
    "generate_source",
]


class CompilerNotFoundError(NnpidCosimError, RuntimeError):
    """No C compiler (``$CC``, gcc or cc) is on the PATH."""


#: accepted optimisation flags of :class:`CompiledFunction`
_OPTIMIZATIONS = ("-O0", "-O1", "-O2", "-O3")

#: flags added to every optimisation level: CasADi's helpers (``casadi_sq``, ``casadi_fmax``,
#: the per-joint subfunctions of a law) are global symbols, which in a shared library the
#: compiler may neither inline nor call directly unless told that they cannot be interposed;
#: the arithmetic is the same (no fast-math, no FMA on x86-64), the NNPID-AC law 30 % faster
_COMMON_FLAGS = ("-fno-semantic-interposition",)


def cache_dir() -> Path:
    """The folder compiled functions are cached in (created on demand).

    ``$NNPID_COSIM_CACHE`` if set, else ``~/.cache/nnpid-cosim``. A path that is not a
    folder (a file), or a folder this process cannot write, is replaced by a fresh
    temporary cache for the life of the process, with a :class:`CacheWarning` naming both.
    """
    root = os.environ.get("NNPID_COSIM_CACHE") or Path.home() / ".cache" / "nnpid-cosim"
    return _usable_cache(str(root))


class CacheWarning(NnpidCosimError, UserWarning):
    """The compiled-code cache was replaced by a temporary one, or an entry was rebuilt.

    A project warning: the command line prints it as one ``nnpid-cosim: note: ...`` line."""


@functools.cache
def _usable_cache(root: str) -> Path:
    """``root`` if it is (or can be made) a writable folder, else one temporary folder per
    process and ``root`` (removed at exit), with a warning."""
    path = Path(root)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-")  # noqa: SIM115
        probe.close()
        return path
    except OSError as exc:
        why = (
            "is not a folder"
            if path.exists() and not path.is_dir()
            else f"cannot be written ({exc.strerror or exc})"
        )
        fallback = Path(tempfile.mkdtemp(prefix="nnpid-cosim-cache-"))
        atexit.register(shutil.rmtree, fallback, True)
        warnings.warn(
            f"the compiled-code cache {path} {why}; using the temporary cache {fallback} "
            "for this process (compiled code is rebuilt on each run: set NNPID_COSIM_CACHE "
            "to a writable folder)",
            CacheWarning,
            stacklevel=3,
        )
        return fallback


def _compiler() -> str:
    for candidate in (os.environ.get("CC"), "gcc", "cc"):
        if candidate and shutil.which(candidate):
            return candidate
    raise CompilerNotFoundError(
        "no C compiler found (tried $CC, gcc, cc); install gcc or use backend='casadi'"
    )


class CompiledFunction:
    """A CasADi function compiled to C and called through ctypes.

    Parameters
    ----------
    function : casadi.Function
        Any function with dense inputs and outputs.
    directory : path-like, optional
        Cache folder; default :func:`cache_dir`.
    expand : bool
        Expand an MX function to SX before generating code (default True, the plant's
        choice). A controller law keeps its MX wrapper around a per-joint SX function
        (``expand=False``): the C is about 3x smaller, compiles 5x faster and runs as fast.
    optimization : str
        The compiler's optimisation flag. Default ``"-O1"``: for the arm's 30k-instruction
        step that halves the compile time of ``-O2`` (6 s against 10 s) at the same speed
        within a few percent; the controllers use ``"-O2"`` (13-15 % faster for them).
        No ``-march=native``: fused multiply-adds would make results machine-dependent.
        ``-fno-semantic-interposition`` is always added (see ``_COMMON_FLAGS``).

    Notes
    -----
    ``__call__`` takes one array per input (copied into the input buffers) and returns
    views of the output buffers, which the next call overwrites: copy what you keep. An
    instance is not thread-safe; :meth:`clone` gives another set of buffers on the same
    library.
    """

    def __init__(
        self,
        function: ca.Function,
        directory: str | os.PathLike | None = None,
        *,
        expand: bool = True,
        optimization: str = "-O1",
    ):
        if optimization not in _OPTIMIZATIONS:
            raise ValueError(
                f"optimization must be one of {', '.join(_OPTIMIZATIONS)}, got {optimization!r}"
            )
        if expand and function.is_a("MXFunction"):
            function = function.expand()
        self.name = function.name()
        self.n_in, self.n_out = function.n_in(), function.n_out()
        for kind, count, sparsity in (
            ("input", self.n_in, function.sparsity_in),
            ("output", self.n_out, function.sparsity_out),
        ):
            for k in range(count):
                if not sparsity(k).is_dense():
                    raise ValueError(f"{self.name}: {kind} {k} is sparse; only dense supported")
        source = self._generate(function)
        self.source = source
        # the key is the compiler flags and the source
        key = f"{' '.join((optimization, *_COMMON_FLAGS))}\n{source}"
        digest = hashlib.sha256(key.encode()).hexdigest()[:16]
        folder = Path(directory) if directory is not None else cache_dir()
        library = folder / f"{self.name}_{digest}.so"
        _build_once(source, library, optimization)
        self.library_path = library
        self._lib = ctypes.CDLL(str(library))
        self._function = function
        self._bind(function)

    def clone(self) -> CompiledFunction:
        """The same loaded library with buffers of its own.

        Each caller that may run concurrently with another (a thread, another plant
        stepping in between) needs its own buffers; generating and loading the library is
        what is expensive, and that is shared.
        """
        twin = object.__new__(CompiledFunction)
        twin.name, twin.n_in, twin.n_out = self.name, self.n_in, self.n_out
        twin.library_path, twin._lib, twin._function = self.library_path, self._lib, self._function
        twin.source = self.source
        twin._bind(self._function)
        return twin

    @staticmethod
    def _generate(function: ca.Function) -> str:
        with tempfile.TemporaryDirectory() as tmp:
            generator = ca.CodeGenerator("f.c", {"casadi_int": "long long", "with_header": False})
            generator.add(function)
            generator.generate(tmp + os.sep)
            return Path(tmp, "f.c").read_text()

    @staticmethod
    def _compile(
        source: str, library: Path, optimization: str = "-O1", libraries: tuple[Path, ...] = ()
    ) -> None:
        compiler = _compiler()
        library.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
            c_file = Path(tmp, "f.c")
            c_file.write_text(source)
            so_file = Path(tmp, library.name)
            command = [compiler, optimization, *_COMMON_FLAGS, "-fPIC", "-shared", str(c_file)]
            # linked by absolute path (they have no soname): the loader finds them there
            command += [str(Path(lib).resolve()) for lib in libraries]
            command += ["-o", str(so_file)]
            result = subprocess.run(command, capture_output=True, text=True)
            if result.returncode != 0 and "semantic-interposition" in result.stderr:
                # a compiler without the flag: the same code, only slower
                command = [c for c in command if c not in _COMMON_FLAGS]
                result = subprocess.run(command, capture_output=True, text=True)
            if result.returncode != 0:
                raise RuntimeError(f"compiling {library.name} failed:\n{result.stderr[-2000:]}")
            os.replace(so_file, library)  # atomic: concurrent builders cannot see half a file

    def _bind(self, function: ca.Function) -> None:
        entry = getattr(self._lib, self.name)
        entry.restype = ctypes.c_int
        work = getattr(self._lib, f"{self.name}_work")
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work(*(ctypes.byref(s) for s in sizes))
        sz_arg, sz_res, sz_iw, sz_w = (max(int(s.value), 1) for s in sizes)
        # the inputs are consecutive views of one array: a caller can check them all at once
        sizes_in = [function.nnz_in(k) for k in range(self.n_in)]
        self.input_block = np.zeros(max(sum(sizes_in), 1))
        offsets = np.cumsum([0, *sizes_in])
        self._inputs = [self.input_block[offsets[k] : offsets[k + 1]] for k in range(self.n_in)]
        self._outputs = [np.zeros(function.nnz_out(k)) for k in range(self.n_out)]
        ptr = ctypes.POINTER(ctypes.c_double)
        self._arg = (ptr * sz_arg)(*(a.ctypes.data_as(ptr) for a in self._inputs))
        self._res = (ptr * sz_res)(*(r.ctypes.data_as(ptr) for r in self._outputs))
        self._iw = (ctypes.c_longlong * sz_iw)()
        self._w = (ctypes.c_double * sz_w)()
        self._entry = entry

    @property
    def inputs(self) -> list[np.ndarray]:
        """The input buffers (write into them, then :meth:`evaluate`)."""
        return self._inputs

    def evaluate(self) -> list[np.ndarray]:
        """Run the function on the current input buffers; returns the output buffers."""
        status = self._entry(self._arg, self._res, self._iw, self._w, 0)
        if status != 0:
            raise RuntimeError(f"{self.name} returned status {status}")
        return self._outputs

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        if len(args) != self.n_in:
            raise TypeError(f"{self.name} takes {self.n_in} inputs, got {len(args)}")
        for buffer, value in zip(self._inputs, args, strict=True):
            buffer[:] = np.asarray(value, dtype=float).reshape(-1)
        status = self._entry(self._arg, self._res, self._iw, self._w, 0)
        if status != 0:
            raise RuntimeError(f"{self.name} returned status {status}")
        return self._outputs


class VirtualMachineFunction:
    """The interface of :class:`CompiledFunction`, run by CasADi's virtual machine.

    The fallback when no C compiler is found: the same function and the same buffers,
    evaluated by ``casadi.Function.call`` (10-100x slower than compiled C, bit-for-bit the
    same arithmetic up to the compiler's reassociation, i.e. to round-off).

    Parameters
    ----------
    function : casadi.Function
        Any function with dense inputs and outputs.
    """

    library_path = None
    source = None

    def __init__(self, function: ca.Function) -> None:
        self.name = function.name()
        self.n_in, self.n_out = function.n_in(), function.n_out()
        self._function = function
        self._bind()

    def _bind(self) -> None:
        function = self._function
        sizes_in = [function.nnz_in(k) for k in range(self.n_in)]
        self.input_block = np.zeros(max(sum(sizes_in), 1))
        offsets = np.cumsum([0, *sizes_in])
        self._inputs = [self.input_block[offsets[k] : offsets[k + 1]] for k in range(self.n_in)]
        self._outputs = [np.zeros(function.nnz_out(k)) for k in range(self.n_out)]

    def clone(self) -> VirtualMachineFunction:
        """The same function with buffers of its own."""
        return VirtualMachineFunction(self._function)

    @property
    def inputs(self) -> list[np.ndarray]:
        """The input buffers (write into them, then :meth:`evaluate`)."""
        return self._inputs

    def evaluate(self) -> list[np.ndarray]:
        """Run the function on the current input buffers; returns the output buffers."""
        results = self._function.call([ca.DM(a) for a in self._inputs])
        for buffer, value in zip(self._outputs, results, strict=True):
            buffer[:] = np.asarray(value, dtype=float).reshape(-1, order="F")
        return self._outputs

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        if len(args) != self.n_in:
            raise TypeError(f"{self.name} takes {self.n_in} inputs, got {len(args)}")
        for buffer, value in zip(self._inputs, args, strict=True):
            buffer[:] = np.asarray(value, dtype=float).reshape(-1)
        return self.evaluate()


@contextlib.contextmanager
def _exclusive(path: Path):
    """An exclusive ``flock`` on ``path`` (created) while the block runs; no lock where
    there is no ``fcntl`` (not POSIX) or the file system refuses one."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a+b") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX)
        except OSError:  # pragma: no cover - a file system without locks: rename still atomic
            yield
            return
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _record_path(library: Path) -> Path:
    """The size and SHA-256 record of a cache entry: ``<library>.sha256``."""
    return library.with_name(library.name + ".sha256")


def _digest(library: Path) -> str:
    sha = hashlib.sha256()
    with library.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            sha.update(chunk)
    return f"{library.stat().st_size} {sha.hexdigest()}"


def _entry_problem(library: Path) -> str | None:
    """Why the cache entry ``library`` must not be loaded, or None when it is sound: it is
    missing (``"missing"``), has no record, does not match its record (size and SHA-256),
    or fails the shared-library check (:mod:`nnpid_cosim.plants.sharedlib`)."""
    from .sharedlib import SharedLibraryError, check_shared_library

    if not library.exists():
        return "missing"
    record = _record_path(library)
    try:
        expected = record.read_text().strip()
    except OSError:
        return f"has no size and SHA-256 record ({record.name})"
    try:
        actual = _digest(library)
        check_shared_library(library)
    except SharedLibraryError as exc:
        return str(exc).replace(f"shared library {library} is refused: ", "")
    except OSError as exc:
        return f"cannot be read ({exc})"
    if actual != expected:
        return f"does not match its record (size and SHA-256: {actual}, recorded {expected})"
    return None


def _build_once(
    source: str, library: Path, optimization: str, libraries: tuple[Path, ...] = ()
) -> None:
    """Compile ``source`` into ``library`` unless a sound entry is there, once across
    processes.

    An entry is sound when its size and SHA-256 match its record ``<library>.sha256``
    (written beside it after each compile) and it passes the shared-library check; one
    that is not (truncated, garbage, replaced, from an older version without a record) is
    rebuilt once, with a :class:`CacheWarning` naming the file and the reason (silently for
    an entry without a record, which older versions wrote). The check
    is repeated under the lock ``<library>.lock``: of two processes missing the same
    library, one compiles it and the other, blocked on the lock meanwhile, finds it. The
    write itself is atomic (:meth:`CompiledFunction._compile`: a temporary file renamed),
    so a process that does not take the lock never sees half a library either.
    """
    if _entry_problem(library) is None:
        return
    library.parent.mkdir(parents=True, exist_ok=True)
    with _exclusive(library.with_name(library.name + ".lock")):
        problem = _entry_problem(library)
        if problem is None:
            return
        if problem != "missing" and not problem.startswith("has no size"):
            # an entry of an older version (no record) is rebuilt without a note
            warnings.warn(
                f"compiled-code cache: {library} {problem}; rebuilding it", CacheWarning,
                stacklevel=3,
            )  # fmt: skip
        CompiledFunction._compile(source, library, optimization, libraries)
        record = _record_path(library)
        partial = record.with_name(f".{record.name}.{os.getpid()}.partial")
        partial.write_text(_digest(library) + "\n")
        os.replace(partial, record)
        problem = _entry_problem(library)
        if problem is not None:  # pragma: no cover - the compiler wrote a bad library
            raise RuntimeError(f"compiled-code cache: {library} {problem} right after compiling it")


def generate_source(function: ca.Function) -> str:
    """The C source CasADi generates for ``function`` (and the functions it calls)."""
    return CompiledFunction._generate(function)


def compile_source(
    source: str,
    name: str,
    directory: str | os.PathLike | None = None,
    *,
    optimization: str = "-O1",
    libraries: Sequence[str | os.PathLike] = (),
) -> Path:
    """Compile C ``source`` into a shared library cached by the hash of the source and flags.

    The library is ``<directory>/<name>_<hash>.so`` (default :func:`cache_dir`), built with
    the flags of :class:`CompiledFunction` on a miss and reused otherwise; load it with
    :mod:`ctypes`. Raises :class:`CompilerNotFoundError` without a C compiler and
    RuntimeError with the compiler's message when compiling fails.

    ``libraries`` are shared libraries the source calls into (functions it declares
    ``extern``, such as the cached libraries of :class:`CompiledFunction`): they are linked
    by their absolute paths, which enter the hash, so a library rebuilt under a new name
    (its own source changed) gives a new library here too.
    """
    if optimization not in _OPTIMIZATIONS:
        raise ValueError(
            f"optimization must be one of {', '.join(_OPTIMIZATIONS)}, got {optimization!r}"
        )
    linked = tuple(Path(lib).resolve() for lib in libraries)
    for lib in linked:
        if not lib.is_file():
            raise FileNotFoundError(f"compile_source: the library to link {lib} does not exist")
    key = f"{' '.join((optimization, *_COMMON_FLAGS))}\n{source}"
    if linked:
        key += "\n/* linked: " + " ".join(str(lib) for lib in linked) + " */"
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    folder = Path(directory) if directory is not None else cache_dir()
    library = folder / f"{name}_{digest}.so"
    _build_once(source, library, optimization, linked)
    return library


def compile_function(
    function: ca.Function,
    directory: str | os.PathLike | None = None,
    *,
    expand: bool = True,
    optimization: str = "-O1",
    fallback: bool = True,
) -> CompiledFunction | VirtualMachineFunction:
    """:class:`CompiledFunction`, or with no C compiler the :class:`VirtualMachineFunction`.

    Parameters
    ----------
    function, directory, expand, optimization
        As for :class:`CompiledFunction`.
    fallback : bool
        With no compiler, return the virtual-machine runner (True, default) or raise
        :class:`CompilerNotFoundError` (False).
    """
    try:
        return CompiledFunction(function, directory, expand=expand, optimization=optimization)
    except CompilerNotFoundError:
        if not fallback:
            raise
        return VirtualMachineFunction(function)
