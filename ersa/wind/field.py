"""Multi-point turbulence along the span: u(t, x_i) and w(t, x_i) at N stations x_i.

Target (docs/turbulence.md): at every station the one-point spectrum S(f) of the component
(:mod:`ersa.wind.spectra`), and between stations x_j, x_k the cross-spectrum

    S_jk(f) = S(f) coh(|x_j − x_k|, f),   coh(Δx, f) = exp(−c f Δx / v),

Davenport's exponential coherence with the decay constant c of the component
(:data:`COHERENCE_DECAY`). u and w are independent of each other (their co-spectrum is
neglected, as in the usual buffeting theory).

Method: spectral representation (Shinozuka & Deodatis 1991, Deodatis 1996) on the uniform
grid f_k = k Δf of :func:`~ersa.wind.synthesis.fft_synthesis`. Per frequency the
coherence matrix C(f_k) is factorised, C = L Lᵀ (Cholesky), and station j gets

    u_j(t) = Σ_k Σ_m L_jm(f_k) √(2 S(f_k) Δf) cos(2π f_k t + φ_mk),

with independent phases φ_mk, summed for all stations by one inverse real FFT. For the
exponential coherence the Cholesky factor is known in closed form for any sorted
stations: exp(−a |x_j − x_k|) is the correlation of a Markov chain along x, so

    Z_0 = e^(iφ_0),   Z_j = r_j Z_(j−1) + √(1 − r_j²) e^(iφ_j),   r_j = e^(−a (x_j − x_(j−1))),

a = c f_k / v, gives Z = L e^(iφ) in O(N) operations per frequency instead of O(N³)
("markov", the default); "cholesky" factorises numerically (numpy) and gives the same
field to rounding. Each station's record then has its mean removed and is scaled to the
exact σ, as the one-point records are. The first station's u is, phase for phase, the
record of :func:`~ersa.wind.synthesis.fft_synthesis` with the same seed.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.fft

from ersa.errors import SimulationError
from ersa.io import atomic_write_text
from ersa.wind.records import WindRecord, read_commented_csv
from ersa.wind.spectra import Spectrum, spectrum_by_name
from ersa.wind.synthesis import (
    MAX_SAMPLES,
    SCENARIO_CUTOFF,
    _finite,
    _generator,
    _positive,
    record_grid,
)

__all__ = ["COHERENCE_DECAY", "FieldSettings", "VERTICAL_RATIO", "WindField", "coherence",
           "generate_field"]

COHERENCE_DECAY = {"u": 10.0, "w": 8.0}
"""Davenport decay constants c [-] of coh = exp(−c f Δx / v) for a horizontal separation
across the wind (along the deck). c_u = 10 is Davenport's value as Simiu & Scanlan, *Wind
Effects on Structures* (3rd ed., 1996), §2.3, quote it for lateral separations (their
range 10–16); c_w = 8 lies in the range 6.5–8 used for the vertical component in bridge
buffeting studies. Both are site properties: set them from measurements where known."""

VERTICAL_RATIO = 0.5
"""Default σ_w / σ_u [-]: over flat terrain σ_u² ≈ 6 u*² and σ_w² ≈ 1.5 u*² (Simiu &
Scanlan 1996, §2.3), so σ_w ≈ σ_u / 2."""

COMPONENTS = ("u", "w")


@dataclass(frozen=True)
class FieldSettings:
    """How a multi-point field is synthesised: the one source of its defaults.

    Parameters
    ----------
    components : tuple of str
        ("u",), ("w",) or ("u", "w").
    spectrum : str
        Spectrum of u (:data:`~ersa.wind.spectra.SPECTRA`).
    vertical_spectrum : str
        Spectrum of w (:data:`~ersa.wind.spectra.VERTICAL_SPECTRA`).
    vertical_ratio : float
        σ_w / σ_u [-] (:data:`VERTICAL_RATIO`).
    decay_u, decay_w : float
        Coherence decay constants c [-] (:data:`COHERENCE_DECAY`).
    f_max : float or None
        Upper end of the band [Hz] (1 Hz, as :func:`~ersa.wind.generate_wind`), lowered to
        the Nyquist frequency; None takes min(Nyquist, 10 Hz).
    method : {"markov", "cholesky"}
        The closed-form factor of the exponential coherence, or numpy's Cholesky.
    """

    components: tuple[str, ...] = ("u",)
    spectrum: str = "davenport"
    vertical_spectrum: str = "vonkarman"
    vertical_ratio: float = VERTICAL_RATIO
    decay_u: float = COHERENCE_DECAY["u"]
    decay_w: float = COHERENCE_DECAY["w"]
    f_max: float | None = SCENARIO_CUTOFF
    method: str = "markov"

    def __post_init__(self) -> None:
        components = tuple(self.components)
        if not components or len(set(components)) != len(components) or \
                any(c not in COMPONENTS for c in components):
            raise SimulationError(f"components must be u, w or both, got {self.components!r}")
        object.__setattr__(self, "components", components)
        for name in ("decay_u", "decay_w"):
            if _finite(getattr(self, name), name) < 0:
                raise SimulationError(f"{name} must not be negative", name)
        if _finite(self.vertical_ratio, "vertical_ratio") < 0:
            raise SimulationError("vertical_ratio must not be negative", "vertical_ratio")
        if self.method not in ("markov", "cholesky"):
            raise SimulationError(f"method must be markov or cholesky, got {self.method!r}")

    def decay(self, component: str) -> float:
        """c of ``component`` [-]."""
        return float(self.decay_u if component == "u" else self.decay_w)

    def spectrum_of(self, component: str) -> Spectrum:
        """The target spectrum of ``component``."""
        name = self.spectrum if component == "u" else self.vertical_spectrum
        return spectrum_by_name(name, component)


def coherence(separation: float | np.ndarray, f: float | np.ndarray, mean_speed: float,
              decay: float) -> np.ndarray:
    """Davenport's coherence exp(−c f |Δx| / v) [-].

    Parameters
    ----------
    separation : float or array
        Δx [m].
    f : float or array
        Frequency [Hz].
    mean_speed : float
        v [m/s].
    decay : float
        c [-].

    Examples
    --------
    >>> round(float(coherence(35.0, 0.1, 35.0, 10.0)), 6)  # exp(-1)
    0.367879
    """
    v = _positive(mean_speed, "mean speed", " m/s")
    return np.exp(-float(decay) * np.asarray(f, float) * np.abs(separation) / v)[()]


@dataclass(frozen=True, eq=False)
class WindField:
    """A multi-point turbulence record: fluctuations at stations along the span.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s], shape (n,).
    stations : numpy.ndarray
        Stations x [m], shape (N,), in the caller's order.
    components : dict
        ``{"u": (n, N) array, "w": ...}`` [m/s] of the synthesised components.
    mean_speed : float
        v [m/s].
    turbulence_intensity : float
        Tu = σ_u / v [-].
    seed : int or None
    settings : FieldSettings or None
        How it was made (None when read from a CSV).
    """

    t: np.ndarray
    stations: np.ndarray
    components: dict
    mean_speed: float
    turbulence_intensity: float
    seed: int | None = None
    settings: FieldSettings | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        x = np.asarray(self.stations, dtype=float).reshape(-1)
        data = {c: np.asarray(v, dtype=float) for c, v in self.components.items()}
        if not data or any(c not in COMPONENTS or v.shape != (t.size, x.size)
                           for c, v in data.items()):
            raise SimulationError("a wind field needs u and/or w arrays of shape "
                                  "(times, stations)")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "stations", x)
        object.__setattr__(self, "components", data)

    @property
    def u(self) -> np.ndarray | None:
        """u(t, x) [m/s], (n, N), or None."""
        return self.components.get("u")

    @property
    def w(self) -> np.ndarray | None:
        """w(t, x) [m/s], (n, N), or None."""
        return self.components.get("w")

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(self.t[1] - self.t[0])

    def record(self, station: int = 0, component: str = "u") -> WindRecord:
        """One station's component as a :class:`~ersa.wind.records.WindRecord`."""
        spectrum = "" if self.settings is None else self.settings.spectrum_of(component).name
        return WindRecord(self.t, self.components[component][:, station], self.mean_speed,
                          self.turbulence_intensity, spectrum, self.seed, "field")

    def column_names(self) -> list[str]:
        """``t`` then ``C@x`` for each component C and station x (x in m)."""
        return ["t"] + [f"{c}@{x!r}" for c in self.components for x in self.stations.tolist()]

    def to_csv(self, path: str | Path | None = None) -> str:
        """CSV: ``# key = value`` lines, the header ``t,u@x1,…,w@x1,…``, the samples in full
        precision; written atomically (:func:`ersa.io.atomic_write_text`) if ``path``."""
        lines = [f"# mean_speed = {self.mean_speed!r}",
                 f"# turbulence_intensity = {self.turbulence_intensity!r}",
                 f"# seed = {self.seed}"]
        if self.settings is not None:
            s = self.settings
            lines += [f"# spectrum = {s.spectrum_of('u').name}",
                      f"# vertical_spectrum = {s.spectrum_of('w').name}",
                      f"# decay_u = {s.decay_u!r}", f"# decay_w = {s.decay_w!r}",
                      f"# vertical_ratio = {s.vertical_ratio!r}", f"# method = {s.method}"]
        lines.append(",".join(self.column_names()))
        table = np.column_stack([self.t] + list(self.components.values()))
        lines += [",".join(map(repr, row)) for row in table.tolist()]  # round-trips
        text = "\n".join(lines) + "\n"
        if path is not None:
            atomic_write_text(path, text)
        return text

    @classmethod
    def from_csv(cls, path: str | Path) -> WindField:
        """Read a field written by :meth:`to_csv`."""
        meta, body = read_commented_csv(path)
        header = body[0].split(",") if body else []
        if not header or header[0] != "t":
            raise SimulationError(f"{path}: expected a header t,u@x,…")
        names = []
        for column, name in enumerate(header[1:], start=2):
            component, sep, x = name.partition("@")
            try:
                names.append((component, float(x)))
            except ValueError:
                names = []
            if not sep or component not in COMPONENTS or not names:
                raise SimulationError(f"{path}: column {column}: expected C@x (C = u or w), "
                                      f"got {name!r}")
        try:
            data = np.loadtxt(io.StringIO("\n".join(body[1:])), delimiter=",", ndmin=2)
            seed = None if meta.get("seed", "None") == "None" else int(meta["seed"])
        except ValueError as error:
            raise SimulationError(f"{path}: bad value ({error})") from None
        stations = [x for c, x in names if c == names[0][0]]
        components = {c: data[:, 1 + i * len(stations):1 + (i + 1) * len(stations)]
                      for i, c in enumerate(dict.fromkeys(c for c, _ in names))}
        return cls(data[:, 0], np.array(stations), components,
                   float(meta.get("mean_speed", "nan")),
                   float(meta.get("turbulence_intensity", "nan")), seed)


