"""Synthesis of along-wind fluctuation records u(t) [m/s] from a target spectrum S(f).

Two spectral-representation methods, both with deterministic amplitudes √(2 S Δf) and
random phases φ drawn from a :class:`numpy.random.Generator` (PCG64, ``default_rng``):

* :func:`shinozuka`, Eq. (22) of the paper: a few hundred to a thousand cosines at the
  mean frequencies f_l of proportional (logarithmically spaced) intervals Δf_l. The
  record is not periodic; its cost grows as samples × frequencies.
* :func:`fft_synthesis`: the same sum on the uniform grid f_k = k Δf, Δf ≈ 1/T, done by
  one inverse real FFT; cheap for long records, periodic with period ≈ T.

Both then remove the sample mean and scale the record so that its standard deviation is
exactly σ = Tu v (Eq. 23: Tu = σ_v / v), although the finite band [f_min, f_max] holds
less than σ² of the target: the spectrum level inside the band rises by that
missing fraction (Davenport, v = 35 m/s: 3.3 % up to 5 Hz, i.e. dt = 0.1 s; 2 % up to the
10 Hz cap; about 10.5 % up to the scenarios' 1 Hz, which hold 0.905 of the variance).
The sampling scatter of the record's variance, which the lowest frequencies dominate, is
likewise spread over all frequencies by this scaling. With the same
seed, a call returns the same record; the phases are the same on every platform, the
series equal to rounding.

:func:`generate_wind` wraps both into a :class:`~ersa.wind.records.WindRecord` (CSV in
and out, :mod:`ersa.wind.records`); :func:`ersa.wind.check.band_spectrum` compares a
record's Welch spectrum with its target in octave bands.
"""

from __future__ import annotations

import math
import operator

import numpy as np
import scipy.fft
import scipy.signal

from ersa.errors import SimulationError
from ersa.numerics import single_threaded_blas
from ersa.wind.records import Series, WindRecord
from ersa.wind.spectra import Spectrum, spectrum_by_name

F_MIN_DEFAULT = 1e-3
"""Lowest frequency of the default band [Hz] (lowered to 1/T for records over 1000 s)."""
F_MAX_CAP = 10.0
"""Highest frequency of the default band [Hz], if below the Nyquist frequency 1/(2 dt)."""
SHINOZUKA_FREQUENCIES = 1000
"""Default number of cosines of :func:`shinozuka`."""
AUTO_SHINOZUKA_SAMPLES = 20000
"""``method="auto"`` uses :func:`shinozuka` up to this many samples, the FFT beyond."""
MAX_SAMPLES = 10_000_000
"""Most samples of one record (300 s at dt = 0.02 s is 15 001)."""
_BLOCK_ELEMENTS = 2_000_000  # 16 MB of float64 per (times × frequencies) block of Eq. (22)


# --------------------------------------------------------------------------- checks
def _finite(value: float, what: str, parameter: str | None = None) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise SimulationError(f"{what} must be a number, got {value!r}", parameter) from None
    if not math.isfinite(value):
        raise SimulationError(f"{what} must be finite, got {value}", parameter)
    return value


def _positive(value: float, what: str, unit: str = "", parameter: str | None = None) -> float:
    value = _finite(value, what, parameter)
    if value <= 0:
        raise SimulationError(f"{what} must be positive, got {value:g}{unit}", parameter)
    return value


MAX_TURBULENCE_INTENSITY = 1.0
"""Largest turbulence intensity sigma_u / v: beyond it the gusts reverse the mean wind, where
the quasi-steady buffeting load (Eq. 21) and Taylor's frozen turbulence mean nothing."""


