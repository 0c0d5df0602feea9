"""Aerodynamic admittance |χ(k)|² of the buffeting load, as a rational filter in time.

The quasi-steady buffeting load (docs/turbulence.md) follows the gust without lag; a deck
of chord B = 2b feels gusts shorter than itself only partly. The admittance scales the
load spectrum by |χ(k)|² at the reduced frequency k = ω b / v (half-chord, as the RFA):

* ``"sears"``: Sears' function of a thin aerofoil in a sinusoidal vertical gust,
  φ(k) = [J0(k) − i J1(k)] C(k) + i J1(k), with Theodorsen's
  C(k) = H1⁽²⁾(k) / [H1⁽²⁾(k) + i H0⁽²⁾(k)] (Hankel functions of the second kind);
* ``"liepmann"``: Liepmann's approximation (1952) of its square,
  |χ|² ≈ 1 / (1 + 2π k) = 1 / (1 + 2π² f B / v);
* a user table of (k, |χ|²).

Time domain: ersa fits a minimum-phase filter of order n in the reduced Laplace variable
s̄ = s b / v,

    H(s̄) = Π_i (p_i / z_i) (s̄ + z_i) / (s̄ + p_i),   p_i, z_i > 0   (H(0) = 1),

by least squares on log |H(ik)|² − log |χ(k)|² over log-spaced k in the fit band
(10⁻³ … 10 by default). Real positive poles and zeros make it stable with a stable inverse
at every v. The fit's largest relative error in |χ|² over the band is kept as
:attr:`RationalAdmittance.max_error`: with n = 4, 3.1 % against Liepmann and 2.3 %
against Sears (n = 3: 8 % and 6 %; n = 5: 1.3 % and 0.9 %).
:meth:`RationalAdmittance.apply` discretises the filter for the record's dt (bilinear
transform, second-order sections) and runs it along time on every station at once,
starting in steady state at the first sample. The same admittance is applied to u and w
and to lift, moment and drag, as in Davenport's treatment of bridges.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal
from scipy.special import hankel2, jv

from ersa.errors import SimulationError

__all__ = ["ADMITTANCE_BAND", "ADMITTANCE_ORDER", "RationalAdmittance", "admittance_by_name",
           "fit_admittance", "liepmann", "sears"]

ADMITTANCE_ORDER = 4
"""Default number of poles (and zeros) of the rational fit."""
ADMITTANCE_BAND = (1e-3, 10.0)
"""Default fit band of the reduced frequency k = ω b / v [-]."""


def sears(k: float | np.ndarray) -> np.ndarray:
    """Sears' function φ(k) [-] (complex) at reduced frequencies k = ω b / v > 0.

    Examples
    --------
    >>> round(float(abs(sears(1.0)) ** 2), 4), round(float(liepmann(1.0)), 4)
    (0.1518, 0.1373)
    """
    k = np.asarray(k, dtype=float)
    if not np.all(np.isfinite(k) & (k > 0)):
        raise SimulationError("Sears' function needs positive finite reduced frequencies")
    h0, h1 = hankel2(0, k), hankel2(1, k)
    theodorsen = h1 / (h1 + 1j * h0)
    return ((jv(0, k) - 1j * jv(1, k)) * theodorsen + 1j * jv(1, k))[()]


def liepmann(k: float | np.ndarray) -> np.ndarray:
    """Liepmann's |χ(k)|² ≈ 1 / (1 + 2π k) [-], k = ω b / v.

    Examples
    --------
    >>> float(liepmann(0.0))
    1.0
    """
    return (1.0 / (1.0 + 2.0 * math.pi * np.asarray(k, dtype=float)))[()]


@dataclass(frozen=True)
class RationalAdmittance:
    """A fitted rational admittance H(s̄), s̄ = s b / v (module docstring).

    Attributes
    ----------
    poles, zeros : tuple of float
        p_i, z_i > 0 in the reduced variable [-].
    max_error : float
        Largest |H(ik)|² / |χ(k)|² − 1 over the fit band [-].
    band : tuple of float
        Fit band of k [-].
    name : str
        "sears", "liepmann" or "table".
    """

    poles: tuple[float, ...]
    zeros: tuple[float, ...]
    max_error: float
    band: tuple[float, float] = ADMITTANCE_BAND
    name: str = "table"

    @property
    def gain(self) -> float:
        """Π p_i / z_i, so that H(0) = 1."""
        return float(np.prod(self.poles) / np.prod(self.zeros))

    def response(self, k: float | np.ndarray) -> np.ndarray:
        """H(ik) [-] (complex) at reduced frequencies k."""
        s = 1j * np.asarray(k, dtype=float)[..., None]
        return (self.gain * np.prod((s + np.array(self.zeros)) / (s + np.array(self.poles)),
                                    axis=-1))[()]

    def magnitude_squared(self, k: float | np.ndarray) -> np.ndarray:
        """|H(ik)|² [-], the fitted |χ(k)|²."""
        return (np.abs(self.response(k)) ** 2)[()]

    def sos(self, half_width: float, mean_speed: float, dt: float) -> np.ndarray:
        """Second-order sections of the discrete filter for a record of step dt [s]
        (bilinear transform of H(s b / v), poles −p_i v / b [1/s])."""
        scale = float(mean_speed) / float(half_width)
        if not (scale > 0 and math.isfinite(scale) and dt > 0):
            raise SimulationError("the admittance filter needs v > 0, b > 0 and dt > 0")
        zeros = -scale * np.array(self.zeros)
        poles = -scale * np.array(self.poles)
        z, p, g = scipy.signal.bilinear_zpk(zeros, poles, self.gain, 1.0 / float(dt))
        return scipy.signal.zpk2sos(z, p, g)

    def apply(self, signal: np.ndarray, dt: float, half_width: float,
              mean_speed: float) -> np.ndarray:
        """The filtered fluctuation, along axis 0 (time) of ``signal`` (n,) or (n, N).

        Parameters
        ----------
        signal : numpy.ndarray
            u or w [m/s] sampled at dt.
        dt : float
            Sample interval [s].
        half_width : float
            b [m].
        mean_speed : float
            v [m/s].

        Examples
        --------
        A constant gust passes unchanged (H(0) = 1):

        >>> chi = admittance_by_name("liepmann")
        >>> float(chi.apply(np.ones(50), 0.02, 15.5, 35.0)[-1].round(9))
        1.0
        """
        x = np.asarray(signal, dtype=float)
        sos = self.sos(half_width, mean_speed, dt)
        zi = scipy.signal.sosfilt_zi(sos)
        zi = zi.reshape(zi.shape + (1,) * (x.ndim - 1)) * x[:1]
        return scipy.signal.sosfilt(sos, x, axis=0, zi=zi)[0]


def fit_admittance(k: np.ndarray, chi2: np.ndarray, order: int = ADMITTANCE_ORDER,
                   name: str = "table") -> RationalAdmittance:
    """Fit H(s̄) of ``order`` poles and zeros to |χ|² at reduced frequencies k.

    Parameters
    ----------
    k : array
        Reduced frequencies ω b / v [-], positive, increasing.
    chi2 : array
        |χ(k)|² [-], positive, 1 at k → 0 (H(0) = 1 is imposed).
    order : int
        Number of poles and of zeros.
    name : str
        Kept as the result's name.

    Examples
    --------
    >>> k = np.geomspace(1e-3, 10.0, 200)
    >>> fit = fit_admittance(k, liepmann(k), 3)
    >>> len(fit.poles), fit.max_error < 0.1
    (3, True)
    """
    k = np.asarray(k, dtype=float).reshape(-1)
    chi2 = np.asarray(chi2, dtype=float).reshape(-1)
    if k.size != chi2.size or k.size < 2 * order + 1 or not (
            np.all(np.isfinite(k) & (k > 0)) and np.all(np.diff(k) > 0)
            and np.all(np.isfinite(chi2) & (chi2 > 0))):
        raise SimulationError(f"an admittance table needs at least {2 * order + 1} rows of "
                              "positive increasing k and positive |chi|^2")
    if not (isinstance(order, int) and order >= 1):
        raise SimulationError(f"the admittance order must be a positive integer, got {order!r}")
    log_target = np.log(chi2)

    def model(p: np.ndarray) -> RationalAdmittance:
        return RationalAdmittance(tuple(np.exp(p[:order])), tuple(np.exp(p[order:])), 0.0,
                                  (float(k[0]), float(k[-1])), name)

    def residual(p: np.ndarray) -> np.ndarray:
        return np.log(model(p).magnitude_squared(k)) - log_target

    # Poles spread over the band, zeros a few times above them (a falling magnitude). The
    # problem has several local optima, and from one start a change in the last bit of
    # the data (another CPU's exp and log) moved the table of test_wind_field from 0.16 %
    # to 0.44 %: the lowest of a few spreads is kept.
    best = None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for low, high, zeros in ((50, 2, None), (50, 2, 4), (20, 5, 2), (100, 1, 8),
                                 (10, 10, 3)):
            poles = np.geomspace(k[0] * low, k[-1] / high, order)
            above = (np.geomspace(k[0] * 200, k[-1] * 2, order) if zeros is None
                     else poles * zeros)
            solution = scipy.optimize.least_squares(
                residual, np.log(np.concatenate([poles, above])), method="lm")
            if np.isfinite(solution.cost) and (best is None or solution.cost < best.cost):
                best = solution
    if best is None:
        raise SimulationError(f"the admittance fit of {name!r} found no finite optimum")
    fit = model(best.x)
    error = float(np.max(np.abs(fit.magnitude_squared(k) / chi2 - 1.0)))
    return RationalAdmittance(tuple(sorted(fit.poles)), tuple(sorted(fit.zeros)), error,
                              fit.band, name)


@functools.lru_cache(maxsize=8)
def admittance_by_name(name: str, order: int = ADMITTANCE_ORDER) -> RationalAdmittance:
    """The rational fit of ``"sears"`` or ``"liepmann"`` over :data:`ADMITTANCE_BAND`
    (cached).

    Examples
    --------
    >>> fit = admittance_by_name("sears")
    >>> fit.max_error < 0.05
    True
    """
    k = np.geomspace(*ADMITTANCE_BAND, 300)
    if name == "sears":
        return fit_admittance(k, np.abs(sears(k)) ** 2, order, "sears")
    if name == "liepmann":
        return fit_admittance(k, liepmann(k), order, "liepmann")
    raise SimulationError(f"unknown admittance {name!r}; choose sears or liepmann (or a "
                          "table through fit_admittance)")
