"""From an ``[aero]`` description to what an analysis needs: an RFA or derivatives.

Measured derivatives (and Theodorsen's plate) are fitted when a time-domain model is
needed. Fits are cached in memory and on disk (``$ERSA_CACHE_DIR``, else
``$XDG_CACHE_HOME/ersa`` or ``~/.cache/ersa``), keyed by a hash of the data and the fit
options, so a configuration is fitted once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from ersa.config import (
    AeroModel,
    Air,
    Config,
    DerivativeAero,
    QuasiSteadyAero,
    Section,
    TableReader,
    TheodorsenAero,
    read_rfa_table,
    read_toml,
)
from ersa.errors import ErsaError
from ersa.io import atomic_write_text, read_text, toml_dumps, warn_once
from ersa.rfa.approximation import RationalFunctionApproximation
from ersa.rfa.constraints import FitConstraints, mass_ratio
from ersa.rfa.derivatives import FlutterDerivatives

FIT_VERSION = "3"  # with a hash of the fitting code below: a new algorithm refits


@dataclass(frozen=True, eq=False)
class FitReport:
    """A fitted RFA with what an analysis should say about it.

    Attributes
    ----------
    rfa : RationalFunctionApproximation
    data : FlutterDerivatives
        The fitted derivatives.
    warnings : tuple of str
        The fit's warnings (:attr:`ersa.rfa.fitting.RFAFit.warnings`).
    max_rel_error : float
        The largest relative error at the data's reduced frequencies.
    transfer : callable, optional
        Q(k) of the description itself where it has a closed form (Theodorsen's plate).
    """

    rfa: RationalFunctionApproximation
    data: FlutterDerivatives
    warnings: tuple[str, ...] = ()
    max_rel_error: float = 0.0
    transfer: Callable[[float], np.ndarray] | None = None

    def error_at(self, reduced_frequency: float) -> float:
        """The fit's largest relative error at k = ωb/U (see
        :func:`ersa.rfa.fitting.fit_error_at`)."""
        from ersa.rfa.fitting import fit_error_at

        return fit_error_at(self.rfa, self.data, reduced_frequency, self.transfer)


_MEMORY: dict[str, FitReport] = {}


def cache_dir() -> Path:
    """Where fitted RFAs are kept between runs."""
    if "ERSA_CACHE_DIR" in os.environ:
        return Path(os.environ["ERSA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "ersa"


def _key(data: FlutterDerivatives, lags: int, method: str, constraints: FitConstraints
         ) -> str:
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(data.reduced_frequency).tobytes())
    digest.update(np.ascontiguousarray(data.coefficients).tobytes())
    digest.update(f"{lags}|{method}|{constraints.key()}|{FIT_VERSION}".encode())
    # the fitting code's source, found without importing it (scipy.optimize, cvxpy: slow)
    for module in ("ersa.rfa.fitting", "ersa.rfa.constraints"):
        digest.update(Path(find_spec(module).origin).read_bytes())
    return digest.hexdigest()[:24]


def fit_report(data: FlutterDerivatives, lags: int = 2, method: str = "minimum-state",
               constraints: FitConstraints | None = None, use_cache: bool = True,
               quiet: bool = False) -> FitReport:
    """An RFA of ``data``, fitted once and then read from the cache; the fit's warnings go
    to stderr once per process.

    Parameters
    ----------
    data : FlutterDerivatives
    lags : int
        Number of aerodynamic lags N.
    method : str
        Fit of :func:`ersa.rfa.fit_rfa`.
    constraints : FitConstraints, optional
        The fit's options and mass bound (:func:`fit_constraints`); part of the cache key.
    use_cache : bool
        Read and write the memory and disk caches (:func:`cache_dir`).
    quiet : bool
        Keep the fit's warnings to the report (the candidates of :func:`ersa.aero_model`,
        which are judged by their flutter check instead).
    """
    constraints = constraints or FitConstraints()
    key = _key(data, lags, method, constraints)
    if use_cache and key in _MEMORY:
        return _MEMORY[key]
    path = cache_dir() / "rfa" / f"{key}.toml"
    report = None
    if use_cache:
        try:
            fit = tomllib.loads(read_text(path))["fit"]  # bounded: never a FIFO
            report = FitReport(load_rfa(path), data, tuple(map(str, fit["warnings"])),
                               float(fit["max_rel_error"]))
        except Exception:  # a damaged cache entry is refitted, never trusted
            report = None
    if report is None:
        from ersa.rfa.fitting import fit_rfa

        fit = fit_rfa(data, lags, method, constraints)
        report = FitReport(fit.rfa, data, fit.warnings, fit.max_rel_error)
        if use_cache:
            table = {"aero": fit.rfa.to_table(),
                     "fit": {"warnings": list(fit.warnings),
                             "max_rel_error": fit.max_rel_error, "seconds": fit.seconds}}
            try:
                atomic_write_text(path, toml_dumps(table))
            except (OSError, ErsaError) as exc:  # a cache that cannot be written only costs time
                warn_once("rfa-cache", f"the RFA cache was not written ({exc}); the fit is "
                                       "redone in the next run")
    for line in () if quiet else report.warnings:
        print(f"ersa: warning: RFA fit of {data.source or 'the derivatives'}: {line}",
              file=sys.stderr)
    _MEMORY[key] = report
    return report


def fitted_rfa(data: FlutterDerivatives, lags: int = 2, method: str = "minimum-state",
               use_cache: bool = True, constraints: FitConstraints | None = None
               ) -> RationalFunctionApproximation:
    """The RFA of :func:`fit_report` (same parameters; ``use_cache`` comes before
    ``constraints`` here, as before the fit had options)."""
    return fit_report(data, lags, method, constraints, use_cache).rfa


def fit_constraints(aero: TheodorsenAero | DerivativeAero, section: Section | None = None,
                    air: Air | None = None) -> FitConstraints:
    """The ``[aero]`` fit options, with the section's mass bound when ``section`` is given;
    for Theodorsen's plate with its exact static limit as A0
    (:meth:`~ersa.config.TheodorsenAero.steady_state`).

    Parameters
    ----------
    aero : TheodorsenAero or DerivativeAero
    section : Section, optional
        Its mass and inertia bound the aerodynamic mass.
    air : Air, optional
        Its density (default :class:`~ersa.config.Air`).
    """
    fit = aero.fit
    if isinstance(aero, TheodorsenAero) and fit.steady_state is None:
        # the plate's Q(0) is known exactly: a free A0 fitted on v_red 2–20 is ~5 % off
        # in Q_αα(0), and moves static divergence by ~3 %
        fit = dataclasses.replace(fit, steady_state=aero.steady_state())
    if section is None:
        return fit
    density = (air or Air()).density
    return dataclasses.replace(fit, mass_ratio=mass_ratio(
        section.mass, section.static_unbalance, section.inertia, density,
        section.half_width))


def aero_fit(aero: AeroModel, section: Section | None = None, air: Air | None = None,
             use_cache: bool = True) -> FitReport | None:
    """The fit behind an ``[aero]`` description (``None`` for ``model = "rfa"``, which
    needs none).

    Parameters
    ----------
    aero : AeroModel
    section : Section, optional
        Bounds the aerodynamic mass by the section's (see
        :class:`~ersa.rfa.constraints.FitConstraints`).
    air : Air, optional
        Its density (default :class:`~ersa.config.Air`).
    use_cache : bool
        Read and write the fit caches.

    Examples
    --------
    >>> from ersa.config import TheodorsenAero
    >>> report = aero_fit(TheodorsenAero(lags=2), use_cache=False)
    >>> report.warnings, report.max_rel_error < 0.01
    ((), True)
    """
    if isinstance(aero, RationalFunctionApproximation | QuasiSteadyAero):
        return None
    if isinstance(aero, TheodorsenAero | DerivativeAero):
        report = fit_report(aero.derivatives(), aero.lags, aero.method,
                            fit_constraints(aero, section, air), use_cache)
        if isinstance(aero, TheodorsenAero):  # judged against the closed form
            report = dataclasses.replace(report, transfer=aero.transfer)
        return report
    raise TypeError(f"unknown aerodynamic model {type(aero).__name__}")


def aero_rfa(aero: AeroModel, section: Section | None = None, air: Air | None = None
             ) -> RationalFunctionApproximation:
    """The time-domain RFA of an ``[aero]`` description.

    Measured derivatives give the checked RFA of :func:`ersa.aero_model` once the
    description has been resolved (:func:`ersa.flutter.aeromodel.with_aero_model`, which
    every command and ``ersa.build_model`` do); an unresolved table is refused here, so
    that no analysis can run on an unchecked fit. Theodorsen's plate is fitted (its
    closed form is exact, see :func:`fit_constraints`).

    Parameters
    ----------
    aero : AeroModel
    section, air : Section, Air, optional
        The description's, to bound the aerodynamic mass (see :func:`aero_fit`);
        :func:`config_rfa` passes them.
    """
    if isinstance(aero, QuasiSteadyAero):
        return aero.rfa()  # exact, nothing to fit
    if isinstance(aero, DerivativeAero):
        if aero.fitted is None:
            raise ErsaError(f"{aero.path}: aero: the derivatives have no checked RFA yet; "
                            "resolve the description with ersa.aero_model / "
                            "ersa.build_model (ersa.flutter.aeromodel.with_aero_model)")
        return aero.fitted
    report = aero_fit(aero, section, air)
    return aero if report is None else report.rfa


def config_rfa(config: Config) -> RationalFunctionApproximation:
    """The RFA of a description: the checked one of :func:`ersa.aero_model` for
    measured derivatives (the description resolved by
    :func:`ersa.flutter.aeromodel.with_aero_model`), the exact one for quasi-steady
    aerodynamics, the plate's fit, or the given RFA.

    Examples
    --------
    >>> import ersa
    >>> config_rfa(ersa.load_config(ersa.example_path())).lags.tolist()  # model = "rfa"
    [0.2021, 0.584]
    """
    return aero_rfa(config.aero, config.section, config.air)


def aero_derivatives(aero: AeroModel, reduced_frequency: np.ndarray | None = None
                     ) -> FlutterDerivatives:
    """Flutter derivatives of an ``[aero]`` description; an RFA is sampled at
    ``reduced_frequency`` (default: 60 points over v_red = π/k from 1 to 60)."""
    if isinstance(aero, RationalFunctionApproximation):
        k = np.pi / np.geomspace(60.0, 1.0, 60) if reduced_frequency is None else \
            np.asarray(reduced_frequency, dtype=float)
        return FlutterDerivatives.from_transfer_matrix(k, aero.evaluate(k), "rfa")
    return aero.derivatives()


def save_rfa(rfa: RationalFunctionApproximation, path: str | Path, comment: str = "") -> Path:
    """Write the ``[aero]`` table of an RFA to a TOML file (atomically).

    Parameters
    ----------
    rfa : RationalFunctionApproximation
    path : path
    comment : str
        Written as ``#`` lines above the table.
    """
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    return atomic_write_text(path, header + toml_dumps({"aero": rfa.to_table()}))


def load_rfa(path: str | Path) -> RationalFunctionApproximation:
    """Read the ``[aero]`` table (``model = "rfa"``) of a TOML file."""
    path = Path(path)
    root = TableReader(read_toml(path), str(path))
    reader = root.table("aero")
    reader.string("model", choices=("rfa",))
    rfa = read_rfa_table(reader)
    reader.finish()
    return rfa
