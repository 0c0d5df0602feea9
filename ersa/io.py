"""File input and output: bounded, checked reads, and atomic writes (a result is either
written whole or not at all)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

MAX_INPUT_BYTES = 16 * 2**20
"""Largest input file ersa reads [bytes]: descriptions, CSV tables and checkpoints are far
smaller, and a cap keeps ``/dev/zero`` or a mistaken multi-gigabyte file from filling the
memory."""


def read_bytes(path: str | Path, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The contents of the regular file ``path``, at most ``limit`` bytes.

    A FIFO, device or folder is refused before it is opened (reading a FIFO blocks
    forever, a device never ends), and so is a file larger than ``limit``.

    Raises
    ------
    ConfigError
        Naming the file and the problem, on one line.

    Examples
    --------
    >>> import ersa
    >>> from ersa.io import read_bytes
    >>> read_bytes(ersa.example_path()).startswith(b"#")
    True
    """
    from ersa.errors import ConfigError

    source = str(path)
    too_large = f"is larger than {limit / 1e6:.3g} MB, the limit of an input file"
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(source, "", "does not exist") from None
    except OSError as exc:
        raise ConfigError(source, "", f"cannot read ({exc.strerror})") from None
    if stat.S_ISDIR(info.st_mode):
        raise ConfigError(source, "", "is not a regular file (a folder)")
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(source, "", "is not a regular file (a pipe, socket or device)")
    if info.st_size > limit:
        raise ConfigError(source, "", too_large)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)  # never block on a swapped-in FIFO
    try:
        fd = os.open(path, flags)
        with os.fdopen(fd, "rb") as handle:
            if not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):
                raise ConfigError(source, "", "is not a regular file")
            data = handle.read(limit + 1)
    except OSError as exc:
        raise ConfigError(source, "", f"cannot read ({exc.strerror})") from None
    if len(data) > limit:
        raise ConfigError(source, "", too_large)
    return data


def read_text(path: str | Path, limit: int = MAX_INPUT_BYTES) -> str:
    """:func:`read_bytes` decoded as UTF-8 (a byte-order mark is dropped); a decoding error
    names the file, the line and the byte offset."""
    from ersa.errors import ConfigError

    data = read_bytes(path, limit)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(str(path), f"line {line}",
                          f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                          f"{exc.start})") from None


TEMPORARY_AGE = 3600.0
"""A temporary file of ersa's pattern older than this [s] is stale even if its process id
is alive again (ids are reused); a write takes seconds."""


def temporary_name(path: str | Path, kind: str = "tmp") -> Path:
    """A unique temporary name beside ``path``: ``.NAME.PID.RANDOM.KIND`` (hidden, with the
    writer's process id so that :func:`remove_stale_temporaries` can tell a live writer's
    file from one left by a killed process)."""
    import secrets

    path = Path(path)
    return path.with_name(f".{_stem(path)}.{os.getpid()}.{secrets.token_hex(4)}.{kind}")


def _stem(path: Path) -> str:
    """The output's name in its temporary names, cut so that they fit in a file name."""
    return path.name[:200]


def remove_stale_temporaries(path: str | Path, kind: str = "tmp") -> list[Path]:
    """Remove the temporaries (:func:`temporary_name` with ``kind``) of writes of ``path``
    that never finished (their process was killed, e.g. by SIGKILL): those of a process
    that no longer runs, older than :data:`TEMPORARY_AGE`, or of the pattern of earlier
    versions (no process id). Returns what was removed; a file that cannot be removed is
    left (it only takes space)."""
    import glob
    import shutil
    import time

    path = Path(path)
    removed: list[Path] = []
    try:
        candidates = list(path.parent.glob(f".{glob.escape(_stem(path))}.*.{kind}"))
    except OSError:
        return removed
    for candidate in candidates:
        middle = candidate.name[len(_stem(path)) + 2:-len(kind) - 1].split(".")
        ours = len(middle) == 2 and middle[0].isdigit() and len(middle[1]) == 8
        earlier = len(middle) == 1 and len(middle[0]) == 8  # mkstemp's, of older versions
        if not (ours or earlier):
            continue  # e.g. the temporary file of a longer name that starts like this one
        try:
            age = time.time() - candidate.lstat().st_mtime
        except OSError:
            continue
        if ours and process_running(int(middle[0])) and age < TEMPORARY_AGE:
            continue
        with contextlib.suppress(OSError):
            if candidate.is_dir() and not candidate.is_symlink():
                shutil.rmtree(candidate)
            else:
                candidate.unlink()
            removed.append(candidate)
    return removed


