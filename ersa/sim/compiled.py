"""C code generation of CasADi functions, compiled once and cached on disk.

A function is generated as C by CasADi's ``CodeGenerator``, compiled by the system's C
compiler into a shared library named by a hash of the generated source, and called
through ``ctypes`` on numpy buffers: no conversion between CasADi and numpy on the hot
path, and the GIL is released during the call, so threads run batches in parallel. The
same model and step compile once per machine, not per run or per process.

Without a compiler (or with ``ERSA_JIT=0``) the functions stay in CasADi's virtual
machine behind the same interface, with a one-line warning.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import signal
import stat
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ersa.errors import SolverError
from ersa.io import warn_once

_LOCK = threading.Lock()
_LOADED: dict[str, NativeFunction] = {}
_WARNED = False
FLAGS = ("-O2", "-fPIC", "-shared")
_REAL_P = ctypes.POINTER(ctypes.c_double)


def compiler() -> str | None:
    """The C compiler used for generated code (``$CC``, else cc or gcc), or None."""
    return _find_compiler(os.environ.get("CC"), os.environ.get("PATH", ""))


@functools.lru_cache(maxsize=8)
def _find_compiler(cc: str | None, path: str) -> str | None:
    for name in (cc, "cc", "gcc"):
        if name and shutil.which(name, path=path):
            return shutil.which(name, path=path)
    return None


def jit_enabled() -> bool:
    """Whether generated code is compiled: a compiler exists and ``ERSA_JIT`` is not 0."""
    return os.environ.get("ERSA_JIT", "1") != "0" and compiler() is not None


def jit_cache_dir() -> Path:
    from ersa.models.aerodata import cache_dir

    return cache_dir() / "jit"


def _warn_once(text: str) -> None:
    global _WARNED
    if not _WARNED:
        _WARNED = True
        print(f"ersa: warning: {text}", file=sys.stderr)


class VirtualFunction:
    """A CasADi function behind the interface of :class:`NativeFunction` (the fallback)."""

    native = False

    def __init__(self, function: ca.Function) -> None:
        self.function = function

    def __call__(self, *args: np.ndarray, out: list[np.ndarray] | None = None
                 ) -> list[np.ndarray]:
        results = self.function(*args)
        results = results if isinstance(results, tuple | list) else [results]
        results = [np.asarray(o, dtype=float) for o in results]
        if out is None:
            return results
        for buffer, value in zip(out, results, strict=True):
            buffer.T[...] = value
        return [buffer.T for buffer in out]


class NativeFunction:
    """A compiled CasADi function called through ``ctypes``.

    Inputs are numpy arrays of the function's (dense) input shapes; outputs are returned
    as new arrays of the output shapes. CasADi stores matrices column-major, so an
    (n, m) output is filled as the transpose of a C-ordered (m, n) array.
    """

    native = True

    def __init__(self, library: Path, function: ca.Function) -> None:
        lib = ctypes.CDLL(str(library))
        name = function.name()
        self._eval = getattr(lib, name)
        self._eval.restype = ctypes.c_int
        work = getattr(lib, f"{name}_work")
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sizes])
        self._sz_arg, self._sz_res, sz_iw, sz_w = (s.value for s in sizes)
        self._sz_iw, self._sz_w = sz_iw, sz_w
        self.shapes_in = [function.size_in(i) for i in range(function.n_in())]
        self.shapes_out = [function.size_out(i) for i in range(function.n_out())]
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise ValueError(f"input {i} of {name} is sparse")
        for i in range(function.n_out()):
            if not function.sparsity_out(i).is_dense():
                raise ValueError(f"output {i} of {name} is sparse")
        self.name = name
        self._local = threading.local()  # work vectors per thread

    def _work(self):
        local = self._local
        if not hasattr(local, "w"):
            local.iw = np.zeros(max(self._sz_iw, 1), dtype=np.int64)
            local.w = np.zeros(max(self._sz_w, 1))
            local.arg = (_REAL_P * max(self._sz_arg, 1))()
            local.res = (_REAL_P * max(self._sz_res, 1))()
        return local

    def __call__(self, *args: np.ndarray, out: list[np.ndarray] | None = None
                 ) -> list[np.ndarray]:
        """The outputs for inputs ``args``; ``out`` (optional) gives for each output the
        C-ordered (cols, rows) array to write it into, e.g. a slice of a larger array,
        which saves a copy (the returned arrays are then views of them)."""
        local = self._work()
        keep = []
        for i, (value, (rows, cols)) in enumerate(zip(args, self.shapes_in, strict=True)):
            array = np.asarray(value, dtype=float)
            if array.size == 1 and rows * cols > 1:  # a scalar is broadcast, as CasADi does
                array = np.full(rows * cols, float(array.ravel()[0]))
            elif array.size != rows * cols:
                raise ValueError(f"{self.name}: input {i} has {array.size} values, "
                                 f"expected {rows}x{cols}")
            # column-major data of an (rows, cols) matrix = C-ordered (cols, rows) array
            array = np.ascontiguousarray(array.reshape(rows, cols).T)
            keep.append(array)
            local.arg[i] = array.ctypes.data_as(_REAL_P)
        outputs = []
        for i, (rows, cols) in enumerate(self.shapes_out):
            buffer = np.empty((cols, rows)) if out is None else out[i]
            if buffer.shape != (cols, rows) or buffer.dtype != np.float64 \
                    or not buffer.flags.c_contiguous:
                raise ValueError(f"{self.name}: output buffer {i} must be C-ordered float "
                                 f"({cols}, {rows}), got {buffer.shape}")
            outputs.append(buffer)
            local.res[i] = buffer.ctypes.data_as(_REAL_P)
        status = self._eval(local.arg, local.res, local.iw.ctypes.data_as(
            ctypes.POINTER(ctypes.c_longlong)), local.w.ctypes.data_as(_REAL_P), 0)
        if status != 0:
            raise RuntimeError(f"{self.name} returned {status}")
        return [buffer.T for buffer in outputs]


def compile_function(function: ca.Function, compiled: bool = True
                     ) -> NativeFunction | VirtualFunction:
    """``function`` as compiled C, or in CasADi's virtual machine where no compiler is
    available (or ``compiled`` is False)."""
    if not compiled:
        return VirtualFunction(function)
    if not jit_enabled():
        if os.environ.get("ERSA_JIT", "1") != "0":
            _warn_once("no C compiler found: simulations run in CasADi's virtual machine")
        return VirtualFunction(function)
    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    generator.add(function)
    source = generator.dump()
    digest = hashlib.sha256((source + " ".join(FLAGS)).encode()).hexdigest()[:20]
    key = f"{function.name()}_{digest}"
    with _LOCK:
        if key not in _LOADED:
            _LOADED[key] = _load_verified(source, jit_cache_dir() / f"{key}.so",
                                          lambda path: NativeFunction(path, function),
                                          lambda: VirtualFunction(function))
        return _LOADED[key]


def _load_verified(source: str | tuple[str, ...], library: Path,
                   load: Callable[[Path], Any],
                   fallback: Callable[[], Any]) -> Any:
    """``load(library)`` of a cached library, rebuilt first when the entry is missing or
    damaged (truncated, another machine's, not a library), and rebuilt once more if loading
    fails: a broken cache entry must not fail every later run.

    A cache that cannot hold the library (a file or a read-only folder in its place, a full
    disk) only costs time: the library is built in a private folder of this process, and
    where nothing can be compiled at all, ``fallback()`` (CasADi's virtual machine) is
    used, with a one-line warning."""
    try:
        return _load_built(source, library, load)
    except (OSError, SolverError) as exc:
        reason = _reason(exc)
    try:
        private = _private_dir() / library.name
        function = _load_built(source, private, load)
        warn_once("jit-cache", f"the compiled-code cache {library.parent} is not usable "
                               f"({reason}); code is compiled for this run only")
        return function
    except (OSError, SolverError) as exc:
        both = reason if _reason(exc) == reason else f"{reason}; {_reason(exc)}"
        _warn_once(f"compiling generated code failed ({both}): this run uses CasADi's "
                   "virtual machine")
        return fallback()


def _load_built(source: str | tuple[str, ...], library: Path,
                load: Callable[[Path], Any]) -> Any:
    if not _intact(library):
        _build(source, library)
    try:
        return load(library)
    except (OSError, RuntimeError, AttributeError):  # dlopen's "wrong ELF class", casadi's
        _build(source, library)
        try:
            return load(library)
        except (RuntimeError, AttributeError) as exc:
            raise SolverError(f"loading {library} failed ({_reason(exc)})") from None


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc)
    where = getattr(exc, "filename", None)
    return " ".join(f"{where}: {text}".split() if where else text.split())[:300]


_PRIVATE: list[Path] = []


def _private_dir() -> Path:
    """A folder of this process's own for compiled code, removed at exit."""
    if not _PRIVATE:
        import atexit

        folder = Path(tempfile.mkdtemp(prefix="ersa-jit-"))
        atexit.register(shutil.rmtree, folder, True)
        _PRIVATE.append(folder)
    return _PRIVATE[0]


def _intact(library: Path) -> bool:
    """Whether ``library`` is a whole ELF shared object for this interpreter's machine:
    header, class, byte order and machine as the interpreter's own, and every program
    segment and the section table inside the file (a truncated file would fault)."""
    try:
        if not stat.S_ISREG(os.stat(library).st_mode):  # a FIFO would block the open
            return False
        with open(library, "rb") as handle:
            header = handle.read(64)
            size = os.fstat(handle.fileno()).st_size
            if len(header) < 64 or header[:4] != b"\x7fELF" or header[:6] != _own_ident():
                return False
            order = "<" if header[5] == 1 else ">"
            if header[4] != 2:  # 32-bit objects: let dlopen judge (it rejects the wrong class)
                return True
            machine, = struct.unpack_from(order + "H", header, 18)
            ph_off, sh_off = struct.unpack_from(order + "QQ", header, 32)
            ph_size, ph_num, sh_size, sh_num = struct.unpack_from(order + "HHHH", header, 54)
            own = _own_machine()
            if (own >= 0 and machine != own) or sh_off + sh_size * sh_num > size \
                    or ph_off + ph_size * ph_num > size:
                return False
            handle.seek(ph_off)
            table = handle.read(ph_size * ph_num)
            for i in range(ph_num):
                offset, = struct.unpack_from(order + "Q", table, i * ph_size + 8)
                filesz, = struct.unpack_from(order + "Q", table, i * ph_size + 32)
                if offset + filesz > size:
                    return False
    except (OSError, struct.error):
        return False
    return True


@functools.lru_cache(maxsize=1)
def _own_header() -> bytes:
    try:
        with open(sys.executable, "rb") as handle:
            return handle.read(20)
    except OSError:
        return b""


def _own_ident() -> bytes:
    """ELF magic, class and byte order of the running interpreter."""
    header = _own_header()
    return header[:6] if header[:4] == b"\x7fELF" else b"\x7fELF" + bytes(
        [2 if sys.maxsize > 2**32 else 1, 1 if sys.byteorder == "little" else 2])


def _own_machine() -> int:
    header = _own_header()
    if header[:4] != b"\x7fELF" or len(header) < 20:
        return -1
    return struct.unpack_from("<H" if header[5] == 1 else ">H", header, 18)[0]


def _build(source: str | tuple[str, ...], library: Path) -> None:
    """Compile ``source`` into ``library`` through a private build folder beside it (named
    like :func:`ersa.io.temporary_name`, so a killed build's folder is removed later).

    A tuple of sources (translation units that share no external name: CasADi's
    generators of different names, each its own prefix for its helpers) is compiled one
    compiler per core at a time and linked into one library: an NLP's Hessian and
    constraint Jacobian compile side by side (:func:`compiled_nlpsol`)."""
    from ersa.io import remove_stale_temporaries, temporary_name

    library.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(library.parent / "build", "build")
    tmp = temporary_name(library.parent / "build", "build")
    tmp.mkdir()
    try:
        partial = Path(tmp) / library.name
        units = []
        for i, text in enumerate((source,) if isinstance(source, str) else source):
            units.append(Path(tmp) / f"generated_{i}.c")
            units[-1].write_text(text)
        if len(units) == 1:
            inputs = [str(units[0])]
        else:  # each unit to an object file, side by side, then one link
            compile_only = [flag for flag in FLAGS if flag != "-shared"]
            _compile([[compiler(), *compile_only, "-c", str(unit), "-o",
                       str(unit.with_suffix(".o"))] for unit in units], Path(tmp))
            inputs = [str(unit.with_suffix(".o")) for unit in units]
        _compile([[compiler(), *FLAGS, *inputs, "-o", str(partial), "-lm"]], Path(tmp))
        os.replace(partial, library)  # atomic: a concurrent process sees all or nothing
    finally:
        _remove_folder(Path(tmp))


def _remove_folder(folder: Path, seconds: float = 2.0) -> None:
    """Remove ``folder``, again while a compiler stopped a moment ago (its assembler ends
    after the driver) may still write a last file into it."""
    end = time.monotonic() + seconds
    while True:
        shutil.rmtree(folder, ignore_errors=True)
        if not folder.exists() or time.monotonic() > end:
            return
        time.sleep(0.02)


def _compile(commands: list[list[str]], folder: Path) -> None:
    """Run the compiler ``commands``, as many at once as there are cores, each one's
    messages in a file of ``folder``; on the first failure the others are stopped and a
    :class:`SolverError` names the compiler's first message."""
    pending = list(enumerate(commands))
    running: list[tuple[subprocess.Popen, Path]] = []
    failed = None
    try:
        while pending or running:
            while pending and len(running) < (os.cpu_count() or 1) and failed is None:
                i, command = pending.pop(0)
                log = folder / f"compiler_{i}.txt"
                with open(log, "w") as handle:  # a process group: the driver and its cc1, as
                    running.append((subprocess.Popen(command, stdout=handle, stderr=handle,
                                                     stdin=subprocess.DEVNULL,
                                                     process_group=0), log))
            done = [(p, log) for p, log in running if p.poll() is not None]
            for p, log in done:
                running.remove((p, log))
                if p.returncode != 0 and failed is None:
                    failed = " ".join(log.read_text(errors="replace").split())[:300] \
                        or f"exit {p.returncode}"
                    pending.clear()
            if failed is not None:
                break
            if not done:
                time.sleep(0.02)
    finally:
        for p, _ in running:  # a failure elsewhere, or an interrupt: no compiler left behind
            try:  # the driver's children too: an assembler went on writing into the folder
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()
    if failed is not None:
        raise SolverError(f"compiling generated code failed ({failed}); ERSA_JIT=0 runs "
                          "without a compiler")


def external_function(function: ca.Function, extra: tuple[ca.Function, ...] = ()
                      ) -> ca.Function:
    """``function`` (with ``extra``, e.g. its Jacobian) compiled and loaded back as a CasADi
    ``external``, for use inside CasADi (the CVODES right-hand side); ``function`` itself
    where nothing can be compiled."""
    if not jit_enabled():
        if os.environ.get("ERSA_JIT", "1") != "0":
            _warn_once("no C compiler found: simulations run in CasADi's virtual machine")
        return function
    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    for f in (function, *extra):
        generator.add(f)
    source = generator.dump()
    digest = hashlib.sha256((source + " ".join(FLAGS)).encode()).hexdigest()[:20]
    library = jit_cache_dir() / f"{function.name()}_{digest}.so"
    with _LOCK:
        return _load_verified(source, library,
                              lambda path: ca.external(function.name(), str(path)),
                              lambda: function)


_NLP_PARTS = (("nlp_hess_l",), ("nlp_jac_g",),
              ("nlp", "nlp_f", "nlp_g", "nlp_grad_f", "nlp_grad"))
"""The NLP's functions (``nlp`` the oracle) in the translation units that
:func:`compiled_nlpsol` compiles side by side: the bound's Hessian of the Lagrangian takes
most of the compile (63 s of 109 s for the test suite's RK4 problem on this project's
machine, the constraint Jacobian 23 s), so it compiles alone beside the rest."""


def compiled_nlpsol(name: str, plugin: str, nlp: dict, options: dict) -> ca.Function:
    """``ca.nlpsol(name, plugin, nlp, options)`` with the NLP's functions (objective,
    constraints, their first derivatives and the exact Hessian of the Lagrangian) as
    compiled C, cached on disk like every generated function here; CasADi's virtual
    machine evaluates the same functions where nothing can be compiled.

    Parameters
    ----------
    name, plugin : str
        The solver's name and plugin (e.g. ``"ipopt"``).
    nlp : dict
        ``{"x", "f", "g", "p"}`` as MX or SX expressions.
    options : dict
        The solver's options (``calc_lam_p`` False: the multipliers of p are not compiled).
    """
    solver = ca.nlpsol(name, plugin, nlp, options)
    if not jit_enabled():
        if os.environ.get("ERSA_JIT", "1") != "0":
            _warn_once("no C compiler found: simulations run in CasADi's virtual machine")
        return solver
    sources = []
    for i, part in enumerate(_NLP_PARTS):  # compiled side by side, linked into one library
        # the generator's name prefixes its helpers (casadi_sq, ...): one per part
        generator = ca.CodeGenerator(f"{name}_{i}.c", {"with_header": False})
        for function in part:
            generator.add(solver.oracle() if function == "nlp" else
                          solver.get_function(function))
        sources.append(generator.dump())
    source = tuple(sources)
    digest = hashlib.sha256(("\0".join(source) + " ".join(FLAGS)).encode()).hexdigest()[:20]
    library = jit_cache_dir() / f"{name}_{digest}.so"
    with _LOCK:
        return _load_verified(
            source, library,
            lambda path: ca.nlpsol(name, plugin, ca.Importer(str(path), "dll"), options),
            lambda: solver)
