"""One checked aerodynamic model per description: :func:`aero_model`.

Every command and the Python API take the time-domain aerodynamics of a description from
here. Measured (or sampled) derivatives are fitted by an RFA, and the fit is **accepted
only when it reproduces p-k on the raw derivatives** (docs/derivatives.md, docs/theory.md
§ "Acceptance of a fit"):

* the bare deck with the fit is stable at every searched speed below p-k's first
  instability (the sweep starts at 1 m/s, where the aerodynamic forces vanish);
* its flutter and divergence speeds are within :data:`SPEED_TOLERANCE` (0.5 %) of p-k's,
  its flutter frequency within :data:`FREQUENCY_TOLERANCE` (1 %);
* its modes are p-k's from still air to flutter (:func:`compare_modes`): frequencies
  within :data:`MODE_FREQUENCY_TOLERANCE` (3 %), damping ratios within
  :data:`MODE_DAMPING_TOLERANCE`, so that an aerodynamic mass A2 that moves a still-air
  frequency is refused even when the flutter speed is right; such a candidate is followed
  by the same options without the aerodynamic mass (A2 = 0); and its A2 keeps the mass
  bound (:func:`mass_problem`);
* for each damper of the description with a controller, the closed loop's critical speed
  is compared with p-k's with that damper (0.5 %): a candidate that passes every loop is
  preferred; else the first that passes the bare deck is used with a warning on every run
  (skipped, and said so, where p-k cannot follow the controller's own modes).

The fit is chosen automatically: 1 to 4 lags (only the given number when ``[aero] lags``
is set), each with a ladder of options — the table's interpolant sampled evenly in V* and
densely around p-k's flutter k, that band weighted, the static limit A0 = Q(0) of the
data (so divergence is p-k's by construction), the aerodynamic mass bounded by the
section's; then a narrower, heavier band; then lag bounds around the flutter k — and the
simplest candidate that passes is taken. The user's own ``weight_range`` and
``lag_bounds`` are honoured and checked the same way.

Why here, in the analysis layer: the check needs the p-k solver
(:mod:`ersa.flutter.pk`), which builds the structural model of :mod:`ersa.models`; the
models layer cannot import it. So the accepted RFA is assembled here and handed down in
the description itself (:attr:`ersa.config.DerivativeAero.fitted`), which
:func:`ersa.models.aerodata.config_rfa` then returns without fitting anything;
:func:`build_model` is :func:`ersa.models.build_model` on the resolved description (the
flat ``ersa.build_model``).

The selection is cached in memory and on disk beside the fits (``$ERSA_CACHE_DIR``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ersa.config import Config, DerivativeAero, QuasiSteadyAero, TheodorsenAero
from ersa.errors import ErsaError
from ersa.flutter.pk import K_STATIC, aero_transfer, pk_critical_speed
from ersa.flutter.statespace import FlutterResult, critical_speed
from ersa.io import atomic_write_text, warn_once
from ersa.models.aerodata import cache_dir, fit_constraints, fit_report
from ersa.models.system import BridgeModel
from ersa.models.system import build_model as _build_model
from ersa.rfa.approximation import RationalFunctionApproximation
from ersa.rfa.constraints import FitConstraints
from ersa.rfa.derivatives import ELEMENTS, FlutterDerivatives

SPEED_TOLERANCE = 0.005
"""Largest relative difference of the fit's flutter and divergence speeds from p-k's."""
FREQUENCY_TOLERANCE = 0.01
"""Largest relative difference of the fit's flutter frequency from p-k's."""
MODE_FREQUENCY_TOLERANCE = 0.03
"""Largest relative difference of a mode's frequency from p-k's at the speeds of
:data:`MODE_CHECK_FRACTIONS` (still air included). Not 2 %: a fit that keeps the plate's
apparent heave mass πρb² (which the 'quasi-steady' extrapolation drops in still air) moves
the heave frequency of the 28 m deck of tests/test_aero_model.py by 2.1 %."""
MODE_DAMPING_TOLERANCE = (0.01, 0.25)
"""(absolute, relative): the largest difference of a mode's damping ratio from p-k's,
``absolute + relative · |ζ_pk|`` (p-k's damping is itself approximate off flutter)."""
MODE_CHECK_FRACTIONS = (0.0, 0.25, 0.5, 0.75, 0.95)
"""Where the modes are compared: these fractions of the way from the lowest speed of the
sweep (still air: the aerodynamic forces vanish, only the fit's A2 mass remains) to p-k's
first instability (or the end of the sweep)."""
MODE_DAMPING_LIMIT = 0.1
"""A mode p-k damps more than this is not compared there: p-k evaluates Q at the real k of
a damped root, and its frequency then departs from the exact root's by about 0.8 ζ²
(on Theodorsen's plate, p-k on the closed form against the state space on a 4-lag RFA:
0.9 % at ζ = 0.11, 3.1-3.6 % at 0.22, 6.3 % at 0.39-0.43)."""
V_RANGE = (1.0, 150.0)
"""Speeds [m/s] of the acceptance check (p-k and the fit's state space)."""
V_STEP = 0.5
SELECTION_VERSION = "2"


@dataclass(frozen=True)
class Candidate:
    """One set of fit options that :func:`aero_model` tries.

    Attributes
    ----------
    lags : int
    band : (float, float) or None
        The weighted band of k as factors of each of p-k's flutter k, the bare deck's
        and each controlled damper's (None: no weighting).
    weight : float
        The weight of the band's points.
    lag_band : (float, float) or None
        Lag bounds as factors of the lowest and highest flutter k (None: the fit's
        default box).
    mass_term : bool
        False: A2 = 0, tried after a fit whose modes do not reproduce p-k's (its
        aerodynamic mass moves a still-air frequency).
    """

    lags: int
    band: tuple[float, float] | None = (0.9, 1.11)
    weight: float = 100.0
    lag_band: tuple[float, float] | None = None
    mass_term: bool = True

    def describe(self) -> str:
        parts = [f"{self.lags} lag{'s' if self.lags > 1 else ''}"]
        if self.band:
            parts.append(f"weight {self.weight:g} on {self.band[0]:g}-{self.band[1]:g} k_f")
        if self.lag_band:
            parts.append(f"lags in {self.lag_band[0]:g}-{self.lag_band[1]:g} k_f")
        if not self.mass_term:
            parts.append("no aerodynamic mass (A2 = 0)")
        return ", ".join(parts)


TRIED_LAGS = 4
"""Lag counts tried, 1 to this, when ``[aero] lags`` is not given (the simplest that passes)."""
LADDER = ((0.9, 1.11), 100.0, None), ((0.9, 1.11), 1000.0, (0.2, 5.0))
"""Per lag count, the options tried in order: (band, weight, lag band)."""


@dataclass(frozen=True, eq=False)
class AeroModelRecord:
    """The time-domain aerodynamics of a description, with the record of its fit.

    Attributes
    ----------
    rfa : RationalFunctionApproximation
    kind : str
        ``"fitted"`` (measured derivatives, checked), ``"theodorsen"`` (the exact plate,
        fitted, not checked against p-k), ``"quasi-steady"`` (exact, no fit) or ``"rfa"``
        (given).
    accepted : bool
        The fit passed every check (always true for the exact kinds).
    user_accepted : bool
        ``[aero] accept_fit = true`` on a fit that failed.
    candidate : str
        The options of the chosen fit (for a failed selection: of the closest one).
    tried : tuple of str
        Every candidate tried, with why it failed.
    errors_at_flutter, max_errors : dict
        Per element (``"hh"`` … ``"aa"``), |Q̂ − Q| / max|Q| at p-k's flutter k and the
        largest over the data's points.
    checks : dict
        p-k's and the fit's speeds: ``pk`` and ``fit`` each with ``v_flutter``,
        ``v_divergence``, ``frequency_hz``, ``v_crit``; ``closed_loop`` per damper as given
        and per controlled damper without its controller (``"rmd uncontrolled"``).
    message : str or None
        The one line a command prints when the fit is not accepted.
    """

    rfa: RationalFunctionApproximation
    kind: str
    accepted: bool = True
    user_accepted: bool = False
    candidate: str = ""
    tried: tuple[str, ...] = ()
    errors_at_flutter: dict = field(default_factory=dict)
    max_errors: dict = field(default_factory=dict)
    checks: dict = field(default_factory=dict)
    message: str | None = None
    seconds: float = 0.0

    @property
    def lags(self) -> np.ndarray:
        return self.rfa.lags

    def summary(self) -> dict:
        """The record as plain data (for ``--json``)."""
        return {"kind": self.kind, "accepted": self.accepted,
                "user_accepted": self.user_accepted, "lags": self.rfa.lags.tolist(),
                "candidate": self.candidate, "tried": list(self.tried),
                "errors_at_flutter": self.errors_at_flutter, "max_errors": self.max_errors,
                "checks": self.checks, "message": self.message}


_MEMORY: dict[str, AeroModelRecord] = {}
_WARNED: set[str] = set()
"""The fit's warnings printed in this run (each once per run, and on every run)."""


def start_run() -> None:
    """Begin a new run (one command): the fit's warnings are printed again."""
    _WARNED.clear()


def _summary(result: FlutterResult) -> dict:
    return {"v_crit": result.v_crit, "kind": result.kind, "v_flutter": result.v_flutter,
            "v_divergence": result.v_divergence,
            "frequency_hz": result.frequency_hz if result.kind == "flutter" else None}


def _differs(a: float | None, b: float | None, tol: float) -> bool:
    if a is None or b is None:
        return (a is None) != (b is None)
    return abs(a - b) > tol * abs(b)


def compare(fit: FlutterResult, pk: FlutterResult) -> str | None:
    """Why a fit's state-space result fails to reproduce p-k's (None: it does)."""
    def speed(v):
        return "none" if v is None else f"{v:.2f} m/s"

    if pk.v_crit is not None and fit.v_crit is not None and \
            fit.v_crit < pk.v_crit * (1 - SPEED_TOLERANCE):
        return (f"unstable from {fit.v_crit:.2f} m/s ({fit.kind}), below p-k's "
                f"{pk.v_crit:.2f} m/s")
    if _differs(fit.v_flutter, pk.v_flutter, SPEED_TOLERANCE):
        return f"flutter at {speed(fit.v_flutter)} against p-k's {speed(pk.v_flutter)}"
    if _differs(fit.v_divergence, pk.v_divergence, SPEED_TOLERANCE):
        return f"divergence at {speed(fit.v_divergence)} against p-k's {speed(pk.v_divergence)}"
    if pk.kind == "flutter" and fit.kind == "flutter" and \
            _differs(fit.frequency_hz, pk.frequency_hz, FREQUENCY_TOLERANCE):
        return (f"flutter frequency {fit.frequency_hz:.4f} Hz against p-k's "
                f"{pk.frequency_hz:.4f} Hz")
    return None


def compare_modes(fit: FlutterResult, pk: FlutterResult) -> str | None:
    """Why the fit's modes differ from p-k's below the first instability (None: agree).

    Each mode p-k follows from still air (by its label, "heave 1", "torsion 1", a damper's
    mode …; the fit's aerodynamic lag roots have labels of their own) is compared at the
    sweep speeds nearest :data:`MODE_CHECK_FRACTIONS` of the way from the lowest speed to
    p-k's first instability: its frequency within :data:`MODE_FREQUENCY_TOLERANCE` (3 %)
    and its damping ratio within :data:`MODE_DAMPING_TOLERANCE` (0.01 + 25 %) of p-k's.
    At the lowest speed the forces of the table vanish (p-k gives the structure's
    frequencies) while the fit keeps its aerodynamic mass πρb⁴ S A2 S, which is what this
    catches. Modes p-k damps more than :data:`MODE_DAMPING_LIMIT`, or did not converge,
    are left out.
    """
    speeds = np.asarray(pk.speeds, dtype=float)
    fit_speeds = np.asarray(fit.speeds, dtype=float)
    end = speeds[-1] if pk.v_crit is None else min(pk.v_crit, speeds[-1])
    below = np.flatnonzero(speeds <= end)
    if below.size == 0:
        return None
    picks = sorted({int(below[np.argmin(np.abs(speeds[below] - (speeds[0] + f * (
        end - speeds[0]))))]) for f in MODE_CHECK_FRACTIONS})
    f_pk, z_pk = pk.frequencies_hz, pk.damping_ratios
    # p-k by continuation stops past its first flutter and refines near crossings, so the
    # fit's sweep is read at p-k's speeds (linear in speed between its own)
    def at_pk(values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        return np.column_stack([np.interp(speeds, fit_speeds, values[:, m])
                                for m in range(values.shape[1])])

    f_fit, z_fit = at_pk(fit.frequencies_hz), at_pk(fit.damping_ratios)
    absolute, relative = MODE_DAMPING_TOLERANCE
    frequency: list[tuple[float, str]] = []  # (error / tolerance, the line) past 1
    damping: list[tuple[float, str]] = []
    for j, label in enumerate(pk.labels):
        if label not in fit.labels:
            return f"mode {label} of p-k has no counterpart in the fit's model"
        m = list(fit.labels).index(label)
        for i in picks:
            if not (np.isfinite(pk.eigenvalues[i, j]) and abs(z_pk[i, j]) <= MODE_DAMPING_LIMIT
                    and f_pk[i, j] > 0):
                continue
            at = f"mode {label} at {speeds[i]:.2f} m/s"
            ratio = abs(f_fit[i, m] - f_pk[i, j]) / (MODE_FREQUENCY_TOLERANCE * f_pk[i, j])
            if ratio > 1:
                frequency.append((ratio, f"{at}: {f_fit[i, m]:.4f} Hz against p-k's "
                                         f"{f_pk[i, j]:.4f} Hz (tolerance "
                                         f"{100 * MODE_FREQUENCY_TOLERANCE:g} %)"))
            ratio = abs(z_fit[i, m] - z_pk[i, j]) / (absolute + relative * abs(z_pk[i, j]))
            if ratio > 1:
                damping.append((ratio, f"{at}: damping ratio {z_fit[i, m]:.4f} against "
                                       f"p-k's {z_pk[i, j]:.4f} (tolerance {absolute:g} + "
                                       f"{100 * relative:g} %)"))
    worst = max(frequency or damping, default=None)  # the largest frequency error first
    return None if worst is None else worst[1]


def mass_problem(rfa: RationalFunctionApproximation, constraints: FitConstraints
                 ) -> str | None:
    """Why the fit's aerodynamic mass breaks the physical bound sym(A2) ⪯ (1 − margin) μ
    of :class:`~ersa.rfa.constraints.FitConstraints` (None: it keeps it, or no bound)."""
    bound = constraints.mass_bound()
    if constraints.no_mass_term:
        return None if not np.any(rfa.A2) else "A2 is not zero although mass_term = false"
    if bound is None:
        return None
    a2 = np.asarray(rfa.A2, dtype=float)
    excess = float(np.max(np.linalg.eigvalsh(0.5 * (a2 + a2.T) - bound)))
    if excess > 1e-6 * float(np.max(np.abs(bound))):
        return (f"the aerodynamic mass leaves less than {constraints.mass_margin:g} of the "
                f"section's (sym(A2) exceeds the bound by {excess:.3g})")
    return None


def fit_problem(fit: FlutterResult, pk: FlutterResult, rfa: RationalFunctionApproximation,
                constraints: FitConstraints) -> str | None:
    """Why the bare deck's state space on ``rfa`` fails the acceptance rule against p-k
    on the raw derivatives (None: accepted): the critical speeds (:func:`compare`), the
    modes across the sweep (:func:`compare_modes`) and the mass bound
    (:func:`mass_problem`), in that order."""
    return compare(fit, pk) or compare_modes(fit, pk) or mass_problem(rfa, constraints)


def check_fit(config: Config, rfa: RationalFunctionApproximation, data: FlutterDerivatives,
              *, v_range: tuple[float, float] = V_RANGE, v_step: float = V_STEP,
              constraints: FitConstraints | None = None) -> dict:
    """The acceptance check of one given RFA (``ersa fit-rfa --section``): the bare deck of
    ``config`` by state space on ``rfa`` against p-k on the raw derivatives ``data``.

    ``constraints`` hold the mass bound checked (default: the section's with the
    description's ``mass_margin``).

    Returns
    -------
    dict
        ``pk`` and ``fit`` (critical, flutter and divergence speeds [m/s], flutter
        frequency [Hz]), ``problem`` (why the fit fails the rule of :func:`aero_model`,
        :func:`fit_problem`: stable below p-k's first instability, speeds within 0.5 %,
        flutter frequency within 1 %, every mode's frequency within 3 % and damping
        within 0.01 + 25 % from still air to flutter, the mass bound; None when it
        passes) and ``accepted``.
    """
    raw = dataclasses.replace(config, aero=DerivativeAero(data, data.source or "the table"))
    if constraints is None:
        constraints = fit_constraints(raw.aero, config.section, config.air)
    pk = pk_critical_speed(raw, None, v_range=v_range, v_step=v_step)
    fit, check = _against_pk(_with_fit(raw, rfa), None, pk, v_range, v_step)
    check["problem"] = fit_problem(fit, pk, rfa, constraints)
    return check | {"accepted": check["problem"] is None}


def _against_pk(fitted: Config, damper, pk: FlutterResult, v_range, v_step
                ) -> tuple[FlutterResult, dict]:
    """The state-space result on the fitted RFA of ``fitted`` for ``damper`` and its check
    against p-k's ``pk``: ``pk`` and ``fit`` (summaries) and ``problem`` (the critical
    speeds, :func:`compare`; None: agree)."""
    fit = critical_speed(_build_model(fitted, damper), v_range, v_step)
    return fit, {"pk": _summary(pk), "fit": _summary(fit), "problem": compare(fit, pk)}


def _with_fit(config: Config, rfa: RationalFunctionApproximation) -> Config:
    """The description (derivatives in ``[aero]``) with ``rfa`` as its fitted RFA: the
    data stay in place, so a span model whose modes move laterally takes its lateral
    derivatives from them (:func:`ersa.models.modal.lateral_matrices`), as p-k does."""
    return dataclasses.replace(config, aero=dataclasses.replace(config.aero, fitted=rfa))


def _dense_data(data: FlutterDerivatives, ks: list[float]) -> FlutterDerivatives:
    """The table's interpolant at 31 points even in V* over the data, at the data's own
    points, and at 15 more from 0.7 to 1.4 times each flutter k (within the data): dense
    where the fit decides a critical speed. :meth:`FlutterDerivatives.resampled` keeps the
    lateral derivatives and every per-derivative policy."""
    k = [math.pi / np.linspace(math.pi / data.k_max, math.pi / data.k_min, 31), data.k]
    for k_f in ks:
        near = np.geomspace(0.7 * k_f, 1.4 * k_f, 15)
        k.append(near[(near > data.k_min) & (near < data.k_max)])
    k = np.unique(np.concatenate(k))
    return data.resampled(k, f"{data.source or 'derivatives'} (interpolated at {k.size} "
                             "points)")


def _fit(config: Config, candidate: Candidate, ks: list[float], q0: np.ndarray,
         use_cache: bool):
    """The candidate's fit: bands of ``candidate.band`` around every flutter k in ``ks``
    weighted, A0 = Q(0), the section's mass bound (and the user's own options)."""
    aero: DerivativeAero = config.aero
    constraints = fit_constraints(aero, config.section, config.air)
    data = _dense_data(aero.data, ks)
    changes: dict = {}
    if constraints.steady_state is None:
        changes["steady_state"] = q0  # divergence depends on Q(0) alone: p-k's
    if ks and constraints.weight_range is None and candidate.band:
        inside = np.zeros(data.k.size, dtype=bool)
        for k_f in ks:
            inside |= (data.k >= candidate.band[0] * k_f) & (data.k <= candidate.band[1] * k_f)
        changes["frequency_weights"] = np.where(inside, candidate.weight, 1.0)
    if ks and constraints.lag_bounds is None and candidate.lag_band:
        changes["lag_bounds"] = (candidate.lag_band[0] * min(ks),
                                 candidate.lag_band[1] * max(ks))
    if not candidate.mass_term:
        changes["no_mass_term"] = True
    constraints = dataclasses.replace(constraints, **changes)
    return fit_report(data, candidate.lags, aero.method, constraints, use_cache,
                      quiet=True), constraints


def element_errors(rfa: RationalFunctionApproximation, data: FlutterDerivatives,
                   k: float | None) -> tuple[dict, dict]:
    """Per element |Q̂ − Q| / max_k |Q| at k (the data's interpolant; {} without k) and
    its largest value over the data's points."""
    q = data.transfer_matrix()
    scale = np.abs(q).max(axis=0)
    scale[scale == 0] = 1.0
    worst = (np.abs(rfa.evaluate(data.k) - q) / scale).max(axis=0)
    at = {} if k is None else dict(zip(ELEMENTS, (np.abs(rfa.evaluate(k) - data.interpolate(
        np.array([k]))[0]) / scale).ravel().tolist(), strict=True))
    return at, dict(zip(ELEMENTS, worst.ravel().tolist(), strict=True))


def _structures(config: Config) -> dict:
    """The structures with dampers whose p-k the fit must reproduce beside the bare deck:
    each damper of the file as given (a controller: its closed loop) and each controlled
    one without its controller (design's "uncontrolled" structure), by label."""
    out = {}
    for name, damper in config.dampers.items():
        out[name] = damper
        if getattr(damper, "controller", None) is not None:
            out[f"{name} uncontrolled"] = dataclasses.replace(damper, controller=None)
    return out


def _closed_loop_pk(config: Config, v_range, v_step) -> dict:
    """p-k on the raw derivatives for each structure of :func:`_structures`, or why not."""
    out = {}
    for label, damper in _structures(config).items():
        try:
            pk = pk_critical_speed(config, damper, v_range=v_range, v_step=v_step)
        except ErsaError as exc:
            out[label] = f"not checked: p-k fails ({exc})"
            continue
        if "untracked_unstable_from" in pk.details:
            out[label] = ("not checked: p-k does not follow the damper's own modes (a "
                          "root that is real in still air grows)")
            continue
        out[label] = pk
    return out


def _closed_loop(config: Config, fitted: Config, pks: dict, v_range, v_step) -> dict:
    """Each structure's p-k and fitted speeds, with ``problem`` (None: agree)."""
    out = {}
    structures = _structures(config)
    for label, pk in pks.items():
        if isinstance(pk, str):
            out[label] = {"checked": False, "why": pk}
            continue
        out[label] = {"checked": True} | _against_pk(fitted, structures[label], pk, v_range,
                                                     v_step)[1]
    return out


def _key(config: Config, v_range, v_step) -> str:
    aero: DerivativeAero = config.aero
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(aero.data.reduced_frequency).tobytes())
    digest.update(np.ascontiguousarray(aero.data.coefficients).tobytes())
    for name, values in sorted(aero.data.lateral.items()):  # the span's lateral terms
        digest.update(name.encode() + np.ascontiguousarray(values).tobytes())
    digest.update(repr((sorted(aero.data.policies.items()), sorted(
        (n, m.tobytes()) for n, m in aero.data.measured.items()))).encode())
    s = config.section
    digest.update(repr((aero.lags, aero.lags_given, aero.method, aero.fit.key(),
                        aero.data.extrapolation, dataclasses.astuple(s), config.air.density,
                        sorted((n, repr(d)) for n, d in config.dampers.items()),
                        v_range, v_step, SELECTION_VERSION)).encode())
    structure = config.structure
    if structure is not None:  # a span's check depends on its modes (issue 21: was left out)
        for array in (structure.x, structure.shapes, structure.mass, structure.inertia,
                      structure.lateral_mass):
            digest.update(b"-" if array is None else np.ascontiguousarray(array).tobytes())
        digest.update(repr((structure.span, structure.modes)).encode())
    for module in ("aeromodel", "pk", "statespace"):
        digest.update((Path(__file__).parent / f"{module}.py").read_bytes())
    return digest.hexdigest()[:24]


PK_MODULES = ("flutter/aeromodel.py", "flutter/pk.py", "flutter/tracking.py",
              "flutter/modes.py", "flutter/statespace.py", "models/modal.py",
              "models/system.py", "rfa/derivatives.py", "rfa/notation.py", "structure.py")
"""The code a cached p-k check depends on (its key hashes their text)."""


def _pk_key(config: Config, damper, v_range, v_step, gamma) -> str:
    digest = hashlib.sha256(_key(config, v_range, v_step).encode())
    digest.update(repr((damper, gamma, config.static_coefficients,
                        sorted((n, repr(p)) for n, p in config.placements.items()))).encode())
    root = Path(__file__).parents[1]
    for module in PK_MODULES:
        digest.update((root / module).read_bytes())
    return digest.hexdigest()[:24]


def derivative_check_cached(config: Config, damper, statespace: FlutterResult, *,
                            v_step: float = 0.5, gamma: float | None = None,
                            use_cache: bool = True) -> dict | None:
    """:func:`ersa.flutter.derivative_check` (p-k on the raw derivatives beside the
    state-space speed), its p-k result cached on disk beside the fit (keyed by the
    description, the damper, the speeds and the code), so that a warm ``ersa flutter``
    solves no p-k: on a full bridge p-k costs ten thousand eigenvalue problems.

    The cache keeps the figures the check reports (speeds, kind, frequency, the mode and
    p-k's warnings); a p-k that fails is not cached (the check reports why)."""
    if not isinstance(config.aero, DerivativeAero):
        return None
    from ersa.flutter.pk import derivative_check

    v_range = statespace.v_range
    key = _pk_key(config, damper, v_range, v_step, gamma)
    path = cache_dir() / "pkcheck" / f"{key}.json"
    pk = _load_pk(path, v_range) if use_cache else None
    if pk is None:
        pk = _shared_sweep(config, damper, v_range, v_step, gamma) if use_cache else None
        try:
            pk = pk or pk_critical_speed(config, damper, v_range=v_range, v_step=v_step,
                                         gamma=gamma)
        except ErsaError:  # reported by the check itself, which solves it again
            return derivative_check(config, damper, statespace, v_step=v_step, gamma=gamma)
        if use_cache:  # the shared sweep too: a warm run solves no p-k
            fields = ("v_crit", "frequency_hz", "kind", "v_flutter", "v_divergence",
                      "critical_mode", "uncertain", "damper")
            payload = {f: getattr(pk, f) for f in fields} | {
                "labels": list(pk.labels), "warnings": list(pk.warnings)}
            try:
                atomic_write_text(path, json.dumps(payload))
            except (OSError, ErsaError) as exc:  # only costs time
                warn_once("pkcheck-cache", f"the p-k check's cache was not written ({exc})")
    return derivative_check(config, damper, statespace, v_step=v_step, gamma=gamma, pk=pk)


_SWEEPS: dict[str, FlutterResult] = {}
"""The bare deck's p-k of the aerodynamic model's selection (:func:`_select`, over
:data:`V_RANGE`), by :func:`_pk_key`: the p-k check of the same description in the same
process reads it instead of solving p-k again (:func:`_shared_sweep`)."""


def _shared_sweep(config: Config, damper, v_range, v_step: float, gamma
                  ) -> FlutterResult | None:
    """The selection's p-k as the p-k over ``v_range`` would give it, where the two are
    the same: the bare deck (no damper, no arm angle) at the same step from the same lowest
    speed, and the selection's continuation stopped at its first flutter inside
    ``v_range`` with any divergence inside it too. The narrower sweep then visits the same
    speeds up to that stop, and its determinant the same brackets: the same speeds, kind,
    mode and warnings."""
    if damper is not None or gamma is not None or v_step != V_STEP or \
            float(v_range[0]) != V_RANGE[0] or float(v_range[1]) > V_RANGE[1]:
        return None
    wide = _SWEEPS.get(_pk_key(config, None, V_RANGE, V_STEP, None))
    if wide is None or wide.unstable_at_lowest_speed or wide.v_flutter is None:
        return None
    hi = float(v_range[1])
    if wide.speeds.size == 0 or float(wide.speeds[-1]) > hi or \
            (wide.v_divergence is not None and wide.v_divergence > hi):
        return None
    return dataclasses.replace(wide, v_range=(float(v_range[0]), hi), details=dict(wide.details))


def _load_pk(path: Path, v_range) -> FlutterResult | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return FlutterResult(data["v_crit"], data["frequency_hz"], None, np.zeros(0),
                             np.zeros((0, len(data["labels"]))), "pk", tuple(v_range),
                             data["damper"], {"cached": True}, data["kind"],
                             data["v_flutter"], data["v_divergence"], tuple(data["labels"]),
                             data["critical_mode"], bool(data["uncertain"]),
                             tuple(data["warnings"]))
    except Exception:  # a damaged entry is solved again, never trusted
        return None


def aero_model(config: Config, *, v_range: tuple[float, float] = V_RANGE,
               v_step: float = V_STEP, use_cache: bool = True) -> AeroModelRecord:
    """The checked time-domain aerodynamics of a description (see the module's text).

    Parameters
    ----------
    config : Config
    v_range, v_step
        Speeds [m/s] of the check of p-k against the fit.
    use_cache : bool
        Read and write the memory and disk caches.

    Returns
    -------
    AeroModelRecord
        For measured derivatives, ``accepted`` says whether a fit passed; the record
        keeps the closest candidate otherwise (used only with ``[aero] accept_fit``).

    Examples
    --------
    >>> import ersa
    >>> record = ersa.aero_model(ersa.load_config(ersa.example_path()))
    >>> record.kind, record.accepted, record.lags.tolist()
    ('rfa', True, [0.2021, 0.584])
    """
    aero = config.aero
    if isinstance(aero, DerivativeAero) and aero.fitted is not None:
        aero = dataclasses.replace(aero, fitted=None)
        config = dataclasses.replace(config, aero=aero)
    if isinstance(aero, RationalFunctionApproximation):
        return AeroModelRecord(aero, "rfa", candidate="given")
    if isinstance(aero, QuasiSteadyAero):
        return AeroModelRecord(aero.rfa(), "quasi-steady", candidate="exact (no lag)")
    if isinstance(aero, TheodorsenAero):
        from ersa.models.aerodata import aero_fit

        report = aero_fit(aero, config.section, config.air, use_cache)
        return AeroModelRecord(report.rfa, "theodorsen", candidate=f"{aero.lags} lags",
                               max_errors={"max": report.max_rel_error})
    if not isinstance(aero, DerivativeAero):
        raise TypeError(f"unknown aerodynamic model {type(aero).__name__}")
    key = _key(config, v_range, v_step)
    if use_cache and key in _MEMORY:
        return _told_for(_MEMORY[key], aero)
    record = _load(config, key, v_range, v_step) if use_cache else None
    if record is None:
        record = _select(config, v_range, v_step, use_cache)
        if use_cache:
            _store(key, record)
    _MEMORY[key] = record
    return _told_for(record, aero)


def _told_for(record: AeroModelRecord, aero: DerivativeAero) -> AeroModelRecord:
    """The cached record in this description's words: the cache is keyed by the data, not
    by the file or ``accept_fit``, so the messages are stored without the file's name."""
    loop = record.checks.get("closed_loop_warning")
    checks = record.checks if loop is None else (
        record.checks | {"closed_loop_warning": f"{aero.path}: {loop}"})
    return dataclasses.replace(
        record, user_accepted=not record.accepted and aero.accept_fit, checks=checks,
        message=None if record.message is None else f"{aero.path}: {record.message}")


def _select(config: Config, v_range, v_step, use_cache: bool,
            only: Candidate | None = None) -> AeroModelRecord:
    import time

    start = time.perf_counter()
    aero: DerivativeAero = config.aero
    pk = pk_critical_speed(config, None, v_range=v_range, v_step=v_step)
    if (tuple(v_range), v_step) == (V_RANGE, V_STEP):  # for the p-k check: not solved twice
        _SWEEPS[_pk_key(config, None, V_RANGE, V_STEP, None)] = pk
    k_f = pk.details.get("k_crit") if pk.kind == "flutter" else None
    loops = _closed_loop_pk(config, v_range, v_step)
    ks = [k_f] if k_f else []
    ks += [r.details["k_crit"] for r in loops.values() if not isinstance(r, str)
           and r.kind == "flutter" and r.details.get("k_crit")]
    q0 = aero_transfer(aero).q(np.array([K_STATIC]))[0].real
    counts = [aero.lags] if aero.lags_given else list(range(1, TRIED_LAGS + 1))
    ladder = [Candidate(n, *rung) for n in counts for rung in LADDER]
    # the user's own weights and lag bounds replace the ladder's
    own = {"band": None} if aero.fit.weight_range is not None else {}
    own |= {"lag_band": None} if aero.fit.lag_bounds is not None else {}
    ladder = list(dict.fromkeys(dataclasses.replace(c, **own) for c in ladder))
    if only is not None:
        ladder = [only]
    tried: list[str] = []
    best = None  # the closest candidate
    bare_only = None  # the first that passes the bare deck's checks, not every loop's
    position = 0
    while position < len(ladder):
        candidate = ladder[position]
        position += 1
        try:
            report, constraints = _fit(config, candidate, ks, q0, use_cache)
        except ErsaError as exc:
            tried.append(f"{candidate.describe()}: the fit fails ({exc})")
            continue
        fitted = _with_fit(config, report.rfa)
        fit, check = _against_pk(fitted, None, pk, v_range, v_step)
        problem = check.pop("problem")
        if problem is None:
            problem = compare_modes(fit, pk)
            if problem is not None and not constraints.no_mass_term:
                # the speeds are right but a mode is not (the fit's A2 mass shifts it):
                # the same options without the aerodynamic mass, tried next (with the
                # quasi-steady extrapolation the table's forces vanish in still air, and
                # so do the fit's when A2 = 0)
                massless = dataclasses.replace(candidate, mass_term=False)
                if massless not in ladder:
                    ladder.insert(position, massless)
            problem = problem or mass_problem(report.rfa, constraints)
        closed = {}
        loop_problem = None
        if problem is None:
            closed = _closed_loop(config, fitted, loops, v_range, v_step)
            bad = [f"{n}: {c['problem']}" for n, c in closed.items()
                   if c.get("checked") and c["problem"]]
            loop_problem = "; ".join(f"closed loop {b}" for b in bad) or None
        checks = check | {"closed_loop": closed}
        entry = (candidate, report, _distance(fit, pk), checks, problem, loop_problem)
        if problem is None and loop_problem is None:
            best = entry
            break
        if problem is None and bare_only is None:
            bare_only = entry
        if best is None or _distance(fit, pk) < best[2]:
            best = entry
        tried.append(f"{candidate.describe()}: {problem or loop_problem}")
    if best is None:
        raise ErsaError(f"{aero.path}: aero: no RFA could be fitted: " + "; ".join(tried))
    if best[4] is not None or best[5] is not None:
        best = bare_only or best
    candidate, report, _, checks, problem, loop_problem = best
    at, worst = element_errors(report.rfa, aero.data, k_f)
    message = None
    if problem is not None:
        message = _refusal(checks, tried, v_range)
    elif loop_problem is not None:
        # the bare deck passes: used, and every run warns of the closed loop
        checks["closed_loop_warning"] = (
            f"aero: the checked RFA ({candidate.describe()}) reproduces p-k for "
            f"the bare deck but not every closed loop: {loop_problem}")
    return AeroModelRecord(report.rfa, "fitted", problem is None, False, candidate.describe(),
                           tuple(tried), at, worst, checks, message,
                           time.perf_counter() - start)


def _distance(fit: FlutterResult, pk: FlutterResult) -> float:
    if fit.v_crit is None or pk.v_crit is None:
        return math.inf if (fit.v_crit is None) != (pk.v_crit is None) else 0.0
    return abs(fit.v_crit - pk.v_crit) / pk.v_crit


def _refusal(checks: dict, tried: list[str], v_range) -> str:
    def speed(v):
        return f"no instability in {v_range[0]:g}-{v_range[1]:g} m/s" if v is None \
            else f"{v:.2f} m/s"

    pk, fit = checks["pk"], checks["fit"]
    return (f"aero: no RFA reproduces p-k on the raw derivatives (p-k "
            f"{speed(pk['v_crit'])}, the closest fit: {speed(fit['v_crit'])}; tried "
            f"{len(tried)}: {'; '.join(tried)})")


def _store(key: str, record: AeroModelRecord) -> None:
    payload = record.summary() | {"rfa": {k: np.asarray(v).tolist() for k, v in
                                          record.rfa.to_table().items() if k != "model"},
                                  "seconds": record.seconds}
    try:
        atomic_write_text(cache_dir() / "aeromodel" / f"{key}.json", json.dumps(payload))
    except (OSError, ErsaError) as exc:  # a cache that cannot be written only costs time
        warn_once("aeromodel-cache", f"the aerodynamic model's cache was not written ({exc}); "
                                     "the fit is checked again in the next run")


def _load(config: Config, key: str, v_range, v_step) -> AeroModelRecord | None:
    path = cache_dir() / "aeromodel" / f"{key}.json"
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        table = data["rfa"]
        rfa = RationalFunctionApproximation(
            lags=np.array(table["R"], dtype=float), source=f"{config.aero.path} (fitted)",
            **{name: np.array(table[name], dtype=float) for name in ("A0", "A1", "A2", "D",
                                                                      "E")})
        return AeroModelRecord(rfa, data["kind"], bool(data["accepted"]),
                               bool(data["user_accepted"]), data["candidate"],
                               tuple(data["tried"]), data["errors_at_flutter"],
                               data["max_errors"], data["checks"], data["message"],
                               float(data.get("seconds", 0.0)))
    except Exception:  # a damaged cache entry is recomputed, never trusted
        return None


def with_aero_model(config: Config, job: str | None = None) -> Config:
    """The description with its checked RFA in place (:attr:`DerivativeAero.fitted`), so
    that :func:`ersa.models.build_model` and every analysis use it.

    Parameters
    ----------
    config : Config
    job : str, optional
        Time-domain or design work (``"simulate"``, ``"design"`` …): a fit that failed
        the checks is refused (:class:`~ersa.errors.ErsaError`, the one line of
        :attr:`AeroModelRecord.message`) unless ``[aero] accept_fit = true``, which turns
        the refusal into a warning on every run. ``None``: only the warning (frequency
        domain: ``flutter`` prints both methods).
    """
    aero = config.aero
    if not isinstance(aero, DerivativeAero) or aero.fitted is not None:
        return config  # nothing to fit, or resolved (and said so) already
    record = aero_model(config)
    loop = record.checks.get("closed_loop_warning")
    if loop and f"ersa: warning: {loop}" not in _WARNED:
        _WARNED.add(f"ersa: warning: {loop}")
        print(f"ersa: warning: {loop}", file=sys.stderr)
    if not record.accepted:
        if job is not None and not aero.accept_fit:
            raise ErsaError(f"{record.message}; {job} refused: set [aero] accept_fit = true "
                            "to use this fit anyway")
        line = f"ersa: warning: {record.message}" + (
            "; used because [aero] accept_fit = true" if aero.accept_fit else "")
        if line not in _WARNED:  # once per run, on every run
            _WARNED.add(line)
            print(line, file=sys.stderr)
    if aero.fitted is record.rfa:
        return config
    return dataclasses.replace(config, aero=dataclasses.replace(aero, fitted=record.rfa))


def build_model(config: Config, damper=None, *, job: str | None = "the time-domain model",
                **options) -> BridgeModel:
    """:func:`ersa.models.build_model` on the description's checked aerodynamics
    (:func:`with_aero_model`); the flat ``ersa.build_model``.

    A fit that failed its checks is refused (``job``; None: a warning only) unless the
    description accepts it. Keyword options are those of :func:`ersa.models.build_model`.

    Examples
    --------
    >>> import ersa
    >>> ersa.build_model(ersa.load_config(ersa.example_path()), "era").state_names[:2]
    ('h', 'alpha')
    """
    if options.get("aerodynamics", True):
        config = with_aero_model(config, job)
    return _build_model(config, damper, **options)


def fit_quality(config: Config) -> dict | None:
    """How the description's RFA fits its own derivatives: ``error_at(k)`` (the largest
    element error at k = ωb/U, against the closed form for Theodorsen's plate),
    ``k_range`` of the data and ``max_rel_error`` over its points; None when nothing is
    fitted (a given RFA, quasi-steady aerodynamics)."""
    from ersa.rfa.fitting import fit_error_at

    aero = config.aero
    if isinstance(aero, DerivativeAero):
        rfa, data, truth = aero_model(config).rfa, aero.data, None
    elif isinstance(aero, TheodorsenAero):
        from ersa.models.aerodata import aero_fit

        report = aero_fit(aero, config.section, config.air)
        rfa, data, truth = report.rfa, report.data, aero.transfer
    else:
        return None
    worst = element_errors(rfa, data, None)[1]
    return {"error_at": lambda k: fit_error_at(rfa, data, k, truth),
            "k_range": [float(data.k[0]), float(data.k[-1])],
            "max_rel_error": max(worst.values())}