def record_grid(mean_speed: float, turbulence_intensity: float, duration: float,
                 dt: float) -> tuple[float, float, np.ndarray]:
    """The checked grid of a wind record: (v [m/s], σ = Tu v [m/s], t [s]) with
    t = 0, dt, …, round(T / dt) dt, the grid of ``ersa.simulate``.

    Every record (one point, :func:`generate_wind`; a spanwise field,
    :func:`ersa.wind.generate_field`) and a batch of scenarios before it builds anything
    (:func:`ersa.scenarios.run_scenarios`) check their inputs through it, so that they
    refuse the same inputs with the same message.

    Raises
    ------
    SimulationError
        A speed, duration or step not positive and finite, Tu outside 0 to
        :data:`MAX_TURBULENCE_INTENSITY`, or more than ``MAX_SAMPLES`` samples.
    """
    v = _positive(mean_speed, "mean speed", " m/s", "mean_speed")
    tu = _finite(turbulence_intensity, "turbulence intensity", "turbulence_intensity")
    if not 0 <= tu <= MAX_TURBULENCE_INTENSITY:  # beyond, sigma exceeds the mean speed
        raise SimulationError(f"turbulence intensity must lie in 0 to "
                              f"{MAX_TURBULENCE_INTENSITY:g} (sigma/v), got {tu:g}",
                              "turbulence_intensity")
    duration = _positive(duration, "duration", " s", "duration")
    dt = _positive(dt, "dt", " s", "dt")
    if duration / dt > MAX_SAMPLES:  # checked before the grid is allocated
        raise SimulationError(f"duration / dt = {duration / dt:.3g} samples; the limit is "
                              f"{MAX_SAMPLES:.0e}", ("duration", "dt"))
    steps = int(round(duration / dt))
    if steps < 1:
        raise SimulationError(f"duration {duration:g} s is shorter than dt {dt:g} s", "dt")
    return v, tu * v, dt * np.arange(steps + 1)  # Eq. (23): σ = Tu v


def _spectrum(spectrum: Spectrum | str) -> Spectrum:
    if isinstance(spectrum, Spectrum):
        return spectrum
    if isinstance(spectrum, str):
        return spectrum_by_name(spectrum)
    raise SimulationError(f"spectrum must be a Spectrum or a name, got {type(spectrum).__name__}")


def _generator(seed: int | None, rng: np.random.Generator | None) -> np.random.Generator:
    if rng is not None:
        if seed is not None:
            raise SimulationError("give a seed or a random generator (rng), not both")
        if not isinstance(rng, np.random.Generator):
            raise SimulationError(f"rng must be a numpy.random.Generator, got "
                                  f"{type(rng).__name__}")
        return rng
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                             or seed < 0):
        raise SimulationError(f"seed must be a non-negative integer or None, got {seed!r}",
                              "seed")
    return np.random.default_rng(seed)


def _exact_intensity(u: np.ndarray, sigma: float) -> np.ndarray:
    """Zero sample mean and sample standard deviation (ddof = 0) exactly σ [m/s]."""
    u = u - u.mean()
    if sigma == 0:
        return np.zeros_like(u)
    std = u.std()
    if not std > 0:
        raise SimulationError("the synthesised band holds no variance; widen f_min–f_max")
    return u * (sigma / std)


# --------------------------------------------------------------------------- frequencies
def default_band(duration: float, dt: float) -> tuple[float, float]:
    """Default band [f_min, f_max] [Hz] of :func:`shinozuka` for a record T, dt [s].

    f_min = min(10⁻³ Hz, 1/T); f_max = min(1/(2 dt), 10 Hz). The cap keeps the cosines
    dense where a deck responds; above 10 Hz lie ≈ 2 % of the Davenport variance at
    v = 35 m/s.

    Examples
    --------
    >>> default_band(3600.0, 0.1)
    (0.0002777777777777778, 5.0)
    """
    duration = _positive(duration, "duration", " s")
    dt = _positive(dt, "dt", " s")
    return min(F_MIN_DEFAULT, 1.0 / duration), min(0.5 / dt, F_MAX_CAP)