def _factor_times(z: np.ndarray, x: np.ndarray, a: np.ndarray, method: str) -> np.ndarray:
    """L(f_k) z_k for every frequency: z (N, K) unit phasors, a (K,) = c f_k / v [1/m],
    stations x sorted; returns (N, K)."""
    if method == "markov":
        out = np.empty_like(z)
        out[0] = z[0]
        for j in range(1, x.size):
            r = np.exp(-a * (x[j] - x[j - 1]))
            out[j] = r * out[j - 1] + np.sqrt(1.0 - r * r) * z[j]
        return out
    out = np.empty_like(z)
    dx = np.abs(x[:, None] - x[None, :])
    block = max(1, 4_000_000 // max(1, x.size**2))
    for start in range(0, a.size, block):
        stop = min(a.size, start + block)
        c = np.exp(-a[start:stop, None, None] * dx[None])
        try:
            lower = np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise SimulationError("the coherence matrix is singular (coincident "
                                  "stations?); use method='markov'") from None
        out[:, start:stop] = np.einsum("kjm,mk->jk", lower, z[:, start:stop])
    return out


def generate_field(mean_speed: float, turbulence_intensity: float, duration: float,
                   dt: float, stations: Sequence[float] | np.ndarray, seed: int | None = 1,
                   settings: FieldSettings | None = None, *,
                   rng: np.random.Generator | None = None) -> WindField:
    """Spanwise-coherent turbulence at ``stations`` (method in the module's docstring).

    Parameters
    ----------
    mean_speed : float
        v [m/s].
    turbulence_intensity : float
        Tu = σ_u / v [-]; σ_w = ``settings.vertical_ratio`` σ_u.
    duration, dt : float
        Record length and sample interval [s] (samples t = 0, dt, …, ≈ T).
    stations : sequence of float
        Stations x [m], any order, finite.
    seed : int or None
        Seed of ``numpy.random.default_rng`` (1).
    settings : FieldSettings, optional
        Components, spectra, decay constants, band, method.
    rng : numpy.random.Generator, optional
        Instead of ``seed``.

    Examples
    --------
    >>> field = generate_field(35.0, 0.1, 600.0, 0.1, [0.0, 50.0, 100.0],
    ...                        settings=FieldSettings(components=("u", "w")))
    >>> field.u.shape, round(float(field.u[:, 1].std()), 9), round(float(field.w.std()), 9)
    ((6001, 3), 3.5, 1.75)
    """
    settings = FieldSettings() if settings is None else settings
    v, sigma, t = record_grid(mean_speed, turbulence_intensity, duration, dt)
    x = np.asarray(stations, dtype=float).reshape(-1)
    if x.size < 1 or not np.all(np.isfinite(x)):
        raise SimulationError("stations must be one or more finite positions [m]", "stations")
    values = t.size * x.size * len(settings.components)
    if values > MAX_SAMPLES:  # checked before the phases and the series are allocated
        raise SimulationError(f"{t.size} samples x {x.size} stations x "
                              f"{len(settings.components)} component(s) = {values:.3g} values; "
                              f"the limit is {MAX_SAMPLES:.0e}",
                              ("stations", "n_stations", "duration", "dt"))
    order = np.argsort(x, kind="stable")
    xs = x[order]
    nyquist = 0.5 / float(dt)
    f_max = min(nyquist, 10.0) if settings.f_max is None else \
        min(_positive(settings.f_max, "f_max", " Hz"), nyquist)
    m = scipy.fft.next_fast_len(t.size, real=True)
    k_all = np.arange(1, (m - 1) // 2 + 1)  # no mean, no Nyquist bin (as fft_synthesis)
    df = 1.0 / (m * float(dt))
    keep = k_all * df <= f_max
    k = k_all[keep]
    if k.size == 0:
        raise SimulationError(f"f_max {f_max:g} Hz is below the lowest FFT frequency "
                              f"{df:g} Hz of this record")
    generator = _generator(seed, rng)
    data = {}
    for component in settings.components:
        spectrum = settings.spectrum_of(component)
        phases = generator.uniform(0.0, 2.0 * np.pi, (x.size, k_all.size))[:, keep]
        z = _factor_times(np.exp(1j * phases), xs, settings.decay(component) * k * df / v,
                          settings.method)
        amplitudes = np.sqrt(2.0 * spectrum.density(k * df, v, 1.0) * df)
        coefficients = np.zeros((x.size, m // 2 + 1), dtype=complex)
        coefficients[:, k] = 0.5 * m * amplitudes * z  # as in fft_synthesis
        series = scipy.fft.irfft(coefficients, n=m, axis=-1)[:, :t.size]
        s = sigma * (1.0 if component == "u" else settings.vertical_ratio)
        series -= series.mean(axis=1, keepdims=True)  # as _exact_intensity, all at once
        std = series.std(axis=1, keepdims=True)
        if s > 0 and not np.all(std > 0):
            raise SimulationError("the synthesised band holds no variance; raise f_max")
        series = series * (s / std) if s > 0 else 0.0 * series
        if np.array_equal(order, np.arange(x.size)):
            data[component] = np.ascontiguousarray(series.T)
        else:
            data[component] = np.empty((t.size, x.size))
            data[component][:, order] = series.T
    return WindField(t, x, data, v, float(turbulence_intensity),
                     None if seed is None else int(seed), settings)

