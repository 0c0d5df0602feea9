"""File input and output: bounded, checked reads, and atomic writes (a result is either
written whole or not at all)."""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from pathlib import Path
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


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    if os.path.lexists(path) and not path.is_file() and not path.is_symlink():
        from ersa.errors import ErsaError

        raise ErsaError(f"{path}: is not a regular file; not replaced")
    path.parent.mkdir(parents=True, exist_ok=True)
    from ersa.errors import raise_if_interrupted

    raise_if_interrupted()  # a signal a solver swallowed: its result is not written
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        raise_if_interrupted()
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Text twin of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def check_writable(path: str | Path | None, inputs: tuple[str | Path | None, ...] = ()
                   ) -> None:
    """Fail early, before long work, if ``path`` could not be written: a folder, a device or
    pipe (an atomic write would replace it by a file), one of the command's ``inputs``, or
    a place without write access."""
    from ersa.errors import ErsaError

    if path is None:
        return
    target = Path(path)
    if target.is_dir():
        raise ErsaError(f"{path}: is a folder, not a file")
    if os.path.lexists(target) and not target.is_file():
        raise ErsaError(f"{path}: is not a regular file (a device, pipe or socket); outputs "
                        "are written as new files")
    for source in inputs:
        if source is not None and target.is_file() and Path(source).is_file() \
                and os.path.samefile(source, target):
            raise ErsaError(f"{path}: is also an input of this command; choose another output")
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    try:  # the only reliable test (root passes every access check): write a probe
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".ersa-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ErsaError(f"{path}: cannot write there ({exc.strerror})") from None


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