def shinozuka_frequencies(f_min: float, f_max: float,
                          n_frequencies: int = SHINOZUKA_FREQUENCIES) -> Series:
    """Frequencies f_l and widths Δf_l [Hz] of the proportional intervals of Eq. (22).

    The band [f_min, f_max] is cut at edges e_j = f_min r^j, r = (f_max/f_min)^(1/N), so
    every Δf_l = e_(l+1) − e_l is the same fraction of its interval; f_l is the interval's
    mean value (e_l + e_(l+1)) / 2. Successive f_l, like the Δf_l, have the ratio r.

    Parameters
    ----------
    f_min, f_max : float
        Band limits [Hz], 0 < f_min < f_max.
    n_frequencies : int
        Number N of intervals.

    Returns
    -------
    f, df : numpy.ndarray
        Shape (N,) each; Σ Δf_l = f_max − f_min.

    Examples
    --------
    >>> f, df = shinozuka_frequencies(0.01, 1.0, 2)
    >>> f.round(4).tolist(), df.round(4).tolist()
    ([0.055, 0.55], [0.09, 0.9])
    """
    f_min = _positive(f_min, "f_min", " Hz")
    f_max = _positive(f_max, "f_max", " Hz", "f_max")
    if f_max <= f_min:
        raise SimulationError(f"f_max ({f_max:g} Hz) must exceed f_min ({f_min:g} Hz)",
                              "f_max")
    try:
        n = operator.index(n_frequencies)
    except TypeError:
        raise SimulationError(f"n_frequencies must be an integer, got {n_frequencies!r}") \
            from None
    if n < 1:
        raise SimulationError(f"n_frequencies must be at least 1, got {n}")
    edges = np.geomspace(f_min, f_max, n + 1)
    return 0.5 * (edges[:-1] + edges[1:]), np.diff(edges)


# --------------------------------------------------------------------------- synthesis
def shinozuka(spectrum: Spectrum | str, mean_speed: float, turbulence_intensity: float,
              duration: float, dt: float, seed: int | None = None,
              n_frequencies: int = SHINOZUKA_FREQUENCIES, f_min: float | None = None,
              f_max: float | None = None, rng: np.random.Generator | None = None) -> Series:
    """Along-wind fluctuation by the sum of cosines of Eq. (22).

    u(t) = Σ_l √(2 S(f_l) Δf_l) cos(2π f_l t + φ_l), with the proportional intervals of
    :func:`shinozuka_frequencies` and phases φ_l uniform on [0, 2π); then the sample
    mean is removed and u scaled to a standard deviation of exactly σ = Tu v (Eq. 23).

    Parameters
    ----------
    spectrum : Spectrum or str
        Target spectrum, or its name for :func:`~ersa.wind.spectrum_by_name`.
    mean_speed : float
        Mean wind speed v [m/s].
    turbulence_intensity : float
        Tu = σ / v [-], not negative (0 gives u = 0).
    duration, dt : float
        Record length T and sample interval [s]; samples at t = 0, dt, …, ≈ T.
    seed : int, optional
        Seed of ``numpy.random.default_rng``; None draws fresh entropy.
    n_frequencies : int
        Number of cosines (1000).
    f_min, f_max : float, optional
        Band [Hz]; :func:`default_band` by default. f_max may not exceed 1/(2 dt).
    rng : numpy.random.Generator, optional
        Generator to draw the phases from, instead of ``seed``.

    Returns
    -------
    t, u : numpy.ndarray
        Times [s] and fluctuation [m/s].

    Examples
    --------
    >>> t, u = shinozuka("davenport", 35.0, 0.05, 60.0, 0.1, seed=1)
    >>> len(t), round(float(u.std()), 12), abs(float(u.mean())) < 1e-12
    (601, 1.75, True)
    """
    spectrum = _spectrum(spectrum)
    v, sigma, t = record_grid(mean_speed, turbulence_intensity, duration, dt)
    low, high = default_band(duration, dt)
    f_min = low if f_min is None else f_min
    f_max = high if f_max is None else f_max
    nyquist = 0.5 / float(dt)
    if _finite(f_max, "f_max", "f_max") > nyquist * (1 + 1e-12):
        raise SimulationError(f"f_max {f_max:g} Hz exceeds the Nyquist frequency "
                              f"{nyquist:g} Hz of dt {dt:g} s", "f_max")
    f, df = shinozuka_frequencies(f_min, f_max, n_frequencies)
    phases = _generator(seed, rng).uniform(0.0, 2.0 * np.pi, f.size)
    amplitudes = np.sqrt(2.0 * spectrum.density(f, v, 1.0) * df)  # Eq. (22), σ = 1
    u = _cosine_sum(t.size, float(dt), f, amplitudes, phases)
    return t, _exact_intensity(u, sigma)


