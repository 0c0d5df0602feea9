"""Buffeting response as an H2 norm: RMS of the deck rotation (J3), of the inputs and of
the control power (J9/J10 proxies) from the linearised closed loop and the wind spectrum.

The wind model is the one :func:`ersa.wind.generate_wind` draws: the one-sided spectrum
S(f) of :mod:`ersa.wind.spectra` kept on the band [f_min, f_max] and rescaled so that the
band holds the whole variance σ² = (Tu v)² (Eq. 23). Two ways to the variance of a linear
output y = C x of ẋ = A x + B_w w (docs/design.md, "H2 performance"):

- **exact integral**: σ_y² = ∫ |H(i 2π f)|² S_band(f) df over the band, H = C (sI − A)⁻¹ B_w,
  by adaptive quadrature split at the modes' frequencies;
- **shaping filter**: a rational, stable, minimum-phase G(s) of relative degree 2 fitted to
  |G(i 2π f)|² = S_band(f) / 2 (the two-sided density of unit-intensity white noise, since
  σ² = (1/2π) ∫ |G|² dω), in series with the loop; then σ_y² = C P Cᵀ with
  A_a P + P A_aᵀ + B_a B_aᵀ = 0 (``scipy.linalg.solve_continuous_lyapunov``). This is the
  form a tuning problem differentiates (:mod:`ersa.design.tune`).

The filter cannot copy the record's sharp cut-off at f_max; its target carries a smooth
first-order roll-off at 3 f_max instead (:data:`ROLL_OFF`). With relative degree 2, ẇ has
a finite variance, which MEMD's power needs; figures that depend on content near and
above f_max (the power of MEMD) are proxies for this reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, linalg, optimize

from ersa.errors import ErsaError
from ersa.flutter.statespace import coupled_states, operating_point, state_matrices
from ersa.models.system import BridgeModel
from ersa.wind.spectra import Spectrum, spectrum_by_name
from ersa.wind.synthesis import SCENARIO_CUTOFF

FILTER_ORDER = 8
"""Poles of the shaping filter (with FILTER_ORDER − 2 zeros)."""

ROLL_OFF = 3.0
"""The filter's target is S_band / (1 + (f / (ROLL_OFF f_max))²): smooth, within 0.5 % of
S below f_max / 4, and falling fast enough beyond f_max for a finite variance of ẇ."""


@dataclass(frozen=True)
class Turbulence:
    """The along-wind fluctuation of a buffeting scenario, as a linear analysis sees it.

    Parameters
    ----------
    mean_speed : float
        v [m/s].
    turbulence_intensity : float
        Tu = σ / v [-].
    spectrum : str or Spectrum
        "davenport" (default), "kaimal", "vonkarman" or a :class:`~ersa.wind.Spectrum`.
    f_min, f_max : float
        The band [Hz] (the scenarios' 1 Hz by default); it holds the whole variance.
    """

    mean_speed: float
    turbulence_intensity: float
    spectrum: str | Spectrum = "davenport"
    f_min: float = 0.0
    f_max: float = SCENARIO_CUTOFF

    def __post_init__(self) -> None:
        if not (self.mean_speed > 0 and math.isfinite(self.mean_speed)):
            raise ErsaError(f"the mean wind speed must be positive, got {self.mean_speed:g}")
        if not (self.turbulence_intensity >= 0 and math.isfinite(self.turbulence_intensity)):
            raise ErsaError("the turbulence intensity must be finite and not negative, got "
                            f"{self.turbulence_intensity:g}")
        if not (0 <= self.f_min < self.f_max and math.isfinite(self.f_max)):
            raise ErsaError(f"the band must satisfy 0 <= f_min < f_max, got {self.f_min:g} "
                            f"{self.f_max:g} Hz")

    @property
    def shape(self) -> Spectrum:
        s = self.spectrum
        return s if isinstance(s, Spectrum) else spectrum_by_name(s)

    @property
    def sigma(self) -> float:
        """σ = Tu v [m/s]."""
        return self.turbulence_intensity * self.mean_speed

    def band_fraction(self) -> float:
        """Share of the spectrum's variance inside [f_min, f_max]."""
        x = self.shape

        def in_log(lnf: float) -> float:
            return float(x.normalised(math.exp(lnf), self.mean_speed))

        lo = math.log(max(self.f_min, 1e-9))
        value, _ = integrate.quad(in_log, lo, math.log(self.f_max), limit=200)
        return value

    def density(self, f: np.ndarray) -> np.ndarray:
        """S_band(f) [(m/s)²/Hz]: zero outside the band, σ² in all."""
        f = np.asarray(f, dtype=float)
        inside = (f >= self.f_min) & (f <= self.f_max)
        s = self.shape.density(f, self.mean_speed, self.sigma) / self.band_fraction()
        return np.where(inside, s, 0.0)


@dataclass(frozen=True, eq=False)
class ShapingFilter:
    """ẋ_f = A x_f + B ξ, w = C x_f with unit-intensity white noise ξ [m/s per √Hz-ish].

    Attributes
    ----------
    A, B, C : numpy.ndarray
        (n, n), (n, 1), (1, n); C B = 0 (relative degree 2).
    poles, zeros : numpy.ndarray
        The real poles and zeros of G(s) [rad/s], all negative.
    gain : float
    max_error : float
        max |Ĝ|²/|G|² − 1 over the band where the spectrum holds its variance.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    poles: np.ndarray
    zeros: np.ndarray
    gain: float
    max_error: float
    turbulence: Turbulence = field(repr=False, default=None)

    def response(self, f: np.ndarray) -> np.ndarray:
        """G(i 2π f)."""
        s = 2j * math.pi * np.asarray(f, dtype=float)
        num = np.prod([s - z for z in self.zeros], axis=0) if self.zeros.size else 1.0
        return self.gain * num / np.prod([s - p for p in self.poles], axis=0)

    def variance(self) -> float:
        """Variance of w [(m/s)²] by the filter's own Lyapunov equation."""
        P = linalg.solve_continuous_lyapunov(self.A, -self.B @ self.B.T)
        return float((self.C @ P @ self.C.T)[0, 0])


def _grid(turbulence: Turbulence) -> tuple[np.ndarray, np.ndarray]:
    """Fitting frequencies [Hz] and the target |G|² on them."""
    x = turbulence.shape
    lo = max(turbulence.f_min, 1e-3 * turbulence.mean_speed / x.length)
    f = np.geomspace(lo, 10 * turbulence.f_max, 400)
    band = turbulence.shape.density(f, turbulence.mean_speed, turbulence.sigma) \
        / turbulence.band_fraction()
    return f, 0.5 * band / (1 + (f / (ROLL_OFF * turbulence.f_max)) ** 2)


def fit_shaping_filter(turbulence: Turbulence, order: int = FILTER_ORDER) -> ShapingFilter:
    """A rational shaping filter whose output has the spectrum of ``turbulence``.

    Real poles and zeros (log-parametrised, so stable and minimum phase) and a gain are
    fitted by least squares on log |G|², weighted by each frequency's share f S(f) of the
    variance (plus a floor), so that accuracy goes where the variance is.

    Examples
    --------
    >>> g = fit_shaping_filter(Turbulence(35.0, 0.05))
    >>> bool(1.0 < g.variance() / 1.75**2 < 1.06), bool(g.max_error < 0.05)
    (True, True)
    """
    if order < 2:
        raise ErsaError(f"the shaping filter needs at least 2 poles, got {order}")
    f, target = _grid(turbulence)
    log_target = np.log(target)
    n, m = order, order - 2
    s = 2j * math.pi * f
    energy = f * target
    weight = 0.3 + np.sqrt(energy / energy.max())

    def log_magnitude(p: np.ndarray) -> np.ndarray:
        poles, zeros = np.exp(p[1:n + 1]), np.exp(p[n + 1:])
        num = np.sum([np.log(np.abs(s + z) ** 2) for z in zeros], axis=0) if m else 0.0
        den = np.sum([np.log(np.abs(s + q) ** 2) for q in poles], axis=0)
        return 2 * p[0] + num - den

    top = 2 * math.pi * turbulence.f_max
    # poles and zeros within a decade of the fitted band: none escapes to infinity
    lower = np.r_[-np.inf, np.full(n + m, math.log(0.2 * math.pi * f[0]))]
    upper = np.r_[np.inf, np.full(n + m, math.log(20 * math.pi * f[-1]))]
    best = None
    for spread in (1.0, 3.0, 0.3):  # a few interleavings of poles and zeros: LSQ is local
        p0 = np.concatenate([[0.0], np.log(np.geomspace(2 * math.pi * f[0], top, n)),
                             np.log(np.geomspace(2 * spread * math.pi * f[0], top / 3, m))])
        p0[0] = 0.5 * np.median(log_target - log_magnitude(p0))
        fit = optimize.least_squares(lambda p: weight * (log_magnitude(p) - log_target),
                                     np.clip(p0, lower, upper), bounds=(lower, upper))
        if best is None or fit.cost < best.cost:
            best = fit
    fit = best
    poles, zeros, gain = -np.exp(fit.x[1:n + 1]), -np.exp(fit.x[n + 1:]), math.exp(fit.x[0])
    ratio = np.exp(log_magnitude(fit.x) - log_target)
    relevant = (energy > 1e-3 * energy.max()) & (f <= turbulence.f_max / 4)
    A, B, C = _cascade(poles, zeros, gain)
    return ShapingFilter(A, B, C, poles, zeros, gain,
                         float(np.max(np.abs(ratio[relevant] - 1))), turbulence)


def _cascade(poles: np.ndarray, zeros: np.ndarray, gain: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A triangular realisation of gain ∏(s − z)/∏(s − p): two strictly proper sections
    1/(s − p) first, then the sections (s − z)/(s − p) = 1 + (p − z)/(s − p). Better
    conditioned than a companion form when the poles span decades."""
    n = poles.size
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    row, direct = np.zeros(n), gain  # the running output: row · x + direct · ξ
    for i, p in enumerate(poles):
        A[i] += row
        A[i, i] += p
        B[i, 0] = direct
        strict = i < n - zeros.size
        c, d = (1.0, 0.0) if strict else (p - zeros[i - (n - zeros.size)], 1.0)
        row = d * row
        row[i] += c
        direct *= d
    return A, B, row.reshape(1, n)


def augment(A: np.ndarray, B_w: np.ndarray, shaping: ShapingFilter
            ) -> tuple[np.ndarray, np.ndarray]:
    """The loop in series with the filter: (A_a, B_a) on the state (x, x_f)."""
    n, nf = A.shape[0], shaping.A.shape[0]
    A_a = np.block([[A, B_w.reshape(n, 1) @ shaping.C], [np.zeros((nf, n)), shaping.A]])
    return A_a, np.vstack([np.zeros((n, 1)), shaping.B])


def leaky(A: np.ndarray, shaping: ShapingFilter) -> np.ndarray:
    """A with a slight leak on the states that feed back nowhere (a free rotor's angle
    and rate, :func:`~ersa.flutter.statespace.coupled_states`), whose zero eigenvalues
    would leave the Lyapunov equation singular. The leak, a tenth of the filter's slowest
    pole, lies below every frequency the wind carries, so such a state follows its
    forcing (RMD: γ̇ = gain α) in the band and only its drift is bounded."""
    free = np.setdiff1d(np.arange(A.shape[0]), coupled_states(A))
    if free.size == 0:
        return A
    A = A.copy()
    A[free, free] -= 0.1 * np.min(np.abs(shaping.poles))
    return A


def stationary_covariance(A: np.ndarray, B_w: np.ndarray, shaping: ShapingFilter) -> np.ndarray:
    """P of A_a P + P A_aᵀ + B_a B_aᵀ = 0 for the augmented state (x, x_f); free states
    get the leak of :func:`leaky`."""
    A = leaky(A, shaping)
    if np.max(np.linalg.eigvals(A).real) >= 0:
        raise ErsaError("the closed loop is not stable at this speed: no stationary response")
    A_a, B_a = augment(A, B_w, shaping)
    return linalg.solve_continuous_lyapunov(A_a, -B_a @ B_a.T)


def h2_variance(A: np.ndarray, B_w: np.ndarray, C: np.ndarray, shaping: ShapingFilter
                ) -> np.ndarray:
    """diag(C P Cᵀ): the variances of the outputs y = C x under the filtered wind."""
    P = stationary_covariance(A, B_w, shaping)[:A.shape[0], :A.shape[0]]
    C = np.atleast_2d(C)
    return np.einsum("ij,jk,ik->i", C, P, C)


def spectral_variance(A: np.ndarray, B_w: np.ndarray, C: np.ndarray, turbulence: Turbulence
                      ) -> np.ndarray:
    """∫ |H(i 2π f)|² S_band(f) df of each output of y = C x (the exact cross-check).

    Examples
    --------
    A first-order loop ẋ = −x + w, against the shaping filter's Lyapunov value:

    >>> t = Turbulence(35.0, 0.05)
    >>> A, B, C = np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]])
    >>> exact = spectral_variance(A, B, C, t)[0]
    >>> bool(abs(h2_variance(A, B, C, fit_shaping_filter(t))[0] / exact - 1) < 0.02)
    True
    """
    C = np.atleast_2d(C)
    n = A.shape[0]
    b = B_w.reshape(n)
    scale = turbulence.sigma**2 / turbulence.band_fraction()
    x, v = turbulence.shape, turbulence.mean_speed

    def integrand(lnf: float, row: int) -> float:
        f = math.exp(lnf)
        h = C[row] @ np.linalg.solve(2j * math.pi * f * np.eye(n) - A, b)
        return abs(h) ** 2 * scale * float(x.normalised(f, v))  # S df = [f S] d ln f

    lo = math.log(max(turbulence.f_min, 1e-4 * v / x.length))
    hi = math.log(turbulence.f_max)
    modes = np.abs(np.linalg.eigvals(A).imag) / (2 * math.pi)
    breaks = sorted({math.log(f) for f in modes if f > 0 and lo < math.log(f) < hi})
    edges = [lo, *breaks, hi]
    out = np.zeros(C.shape[0])
    for row in range(C.shape[0]):
        for a, b_ in zip(edges[:-1], edges[1:], strict=True):
            out[row] += integrate.quad(integrand, a, b_, args=(row,), limit=400,
                                       epsrel=1e-8)[0]
    return out


@dataclass(frozen=True, eq=False)
class BuffetingRMS:
    """RMS figures of the linear buffeting response.

    Attributes
    ----------
    sigma_alpha : float
        σ_α [rad] (J3 = σ_α,c / σ_α,uc).
    sigma_inputs : dict
        σ of each damper input, in its SI unit.
    peak_inputs : dict
        Davenport's expected peak g σ of each input over ``duration``, g = √(2 ln νT) +
        0.5772 / √(2 ln νT), ν = σ_u̇ / (2π σ_u) the mean up-crossing rate.
    mean_power : float
        E|W_c| [W/m] of the damper's own ``power`` output over the Gaussian stationary
        response, by Monte Carlo on the covariance (fixed seed); J9 proxy = T E|W_c|.
    peak_power : float
        Quantile 1 − 1/N of |W_c| with N = ν_α T response cycles in ``duration`` (J10 proxy).
    j9_proxy : float
        duration · mean_power [J/m].
    """

    sigma_alpha: float
    sigma_inputs: dict[str, float]
    peak_inputs: dict[str, float]
    mean_power: float
    peak_power: float
    j9_proxy: float
    duration: float
    wind_speed: float

    def summary(self) -> dict:
        return {"sigma_alpha": self.sigma_alpha, "sigma_inputs": self.sigma_inputs,
                "peak_inputs": self.peak_inputs, "mean_power": self.mean_power,
                "peak_power": self.peak_power, "J9_proxy": self.j9_proxy,
                "duration": self.duration, "wind_speed": self.wind_speed}


def _peak_factor(cycles: float) -> float:
    if cycles <= 1:
        return 1.0
    root = math.sqrt(2 * math.log(cycles))
    return root + 0.5772 / root


def buffeting_rms(model: BridgeModel, turbulence: Turbulence, *, duration: float = 300.0,
                  shaping: ShapingFilter | None = None, samples: int = 20000,
                  gamma: float | None = None) -> BuffetingRMS:
    """σ_α, the input RMS and peaks and the control-power proxies of ``model`` in
    ``turbulence`` at its mean speed, from the closed loop linearised at
    :func:`~ersa.flutter.operating_point` (``gamma`` for ERA's arms).

    Examples
    --------
    >>> import ersa
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()), "rmd")
    >>> rms = buffeting_rms(model, Turbulence(35.0, 0.05))
    >>> bool(0 < rms.sigma_alpha < 0.01), sorted(rms.sigma_inputs)
    (True, ['Mc'])
    """
    from ersa.models.linear import control_gain

    v = turbulence.mean_speed
    x0 = operating_point(model, gamma)
    A, B_w, _ = state_matrices(model, v, x0)
    shaping = shaping or fit_shaping_filter(turbulence)
    P = stationary_covariance(A, B_w, shaping)
    n = A.shape[0]
    ia = model.index("alpha")
    sigma_alpha = math.sqrt(P[ia, ia])
    A_a = augment(leaky(A, shaping), B_w, shaping)[0]
    # inputs u = K x and their rates K A_a x (K from the control law's Jacobian)
    K = control_gain(model, x0)
    K_a = np.hstack([K, np.zeros((K.shape[0], shaping.A.shape[0]))])
    sigma_u = np.sqrt(np.einsum("ij,jk,ik->i", K_a, P, K_a))
    sigma_udot = np.sqrt(np.einsum("ij,jk,ik->i", K_a @ A_a, P, K_a @ A_a))
    sigma_inputs, peak_inputs = {}, {}
    for name, s, sd in zip(model.input_names, sigma_u, sigma_udot, strict=True):
        sigma_inputs[name] = float(s)
        rate = sd / (2 * math.pi * s) if s > 0 else 0.0
        peak_inputs[name] = float(_peak_factor(rate * duration) * s)
    # power: the damper's own |W_c| at Gaussian samples of (x, w, ẇ) (ẇ = C_f A_f x_f)
    rng = np.random.default_rng(0)
    L = np.linalg.cholesky(P + 1e-30 * np.eye(P.shape[0]) * np.trace(P))
    z = L @ rng.standard_normal((P.shape[0], samples))
    w = (shaping.C @ z[n:]).ravel()
    wdot = (shaping.C @ shaping.A @ z[n:]).ravel()
    states = z[:n] + x0[:, None]
    y = np.array(model.outputs.map(samples)(states, w, wdot, v))
    power = np.abs(y[model.output_names.index("power")])
    alpha_rate = math.sqrt((A_a @ P @ A_a.T)[ia, ia])
    cycles = alpha_rate / (2 * math.pi * sigma_alpha) * duration
    peak = float(np.quantile(power, 1 - 1 / cycles)) if cycles > 1 else float(power.max())
    mean_power = float(power.mean())
    return BuffetingRMS(sigma_alpha, sigma_inputs, peak_inputs, mean_power, peak,
                        duration * mean_power, duration, v)


def output_matrix(model: BridgeModel, names: Sequence[str]) -> np.ndarray:
    """Rows selecting the named states of ``model``.

    Examples
    --------
    >>> import ersa
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()))
    >>> output_matrix(model, ["alpha"]).tolist()
    [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]
    """
    C = np.zeros((len(names), model.n_states))
    for row, name in enumerate(names):
        C[row, model.index(name)] = 1.0
    return C
