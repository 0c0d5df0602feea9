"""Shared fixtures: the paper's example, a writer of variant TOML files, and the golden
figures the documentation prints (tests/golden.toml).

The run is hermetic: ``ERSA_CACHE_DIR`` (the RFA fits and the compiled code) points at a
temporary folder for the whole session, set in ``os.environ`` before ersa is imported so
that every subprocess of the tests inherits it, and removed at the end. Under pytest-xdist
the workers share the controller's folder (``ERSA_TEST_CACHE_DIR``). Nothing is read from
or written to ``~/.cache/ersa``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

if os.environ.get("PYTEST_XDIST_WORKER") and os.environ.get("ERSA_TEST_CACHE_DIR"):
    # a pytest-xdist worker: the controller's folder, so code compiled by one worker is
    # not compiled again by the other (builds are atomic: ersa.sim.compiled._build)
    CACHE_DIR, OWN_CACHE = os.environ["ERSA_TEST_CACHE_DIR"], False
else:
    CACHE_DIR, OWN_CACHE = tempfile.mkdtemp(prefix="ersa-test-cache-"), True
    os.environ["ERSA_TEST_CACHE_DIR"] = CACHE_DIR
os.environ["ERSA_CACHE_DIR"] = CACHE_DIR

import ersa  # noqa: E402  (after ERSA_CACHE_DIR is set)
from ersa.io import toml_dumps  # noqa: E402


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if OWN_CACHE:  # the controller's (or the only process's), after every worker's end
        shutil.rmtree(CACHE_DIR, ignore_errors=True)

EXAMPLE = ersa.example_path()
GOLDEN = Path(__file__).with_name("golden.toml")


@pytest.fixture(scope="session")
def example():
    return ersa.load_config(EXAMPLE)


@pytest.fixture
def example_data() -> dict:
    """The example as a nested dict, to edit into bad or variant files."""
    return tomllib.loads(Path(EXAMPLE).read_text())


@pytest.fixture
def write_config(tmp_path):
    def write(data: dict, name: str = "case.toml") -> Path:
        path = tmp_path / name
        path.write_text(toml_dumps(data))
        return path
    return write


def as_printed(value: float, text: str) -> str:
    """``value`` with the digits ``text`` shows: "53.85" two decimals, "4e-10" one digit
    in exponent form, "17" none."""
    if "e" in text.lower():
        mantissa = text.lower().split("e")[0]
        digits = len(mantissa.split(".")[1]) if "." in mantissa else 0
        return f"{value:.{digits}e}"
    decimals = len(text.split(".")[1]) if "." in text else 0
    return f"{value:.{decimals}f}"


def check_printed(values: float | Sequence[float], texts: str | Sequence[str],
                  what: str) -> None:
    """Assert that computed ``values`` read as the printed ``texts`` at their precision."""
    values = [float(v) for v in np.atleast_1d(np.asarray(values, dtype=float))]
    texts = [texts] if isinstance(texts, str) else list(texts)
    assert len(values) == len(texts), f"{what}: {len(values)} values for {len(texts)} figures"
    got = [as_printed(v, t) for v, t in zip(values, texts, strict=True)]
    want = [as_printed(float(t), t) for t in texts]
    assert got == want, f"{what}: ersa computes {got}, tests/golden.toml (and the docs) {want}"


@pytest.fixture(scope="session")
def golden() -> dict:
    """The figures of tests/golden.toml, by section."""
    return tomllib.loads(GOLDEN.read_text())


@pytest.fixture(scope="session")
def printed() -> Callable[[float | Sequence[float], str | Sequence[str], str], None]:
    """``printed(values, texts, what)``: :func:`check_printed`."""
    return check_printed