def _cosine_sum(n: int, dt: float, f: np.ndarray, amplitudes: np.ndarray,
                phases: np.ndarray) -> np.ndarray:
    """Σ_l A_l cos(2π f_l t_j + φ_l) at t_j = j dt, j = 0 … n − 1, by matrix products.

    With t_j = t_b + τ_i (block start t_b = b m dt, offset τ_i = i dt, i < m):
    cos(ω t_j + φ) = cos(ω τ_i) cos(ω t_b + φ) − sin(ω τ_i) sin(ω t_b + φ), so a block
    of samples is [cos ωτ, −sin ωτ] @ [A cos(ωt_b + φ); A sin(ωt_b + φ)]: only
    (m + number of blocks) × N_f cosines instead of n × N_f, and no array of more
    than 16 MB.

    The products run on one BLAS thread, wherever the record is made: OpenBLAS's split
    among threads changes the last bits of a sum, so one thread gives every caller (a
    scenario alone, a batch on threads or processes, ``ersa wind``) the same record. It
    costs little wall time (a 300 s record: about 12 ms either way on the 2-core
    machine) and spares the busy-waiting of OpenBLAS's second thread after each product,
    which took a core from the runs beside it.
    """
    omega = 2.0 * np.pi * f
    m = max(1, min(math.isqrt(n) + 1, _BLOCK_ELEMENTS // (2 * f.size)))
    tau = np.multiply.outer(dt * np.arange(m), omega)
    offsets = np.hstack([np.cos(tau), -np.sin(tau)])  # m × 2 N_f
    n_blocks = -(-n // m)
    per_group = max(1, _BLOCK_ELEMENTS // (2 * f.size))
    u = np.empty(n_blocks * m)
    with single_threaded_blas():  # see above: the same bits for every caller
        for first in range(0, n_blocks, per_group):
            starts = (m * dt) * np.arange(first, min(n_blocks, first + per_group))
            arg = np.multiply.outer(omega, starts) + phases[:, None]
            weights = np.vstack([amplitudes[:, None] * np.cos(arg),
                                 amplitudes[:, None] * np.sin(arg)])  # 2 N_f × blocks
            u[first * m:(first + starts.size) * m] = (offsets @ weights).T.ravel()
    return u[:n]


def fft_synthesis(spectrum: Spectrum | str, mean_speed: float, turbulence_intensity: float,
                  duration: float, dt: float, seed: int | None = None, *,
                  f_max: float | None = None,
                  rng: np.random.Generator | None = None) -> Series:
    """Along-wind fluctuation by spectral representation on a uniform grid, via FFT.

    u(t_j) = Σ_k √(2 S(f_k) Δf) cos(2π f_k t_j + φ_k) with f_k = k Δf, Δf = 1/(M dt),
    M ≥ N the next fast FFT length of the N samples (so Δf ≈ 1/T), k = 1 … up to f_max
    (the mean and the Nyquist bin left out); evaluated by one inverse real FFT of length
    M and cut to N samples. Then zero mean and σ = Tu v exactly, as in :func:`shinozuka`.

    Parameters
    ----------
    spectrum, mean_speed, turbulence_intensity, duration, dt, seed, rng
        As for :func:`shinozuka`.
    f_max : float, optional
        Highest frequency [Hz]; min(1/(2 dt), 10 Hz) by default, as for :func:`shinozuka`.

    Returns
    -------
    t, u : numpy.ndarray
        Times [s] and fluctuation [m/s].

    Examples
    --------
    >>> t, u = fft_synthesis("kaimal", 35.0, 0.1, 3600.0, 0.1, seed=7)
    >>> len(t), round(float(u.std()), 12)
    (36001, 3.5)
    """
    spectrum = _spectrum(spectrum)
    v, sigma, t = record_grid(mean_speed, turbulence_intensity, duration, dt)
    nyquist = 0.5 / float(dt)
    f_max = min(nyquist, F_MAX_CAP) if f_max is None else _positive(f_max, "f_max", " Hz", "f_max")
    if f_max > nyquist * (1 + 1e-12):
        raise SimulationError(f"f_max {f_max:g} Hz exceeds the Nyquist frequency "
                              f"{nyquist:g} Hz of dt {dt:g} s", "f_max")
    m = scipy.fft.next_fast_len(t.size, real=True)
    k = np.arange(1, (m - 1) // 2 + 1)  # no mean, no Nyquist bin
    df = 1.0 / (m * float(dt))
    phases = _generator(seed, rng).uniform(0.0, 2.0 * np.pi, k.size)
    k, phases = k[k * df <= f_max], phases[k * df <= f_max]
    if k.size == 0:
        raise SimulationError(f"f_max {f_max:g} Hz is below the lowest FFT frequency "
                              f"{df:g} Hz of this record", "f_max")
    amplitudes = np.sqrt(2.0 * spectrum.density(k * df, v, 1.0) * df)
    coefficients = np.zeros(m // 2 + 1, dtype=complex)
    # irfft(X)[j] = Σ_k (2/M) |X_k| cos(2π k j / M + arg X_k): X_k = (M/2) A_k e^(iφ_k)
    coefficients[k] = 0.5 * m * amplitudes * np.exp(1j * phases)
    u = scipy.fft.irfft(coefficients, n=m)[:t.size]
    return t, _exact_intensity(u, sigma)


SCENARIO_CUTOFF = 1.0
"""Default upper frequency [Hz] of :func:`generate_wind`: the paper's "band of interest"
of Eq. (22), five times the deck's torsional frequency. The buffeting load of Eq. (21)
follows v(t) without lag, so content far above the structure's modes reaches the
control rates (MEMD's ü holds the jerk of α) and makes the energy figures depend on the
cut-off rather than on the device."""


def generate_wind(mean_speed: float, turbulence_intensity: float, duration: float, dt: float,
                  seed: int | None = 1, spectrum: Spectrum | str = "davenport",
                  method: str = "auto", f_max: float | None = SCENARIO_CUTOFF) -> WindRecord:
    """A fluctuation record of turbulence intensity Tu at mean speed v, ready to simulate.

    Parameters
    ----------
    mean_speed : float
        Mean wind speed v [m/s].
    turbulence_intensity : float
        Tu = σ / v [-] (Eq. 23), met exactly by the record.
    duration, dt : float
        Record length and sample interval [s].
    seed : int or None
        Seed of the random phases (1).
    spectrum : Spectrum or str
        Target spectrum or its name ("davenport").
    method : {"auto", "shinozuka", "fft"}
        "auto" takes :func:`shinozuka` up to 20000 samples, :func:`fft_synthesis` beyond.
    f_max : float or None
        Upper end of the synthesised band [Hz] (:data:`SCENARIO_CUTOFF` = 1 Hz), lowered
        to the Nyquist frequency 1/(2 dt) if above it; ``None`` takes
        :func:`default_band`'s.

    Examples
    --------
    >>> record = generate_wind(35.0, 0.05, 300.0, 0.02)
    >>> record.method, len(record.t), round(record.sigma / record.mean_speed, 12)
    ('shinozuka', 15001, 0.05)
    """
    spectrum = _spectrum(spectrum)
    if method not in ("auto", "shinozuka", "fft"):
        raise SimulationError(f"method must be auto, shinozuka or fft, got {method!r}")
    n = record_grid(mean_speed, turbulence_intensity, duration, dt)[2].size  # checks first
    if method == "auto":
        method = "shinozuka" if n <= AUTO_SHINOZUKA_SAMPLES else "fft"
    synthesise = shinozuka if method == "shinozuka" else fft_synthesis
    if f_max is not None:
        f_max = min(float(f_max), 0.5 / float(dt))
    t, u = synthesise(spectrum, mean_speed, turbulence_intensity, duration, dt, seed=seed,
                      f_max=f_max)
    return WindRecord(t, u, float(mean_speed), float(turbulence_intensity), spectrum.name,
                      None if seed is None else int(seed), method)