def process_running(pid: int) -> bool:
    """Whether process ``pid`` exists (on this machine)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process: alive
        return True
    return True


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    Temporary files that earlier writes of ``path`` left behind (a killed process) are
    removed first. A failed write (a full disk, a file-size limit) removes its temporary
    file, leaves ``path`` as it was and raises :class:`~ersa.errors.ErsaError` naming
    ``path``.
    """
    from ersa.errors import ErsaError, raise_if_interrupted

    path = Path(path)
    if os.path.lexists(path) and not path.is_file() and not path.is_symlink():
        raise ErsaError(f"{path}: is not a regular file; not replaced")
    raise_if_interrupted()  # a signal a solver swallowed: its result is not written
    tmp = temporary_name(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        raise_if_interrupted()
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise ErsaError(f"{path}: cannot write ({exc.strerror or exc}); the file is "
                            "unchanged") from None
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Text twin of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def check_writable(path: str | Path | None) -> None:
    """Fail early, before long work, if ``path`` could not be written: a folder, a device or
    pipe (an atomic write would replace it by a file), or a place without write access."""
    from ersa.errors import ErsaError

    if path is None:
        return
    target = Path(path)
    if len(os.fsencode(target.name)) > 255:
        raise ErsaError(f"{path}: cannot write there (File name too long)")
    if target.is_dir():
        raise ErsaError(f"{path}: is a folder, not a file")
    if os.path.lexists(target) and not target.is_file():
        raise ErsaError(f"{path}: is not a regular file (a device, pipe or socket); outputs "
                        "are written as new files")
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    remove_stale_temporaries(parent / "ersa-probe")
    probe = temporary_name(parent / "ersa-probe")
    try:  # the only reliable test (root passes every access check): write a probe
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except OSError as exc:
        raise ErsaError(f"{path}: cannot write there ({exc.strerror})") from None
    finally:  # also when a signal's exception lands between the create and the removal
        try:
            os.unlink(probe)
        except OSError:
            pass


_WARNED_ONCE: set[str] = set()


def warn_once(key: str, text: str) -> None:
    """``ersa: warning: text`` on stderr, once per process for each ``key`` (e.g. a cache
    that cannot be written: one line, not one per entry)."""
    if key not in _WARNED_ONCE:
        _WARNED_ONCE.add(key)
        print(f"ersa: warning: {text}", file=sys.stderr)


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether paths ``a`` and ``b`` name one file: the same inode when both exist (symbolic
    and hard links included), else the same resolved path."""
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
        return os.path.realpath(a) == os.path.realpath(b)
    except (OSError, ValueError):
        return False


def check_outputs(outputs: Mapping[str, str | Path | None],
                  inputs: Mapping[str, str | Path | None] = MappingProxyType({})) -> None:
    """Refuse, before any work, outputs that would overwrite an input or each other.

    Every output is checked by :func:`check_writable`, then against every input file of
    the command (by :func:`same_file`: a symbolic or hard link to an input is that input)
    and against the other outputs.

    Parameters
    ----------
    outputs : mapping
        Label (e.g. ``"--out"``) to the path the command will write.
    inputs : mapping
        Role (e.g. ``"the mode-shape file of span.toml"``) to a file the command reads.

    Raises
    ------
    ErsaError
        One line naming the output, its label and the role it collides with, e.g.
        ``--out m.csv is the mode-shape file of span.toml; choose another name``.

    Examples
    --------
    >>> import ersa
    >>> from ersa.io import check_outputs
    >>> check_outputs({"--out": ersa.example_path()}, {"the description": ersa.example_path()})
    Traceback (most recent call last):
    ...
    ersa.errors.ErsaError: --out ... is the description; choose another name
    """
    from ersa.errors import ErsaError

    given = [(label, path) for label, path in outputs.items() if path is not None]
    for i, (label, path) in enumerate(given):
        for role, source in inputs.items():
            if source is not None and os.path.exists(source) and same_file(path, source):
                shown = "" if os.path.abspath(source) == os.path.abspath(path) \
                    else f" ({source})"
                raise ErsaError(f"{label} {path} is {role}{shown}; choose another name")
        for other, other_path in given[:i]:
            if same_file(path, other_path):
                raise ErsaError(f"{label} {path} is also the output of {other}; choose "
                                "another name")
        check_writable(path)


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Within: standard output goes to standard error, both ``sys.stdout`` and file
    descriptor 1 (so a plugin's ``print``, ``os.write(1, ...)`` or a C library's output
    cannot reach a ``--json`` stdout); restored on exit."""
    original = sys.stdout
    for stream in (original, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = None
    with contextlib.suppress(OSError):
        saved = os.dup(1)
        os.dup2(2, 1)
    sys.stdout = sys.stderr
    try:
        yield
    finally:
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        sys.stdout = original
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)


def json_dumps(payload: Any, indent: int | None = 2) -> str:
    """JSON text of ``payload`` (numpy arrays and scalars included), with NaN and infinities
    written as ``null``: valid JSON, unlike Python's default ``NaN``.

    Examples
    --------
    >>> from ersa.io import json_dumps
    >>> json_dumps({"v": float("nan"), "w": [1.0, float("inf")]}, indent=None)
    '{"v": null, "w": [1.0, null]}'
    """
    return json.dumps(_finite(payload), indent=indent, default=_json_default, allow_nan=False)


def _finite(value: Any) -> Any:
    import numpy as np

    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, float | np.floating) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot serialise {type(value).__name__}")


def toml_dumps(data: dict, _prefix: str = "") -> str:
    """A small TOML writer for ersa's own tables (numbers, strings, booleans, lists)."""
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    text = "\n".join(lines) + ("\n" if lines else "")
    for key, value in tables:
        name = f"{_prefix}{key}"
        text += f"\n[{name}]\n" + toml_dumps(value, name + ".")
    return text


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, float):
        if value != value:
            return "nan"
        if value in (float("inf"), float("-inf")):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if hasattr(value, "item"):  # numpy scalars
        return _toml_value(value.item())
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
