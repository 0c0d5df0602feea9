"""Frequency-domain buffeting: response PSDs, RMS and expected peaks (docs/turbulence.md §6).

The structure with its damper and linearised controller (no air) is the one p-k uses,
ẋ = A_s x + B_f f (:func:`ersa.flutter.pk.structural_matrices`). At each circular
frequency ω the self-excited forces are Scanlan's, from the exact derivatives at
k = bω/v (no RFA): A(ω) = A_s + πρv²b² Σ_ab Q_ab(k) W_ab (:func:`ersa.flutter.pk.
aero_coupling`), so the state's response to the buffeting forces f is

    x(ω) = H_x(ω) f(ω),      H_x(ω) = (iω I − A(ω))⁻¹ B_f.

The buffeting forces are the linear quasi-steady loads of
:func:`ersa.models.aero.station_buffeting`, f = G_u u + G_w w per unit length, with the
aerodynamic admittance |χ(k)|² of :mod:`ersa.wind.admittance` where asked; on a span they
are projected on the modes with the quadrature of the time-domain synthesis and the
Davenport coherence of :func:`ersa.wind.field.coherence` between stations. The input
spectra are those of the time-domain records: the target spectrum on the synthesised band
[f_min, f_max], scaled so that the band holds σ² = (Tu v)² (:mod:`ersa.wind.synthesis`).

Every output y is linear in the coordinates and their time derivatives, y(ω) =
Σ_j J_j (iω)^j q(ω), J_j its Jacobian by the j-th derivative at the operating point: the
same damper expressions (control law, signals) the time-domain model reports. Then

    S_y(f) = T(ω) S_F(f) T(ω)^H,    σ_y² = ∫ S_yy df,

(the auto-spectra always, the matrix on request: :meth:`BuffetingResult.cross_spectra`)

and Davenport's peak factor g = √(2 ln νT) + γ_E / √(2 ln νT), ν = √(m2/m0) the mean
zero-upcrossing rate from the spectral moments m_j = ∫ (2πf)^j S df, gives the expected
peak g σ over a duration T. The control power |W_c| is not linear in the response: its
mean (J9 = T E|W_c|) and RMS are those of the Gaussian response, taken from a fixed set
of samples of the response jets (:data:`POWER_SAMPLES`).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ersa.config import Config
from ersa.errors import ErsaError, InputError
from ersa.flutter.pk import (
    aero_coupling,
    aero_transfer,
    generalised_coupling,
    structural_matrices,
)
from ersa.flutter.statespace import operating_point
from ersa.models.aero import station_buffeting
from ersa.models.coordinates import Coordinates, Motion
from ersa.models.linear import control_gain
from ersa.models.system import build_model
from ersa.wind.field import FieldSettings, coherence
from ersa.wind.synthesis import F_MAX_CAP, F_MIN_DEFAULT

EULER_GAMMA = 0.5772156649015329
"""γ_E of Davenport's peak factor."""

N_FREQUENCIES = 2000
"""Frequencies of the default log-spaced grid (before the points added at resonances)."""

POWER_SAMPLES = 1 << 13
"""Samples (scrambled Sobol, antithetic) of the Gaussian response that give the mean and RMS
of the control power: within 0.3 % of the closed form of RMD's (1 << 16: 0.07 %)."""

DEFAULT_SETTINGS = FieldSettings()
"""u only (Eq. 21), Davenport, the scenarios' 1 Hz band."""

JET_ORDER = 4
"""Highest time derivative of the coordinates an output may use (MEMD's ü needs α⃛)."""


@dataclass(frozen=True, eq=False)
class BuffetingResult:
    """The response of :func:`buffeting_response`.

    Attributes
    ----------
    frequencies_hz : numpy.ndarray
        The grid f [Hz], shape (n_f,).
    names : tuple of str
        The outputs, named as ``simulate`` names them (span stations as ``h@x``).
    psd : numpy.ndarray
        One-sided auto-spectra S_yy(f) of the outputs, shape (n_f, n_y) [unit²/Hz];
        :meth:`cross_spectra` gives the matrix S_y(f) = T S_F T^H.
    jacobians, coordinate_transfer, force_psd : numpy.ndarray
        The outputs' Jacobians J_j by the jets of the coordinates (J + 1, n_y, n_q), the
        coordinates' transfer H_q(ω) from the generalised forces (n_f, n_q, n_F) and the
        forces' cross-spectral matrix S_F(f) (n_f, n_F, n_F); :meth:`transfer` gives
        T(ω) = Σ_j (iω)^j J_j H_q(ω).
    units : dict
        Unit of each output.
    rms, peak_factor, peak : dict
        σ, Davenport's g and the expected peak |ȳ| + g σ over ``duration`` per output
        (ȳ its value at the operating point, zero but for e.g. ERA's compensated torque).
    power : dict
        ``{"mean": E|W_c| [W/m], "rms": ..., "energy": T E|W_c| [J/m]}`` per power term
        (``power``, ``power_gravity_abs``, …), from the Gaussian response.
    modal : dict
        A span's background and resonant parts of each output's variance (``{"background":
        {...}, "resonant": {...}}``); empty for a section.
    extrapolated : dict
        On a table of derivatives: ``{"k_range": [k_min, k_max], "band_hz": [f_lo, f_hi],
        "share": {output: fraction of σ² from frequencies outside the table's k, where the
        derivatives follow the table's extrapolation}, "note": one line}``; empty when the
        model is no table or the grid stays inside it.
    """

    frequencies_hz: np.ndarray
    names: tuple[str, ...]
    psd: np.ndarray
    units: dict
    rms: dict
    peak_factor: dict
    peak: dict
    wind_speed: float
    turbulence_intensity: float
    damper: str
    duration: float
    power: dict = field(default_factory=dict)
    modal: dict = field(default_factory=dict)
    jacobians: np.ndarray | None = None
    coordinate_transfer: np.ndarray | None = None
    force_psd: np.ndarray | None = None
    extrapolated: dict = field(default_factory=dict)

    def spectrum(self, name: str) -> np.ndarray:
        """S_yy(f) of output ``name`` [unit²/Hz]."""
        return self.psd[:, self.names.index(name)]

    def cross_spectra(self, names=None) -> np.ndarray:
        """The cross-spectral matrix S_y(f) = T S_F T^H of ``names`` (all outputs by
        default), shape (n_f, n, n) [unit²/Hz]: computed on request, as n_y² per
        frequency may be large on a span with many stations."""
        T = self.transfer(names)
        return T @ self.force_psd @ np.conj(np.swapaxes(T, 1, 2))

    def transfer(self, names=None) -> np.ndarray:
        """T(ω) from the generalised forces to the outputs ``names`` (all by default),
        shape (n_f, n, n_F): computed on request (n_y n_F values per frequency)."""
        rows = list(range(len(self.names))) if names is None else \
            [self.names.index(n) for n in names]
        omega = 2 * math.pi * self.frequencies_hz
        powers = (1j * omega[:, None]) ** np.arange(self.jacobians.shape[0])
        C = np.einsum("fj,jyq->fyq", powers, self.jacobians[:, rows])
        return C @ self.coordinate_transfer

    def summary(self) -> dict:
        """The JSON object of ``ersa buffeting --json``."""
        return {"damper": self.damper, "wind_speed": self.wind_speed,
                "turbulence_intensity": self.turbulence_intensity, "duration": self.duration,
                "rms": dict(self.rms), "peak": dict(self.peak),
                "peak_factor": dict(self.peak_factor), "power": dict(self.power),
                **({"variance_split": self.modal} if self.modal else {}),
                **({"extrapolated": self.extrapolated} if self.extrapolated else {})}

    def to_csv(self) -> str:
        """The PSDs as CSV: ``f_hz`` and ``S_<name>`` columns [unit²/Hz]."""
        rows = ["f_hz," + ",".join(f"S_{n}" for n in self.names)]
        for f, row in zip(self.frequencies_hz, self.psd, strict=True):
            rows.append(f"{f:.9g}," + ",".join(f"{v:.9g}" for v in row))
        return "\n".join(rows) + "\n"


def peak_factor(m0: float, m2: float, duration: float) -> float:
    """Davenport's peak factor g = √(2 ln νT) + γ_E / √(2 ln νT), ν = √(m2/m0) / 2π.

    Parameters
    ----------
    m0, m2 : float
        Spectral moments ∫ S df and ∫ ω² S df of the process.
    duration : float
        T [s].

    Examples
    --------
    >>> round(peak_factor(1.0, (2 * math.pi) ** 2, 600.0), 4)  # ν = 1 Hz, νT = 600
    3.7382
    """
    if not m0 > 0:
        return 0.0
    nu_t = math.sqrt(max(m2, 0.0) / m0) / (2 * math.pi) * duration
    if nu_t <= 1.0:  # fewer than one crossing: the peak is about σ
        return 1.0
    root = math.sqrt(2.0 * math.log(nu_t))
    return root + EULER_GAMMA / root


def band_spectra(settings: FieldSettings, mean_speed: float, turbulence_intensity: float,
                 f: np.ndarray, duration: float, *, spectra: dict | None = None,
                 scale_to_band: bool = True) -> dict[str, np.ndarray]:
    """The one-sided S_u(f), S_w(f) [(m/s)²/Hz] the time-domain records have.

    Zero outside the synthesised band [min(10⁻³ Hz, 1/T), f_max] (f_max = None: the
    synthesis's cap, 10 Hz); inside it the target
    scaled by σ² / (band variance), as :mod:`ersa.wind.synthesis` scales each record
    (``scale_to_band=False``: the target itself). ``spectra`` overrides the target of a
    component (any object with ``density(f, v, sigma)``).
    """
    sigma_u = turbulence_intensity * mean_speed
    sigmas = {"u": sigma_u, "w": settings.vertical_ratio * sigma_u}
    f_min = min(F_MIN_DEFAULT, 1.0 / duration)
    f_max = F_MAX_CAP if settings.f_max is None else settings.f_max
    out = {}
    for c in settings.components:
        target = (spectra or {}).get(c) or settings.spectrum_of(c)
        s = np.asarray(target.density(f, mean_speed, sigmas[c]), dtype=float)
        if scale_to_band:
            inside = (f >= f_min) & (f <= f_max)
            s = np.where(inside, s, 0.0)
            grid = np.geomspace(f_min, f_max, 20001)
            held = np.trapezoid(target.density(grid, mean_speed, sigmas[c]), grid)
            if held > 0:
                s = s * (sigmas[c] ** 2 / held)
        out[c] = s
    return out


def gust_spectra(settings: FieldSettings, mean_speed: float, turbulence_intensity: float,
                 f: np.ndarray, duration: float, half_width: float,
                 admittance: str | None = None, **options) -> dict[str, np.ndarray]:
    """:func:`band_spectra` times the admittance |χ(k)|², k = 2πf b / v (the rational fit
    the time domain filters with; ``None``: 1, quasi-steady). ``options`` go to
    :func:`band_spectra`."""
    inputs = band_spectra(settings, mean_speed, turbulence_intensity, f, duration, **options)
    if admittance is None:
        return inputs
    from ersa.wind.admittance import admittance_by_name

    chi2 = admittance_by_name(admittance).magnitude_squared(
        2 * math.pi * f * half_width / mean_speed)
    return {c: chi2 * s for c, s in inputs.items()}


@dataclass(frozen=True)
class _Outputs:
    """Outputs linear in the coordinate jets, and the power terms of the damper."""

    names: tuple[str, ...]
    units: dict
    jacobians: np.ndarray  # (JET_ORDER + 1, n_y, n_q)
    power: ca.Function | None  # power(jets) -> (n_p,)
    power_names: tuple[str, ...]
    jet_point: np.ndarray  # (JET_ORDER + 1, n_q): the operating point
    values: np.ndarray  # (n_y,): the outputs at the operating point (a mean offset)
    power_map: np.ndarray | None = None  # the power's jets from the coordinates' (linear)


_OUTPUTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _cached_outputs(model, key: tuple, build: Callable[[], _Outputs]) -> _Outputs:
    """The outputs of a model at a point (and stations), built once: their CasADi
    expressions cost more than a response (models are themselves cached by content)."""
    per_model = _OUTPUTS.setdefault(model, {})
    if key not in per_model:
        per_model[key] = build()
    return per_model[key]


def _jets(names: tuple[str, ...]) -> tuple[Coordinates, list[ca.SX], Callable]:
    """Coordinates ``names`` with their jets (q, q̇, q̈, …, q^(JET_ORDER)) and the time
    derivative d/dt along any motion, exact up to the jets' order."""
    n = len(names)
    q = Coordinates(names)
    jets = [q.q, q.qdot] + [ca.SX.sym(f"q{j}", n) for j in range(2, JET_ORDER + 1)]

    def d_dt(expression: ca.SX) -> ca.SX:
        return sum((ca.jtimes(expression, jets[j], jets[j + 1]) for j in range(JET_ORDER)),
                   ca.SX.zeros(expression.shape))
    return q, jets, d_dt


def _span_power(config: Config, model, x0: np.ndarray
                ) -> tuple[ca.Function | None, tuple[str, ...], np.ndarray, np.ndarray | None]:
    """A span's power terms of its damper (the devices' sum, [W]), their names, the jets of
    the coordinates at the operating point, and the linear map P from those jets to the
    devices' local jets, of which the power is a function.

    Each device sees local coordinates (h, α at its station, its own) linear in the span
    model's (``ersa.models.modal.device_coordinates``), so its jets are L_k q^(j): the
    power is written in them, each device's as the section's, and sampled there (a few
    per device instead of every mode's)."""
    import dataclasses

    from ersa.models.modal import device_coordinates, device_power

    names = model.coordinate_names
    point = np.zeros((JET_ORDER + 1, len(names)))
    point[0] = x0[:len(names)]
    damper = model.damper
    if damper is None:
        return None, (), point, None
    symbols = Coordinates(names)
    devices, _ = device_coordinates(config, damper, symbols)
    totals: dict[str, ca.SX] = {}
    inputs, maps = [], []
    for device in devices:
        local = device.coordinates
        values = ca.vertcat(*[local[n] for n in local.names])
        L = np.array(ca.evalf(ca.jacobian(values, symbols.q)))  # constant: linear coordinates
        maps.append(np.kron(np.eye(JET_ORDER + 1), L))
        q, jets, d_dt = _jets(local.names)
        inputs.append(ca.vertcat(*jets))
        terms = device_power(damper, [dataclasses.replace(device, coordinates=q)],
                             [damper.control_law(q, config.section)], jets[2], d_dt,
                             config.section)
        for key, value in terms.items():
            totals[key] = totals.get(key, 0) + value
    power_names = tuple("power" if k == "control" else f"power_{k}" for k in totals)
    power = ca.Function("power", [ca.vertcat(*inputs)], [ca.vertcat(*totals.values())])
    return power, power_names, point, np.vstack(maps)


def _section_outputs(model, x0: np.ndarray) -> _Outputs:
    """h, α, the damper's coordinates, their rates and accelerations, its inputs and
    signals, as the section model names them, from the damper's own expressions on jets
    (q, q̇, q̈, …) whose d/dt is exact along any motion (here the aeroelastic one).

    The model's ``outputs`` (and so their Jacobians in :mod:`ersa.models.linear`) take
    d/dt along the air-free flow of the structural model, which would miss the
    self-excited forces in a rate such as MEMD's u̇; the jets keep them."""
    damper, section = model.damper, model.section
    names = model.coordinate_names
    n = len(names)
    q, jets, d_dt = _jets(names)
    out_names: list[str] = []
    values: list[ca.SX] = []
    power = None
    power_names: tuple[str, ...] = ()
    if damper is not None:
        law = damper.control_law(q, section)
        motion = Motion(q, jets[2], d_dt)
        out_names += list(damper.inputs)
        values.append(law)
        for key, value in damper.signals(q, law, motion, section).items():
            out_names.append(key)
            values.append(value)
        terms = damper.power(q, law, motion, section)
        power_names = tuple("power" if k == "control" else f"power_{k}" for k in terms)
        power = ca.Function("power", [ca.vertcat(*jets)], [ca.vertcat(*terms.values())])
    for name in names:
        out_names += [name, f"{name}_dot", f"{name}_ddot"]
    values += [v for i in range(n) for v in (jets[0][i], jets[1][i], jets[2][i])]
    y = ca.vertcat(*values)
    point = np.zeros((JET_ORDER + 1, n))
    point[0] = x0[:n]
    jac = ca.Function("jets", [ca.vertcat(*jets)],
                      [y] + [ca.jacobian(y, jets[j]) for j in range(JET_ORDER + 1)])
    y0, *jacobians = (np.array(m) for m in jac(point.ravel()))
    units = dict(model.units)
    return _Outputs(tuple(out_names), units, np.array(jacobians), power, power_names, point,
                    y0.ravel())


def _span_outputs(config: Config, model, stations: np.ndarray, x0: np.ndarray) -> _Outputs:
    """h, α (and p) at the stations, their accelerations, the model's coordinates (modal
    and the damper's), the devices' inputs (their control law, linearised) and the
    damper's power (summed over its devices, as the time-domain span model's)."""
    info = model.modal
    modes = info.modes
    n = len(model.coordinate_names)
    phi = info.structure.shape_at(stations)  # (n_x, 3, n_m)
    lateral = bool(np.any(info.structure.shapes[:, 2, :]))
    comps = ("h", "alpha", "p") if lateral else ("h", "alpha")
    index = [model.coordinate_names.index(f"q_{m}") for m in modes]
    rows, names, units = [], [], {}
    for k, x in enumerate(stations):
        for c, comp in enumerate(comps):
            row = np.zeros(n)
            row[index] = phi[k, c]
            for suffix, unit in (("", ""), ("_ddot", "/s^2")):
                names.append(f"{comp}{suffix}@{x:g}")
                units[names[-1]] = ("rad" if comp == "alpha" else "m") + unit
                rows.append((row, suffix))
    n_in = len(model.input_names)
    jac = np.zeros((JET_ORDER + 1, len(rows) + n + n_in, n))
    for i, (row, suffix) in enumerate(rows):
        jac[2 if suffix else 0, i] = row
    model_units = model.units  # a property that assembles its dict
    for i, name in enumerate(model.coordinate_names):
        jac[0, len(rows) + i, i] = 1.0
        names.append(name)
        units[name] = model_units.get(name, "-")
    values = np.zeros(len(names) + n_in)
    if n_in:  # the devices' inputs: the control law linearised in (q, q̇)
        K, u0 = control_gain(model, x0), np.array(model.control(x0))
        q_index = [model.index(c) for c in model.coordinate_names]
        rate_index = [model.index(f"{c}_dot") for c in model.coordinate_names]
        jac[0, len(names):] = K[:, q_index]
        jac[1, len(names):] = K[:, rate_index]
        values[len(names):] = u0.ravel()
        for name in model.input_names:
            names.append(name)
            base = name.rsplit("_", 1)[0] if name not in model.units else name
            units[name] = model_units.get(name, model_units.get(base, "-"))
    power, power_names, point, power_map = _span_power(config, model, x0)
    return _Outputs(tuple(names), units, jac, power, power_names, point, values, power_map)


def _frequency_grid(A_s: np.ndarray, f_min: float, f_max: float, n: int,
                    matrices: Callable[[float], np.ndarray]) -> np.ndarray:
    """A log grid over [f_min, f_max] with points added around each aeroelastic pole
    (ω_j ± σ_j tan θ): the resonant peaks are resolved whatever their damping."""
    f = np.geomspace(f_min, f_max, n)
    values = np.linalg.eigvals(A_s)
    extra = []
    theta = np.linspace(-0.49 * math.pi, 0.49 * math.pi, 201)
    for p in values[values.imag > 1e-9]:
        for _ in range(3):  # the pole at its own frequency (p-k's fixed point, roughly)
            near = np.linalg.eigvals(matrices(abs(p.imag)))
            p = near[np.argmin(np.abs(near - p))]
        omega, sigma = abs(p.imag), max(abs(p.real), 1e-6 * abs(p.imag))
        points = (omega + sigma * np.tan(theta)) / (2 * math.pi)
        extra.append(points[(points > f_min) & (points < f_max)])
    return np.unique(np.concatenate([f] + extra))


def _gaussian_power(outputs: _Outputs, covariance: np.ndarray) -> dict[str, np.ndarray]:
    """Mean and RMS of each power term under the Gaussian jets of ``covariance`` (the
    power's own jets: those of the coordinates mapped by ``outputs.power_map``)."""
    point = outputs.jet_point.ravel()
    if outputs.power_map is not None:
        point = outputs.power_map @ point
    n_j = covariance.shape[0]
    w, v = np.linalg.eigh(0.5 * (covariance + covariance.T))
    factor = v * np.sqrt(np.clip(w, 0.0, None))
    # scrambled Sobol points (fixed: the figures repeat exactly), antithetic so that odd
    # moments cancel exactly: their error falls about as 1/N, not 1/√N
    from scipy.stats import norm, qmc

    u = qmc.Sobol(n_j, scramble=True, seed=20261220).random(POWER_SAMPLES // 2)
    z = norm.ppf(u).T
    z = np.hstack([z, -z])
    samples = point[:, None] + factor @ z
    values = np.array(outputs.power.map(samples.shape[1])(samples))
    return {"mean": values.mean(axis=1), "rms": np.sqrt((values**2).mean(axis=1))}


def buffeting_response(config: Config, damper=None, wind_speed: float = 35.0,
                       turbulence_intensity: float = 0.05, *,
                       settings: FieldSettings = DEFAULT_SETTINGS, duration: float = 600.0,
                       admittance: str | None = None, controller=None,
                       gamma: float | None = None, stations=None,
                       frequencies: np.ndarray | None = None,
                       n_frequencies: int = N_FREQUENCIES, spectra: dict | None = None,
                       scale_to_band: bool = True, transfer=None) -> BuffetingResult:
    """The buffeting response of a section or span in the frequency domain.

    Parameters
    ----------
    config : Config
        Needs ``[aero.static]``; ``config.aero`` gives the self-excited forces (exact
        derivatives, Theodorsen's closed form, or an RFA's own formula).
    damper : str, Damper or None
        A damper of ``config`` or ``None``/``"none"`` for the bare deck.
    wind_speed : float
        Mean speed v [m/s].
    turbulence_intensity : float
        Tu = σ_u / v [-].
    settings : FieldSettings
        Components (u, or u and w), spectra, σ_w/σ_u, coherence decays and the band's
        upper end f_max (1 Hz, the scenarios'); the same object the time-domain field takes.
    duration : float
        T [s] of the expected peaks (and of the band's lower end, as a record of T).
    admittance : {"sears", "liepmann"} or None
        |χ(k)|² of the rational fit the time domain filters with; None: quasi-steady.
    controller : optional
        Replaces the damper's controller (as ``build_model(controller=...)``).
    gamma : float, optional
        ERA's arm angle of the operating point [rad] (0: gain K1, π: K2).
    stations : array, optional
        A span's output stations [m] (the reference station by default); the loads are
        integrated on the mode-shape file's stations.
    frequencies : array, optional
        The grid [Hz]; by default ``n_frequencies`` log-spaced points over the band plus
        points around each resonance.
    spectra : dict, optional
        ``{"u": spectrum, "w": spectrum}`` objects with ``density(f, v, sigma)`` to use
        instead of the settings' (e.g. a white spectrum).
    scale_to_band : bool
        Scale the spectra to σ² over the band, as the records are (True).
    transfer : callable, optional
        Q(k) to use instead of ``config.aero``'s (as :func:`ersa.flutter.pk_critical_speed`).

    Examples
    --------
    >>> import ersa
    >>> config = ersa.load_config(ersa.example_path())
    >>> r = buffeting_response(config, None, 35.0, 0.05)
    >>> 0 < r.rms["alpha"] < 0.01, r.peak_factor["alpha"] > 3
    (True, True)
    """
    if config.static_coefficients is None:
        raise ErsaError(f"{config.source}: aero.static: buffeting needs the static "
                        "coefficients table [aero.static]")
    v = float(wind_speed)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"the wind speed must be positive, got {wind_speed}", "v")
    tu = float(turbulence_intensity)
    if not (math.isfinite(tu) and 0 <= tu <= 1):
        raise InputError(f"the turbulence intensity must lie in 0 to 1, got {tu}", "tu")
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"the duration must be positive, got {duration} s", "duration")
    if settings.f_max is not None and not (math.isfinite(settings.f_max) and
                                           settings.f_max > min(F_MIN_DEFAULT, 1 / duration)):
        raise InputError(f"the band's upper end f_max must exceed its lower end "
                         f"{min(F_MIN_DEFAULT, 1 / duration):g} Hz, got {settings.f_max} Hz",
                         "f_max")
    kwargs = {} if controller is None else {"controller": controller}
    model = build_model(config, damper, aerodynamics=False, **kwargs)
    x0 = operating_point(model, gamma)
    A_s, B_f, C_q = structural_matrices(model, x0)
    aero = aero_transfer(config.aero, None, transfer)
    q_of = aero.q
    b, rho = config.section.half_width, config.air.density
    components = q_of(np.array([1.0])).shape[-1]
    span = config.structure is not None
    if span and components == 3:
        from ersa.models.modal import lateral_transfer

        q_of = aero_transfer(None, None, lateral_transfer(config)).q
    coupling = aero_coupling(config, B_f, C_q, components)
    pref = math.pi * rho * v**2 * b**2

    def matrices(omega: float | np.ndarray) -> np.ndarray:
        k = np.atleast_1d(np.asarray(omega, dtype=float)) * b / v
        q = q_of(k).reshape(k.size, -1)  # one matrix product over all frequencies
        return A_s + pref * (q @ coupling.reshape(q.shape[1], -1)).reshape(
            (k.size,) + A_s.shape)

    f_min = min(F_MIN_DEFAULT, 1.0 / duration)
    f_max = F_MAX_CAP if settings.f_max is None else float(settings.f_max)
    if frequencies is None:
        f = _frequency_grid(A_s, f_min, f_max, n_frequencies, lambda w: matrices(w)[0])
    else:
        f = np.unique(np.asarray(frequencies, dtype=float))
        if f.size < 2 or not np.all(np.isfinite(f) & (f > 0)):
            raise InputError("the frequency grid needs two or more positive frequencies [Hz]",
                             "frequencies")
    omega = 2 * math.pi * f
    with np.errstate(all="ignore"):  # the generalised self-excited forces Q_m(ω) q
        k = omega * b / v
        Q_m = pref * np.einsum("fab,abmn->fmn", q_of(k).reshape(k.size, components, components),
                               generalised_coupling(config, components))
    if not np.all(np.isfinite(Q_m)):
        raise ErsaError(f"the aerodynamic transfer Q(k) is not finite on the grid ({aero.kind})")
    q_index = [model.index(c) for c in model.coordinate_names]
    Hq = _coordinate_transfer(A_s, B_f, C_q, Q_m, omega, q_index)  # (n_f, n_q, n_forces)
    S_F = _force_spectra(config, model, v, tu, f, duration, settings, admittance, spectra,
                         scale_to_band)
    if span:
        xs = np.atleast_1d(np.asarray(
            [model.modal.reference] if stations is None else stations, dtype=float))
        if np.any(xs < 0) or np.any(xs > config.structure.span):
            raise InputError(f"stations must lie on the span, 0 to {config.structure.span:g} m",
                             "stations")
        outputs = _cached_outputs(model, (xs.tobytes(), x0.tobytes()),
                                  lambda: _span_outputs(config, model, xs, x0))
    else:
        outputs = _cached_outputs(model, (x0.tobytes(),), lambda: _section_outputs(model, x0))
    # S_F = L Lᵀ (real symmetric, often singular: eigh, not Cholesky), W = H_q L
    W = Hq @ _factor(S_F)
    diag = _auto_spectra(outputs.jacobians, W, omega)
    m0 = np.trapezoid(diag, f, axis=0)
    m2 = np.trapezoid(diag * omega[:, None] ** 2, f, axis=0)
    names = outputs.names
    rms = {n: float(math.sqrt(max(m, 0.0))) for n, m in zip(names, m0, strict=True)}
    g = {n: peak_factor(float(a), float(c), duration) for n, a, c in zip(names, m0, m2,
                                                                         strict=True)}
    # a signal with a mean at the operating point (ERA's torque with its compensation)
    peak = {n: abs(float(y0)) + g[n] * rms[n] for n, y0 in zip(names, outputs.values,
                                                                  strict=True)}
    power = {}
    if outputs.power is not None:
        stats = _gaussian_power(outputs, _jet_covariance(W, omega, f, outputs.power_map))
        for i, name in enumerate(outputs.power_names):
            power[name] = {"mean": float(stats["mean"][i]), "rms": float(stats["rms"][i]),
                           "energy": float(stats["mean"][i] * duration)}
    modal = {}
    if span:  # H at ω → 0 with the static Q (lstsq: a free damper coordinate is singular)
        static = np.linalg.lstsq(-matrices(np.array([1e-9]))[0].real, B_f, rcond=None)[0]
        modal = _variance_split(static[q_index], np.trapezoid(S_F, f, axis=0), outputs, m0)
    extrapolated = {} if aero.table is None else \
        _extrapolated_share(aero.table, f, k, diag, names, m0, v, b)
    return BuffetingResult(f, names, diag, outputs.units, rms, g, peak, v, tu,
                           model.damper_name, float(duration), power, modal,
                           outputs.jacobians, Hq, S_F, extrapolated)


def _extrapolated_share(table, f: np.ndarray, k: np.ndarray, diag: np.ndarray,
                        names: tuple[str, ...], m0: np.ndarray, v: float, b: float) -> dict:
    """Which part of each σ² the table's data do not cover: a wind engineer reads a
    response whose variance sits below the lowest measured k as extrapolated, not measured."""
    outside = (k < table.k_min * (1 - 1e-9)) | (k > table.k_max * (1 + 1e-9))
    if not outside.any():
        return {}
    share = np.trapezoid(np.where(outside[:, None], diag, 0.0), f, axis=0) / \
        np.where(m0 > 0, m0, 1.0)
    share = {n: float(np.clip(s, 0.0, 1.0)) for n, s in zip(names, share, strict=True)}
    band = [table.k_min * v / (2 * math.pi * b), table.k_max * v / (2 * math.pi * b)]
    worst = max(share, key=share.get)
    note = (f"{100 * share[worst]:.0f} % of sigma_{worst}^2 comes from frequencies outside "
            f"the table's k = {table.k_min:.3g}-{table.k_max:.3g} ({band[0]:.3g}-"
            f"{band[1]:.3g} Hz at {v:g} m/s), where the derivatives are extrapolated "
            f"('{table.extrapolation}')")
    return {"k_range": [table.k_min, table.k_max], "band_hz": band, "share": share,
            "note": note}


def _coordinate_transfer(A_s: np.ndarray, B_f: np.ndarray, C_q: np.ndarray, Q_m: np.ndarray,
                         omega: np.ndarray, rows: list[int]) -> np.ndarray:
    """H_q(ω), the coordinates' (``rows`` of the state) response to the generalised forces.

    The air enters only through the forces, A(ω) = A_s + B_f Q_m(ω) C_q, so with the
    structure's G_0(ω) = (iωI − A_s)⁻¹ B_f the response is x = G_0 (I − Q_m C_q G_0)⁻¹ f:
    one n_F × n_F solve per frequency (2 × 2 on a section) instead of n_x × n_x. G_0
    comes from the complex Schur form A_s = Z T Zᴴ, once, by back substitution over all
    frequencies at once (a defective A_s, e.g. a free rotor, is no harder). Where iω
    comes within 10⁻⁹ of an eigenvalue of A_s (an undamped structure on the grid) the
    full system is solved instead."""
    from scipy.linalg import schur

    n_x = A_s.shape[0]
    T, Z = schur(A_s.astype(complex), output="complex")
    gap = 1j * omega[:, None] - np.diag(T)[None, :]  # (n_f, n_x)
    scale = max(float(np.max(np.abs(np.diag(T)), initial=0.0)), 1e-300)
    if np.min(np.abs(gap)) < 1e-9 * scale:
        A = A_s + B_f @ Q_m @ C_q
        H = np.linalg.solve(1j * omega[:, None, None] * np.eye(n_x) - A, B_f)
        return H[:, rows, :]
    rhs = Z.conj().T @ B_f  # (n_x, n_F)
    n_f, n_F = omega.size, B_f.shape[1]
    Y = np.empty((n_f, n_x, n_F), dtype=complex)
    for i in range(n_x - 1, -1, -1):  # (iω − T_ii) y_i = rhs_i + Σ_(j>i) T_ij y_j
        # a 1-d @ stacked product: no threaded BLAS call, which a loaded machine stalls
        Y[:, i] = (rhs[i] + T[i, i + 1:] @ Y[:, i + 1:]) / gap[:, i, None]

    def project(C: np.ndarray) -> np.ndarray:  # C G_0, (n_f, rows of C, n_F)
        return (C @ Z) @ Y

    M = np.eye(n_F) - Q_m @ project(C_q)
    # H_q = G_0,q M⁻¹, as Mᵀ H_qᵀ = G_0,qᵀ
    G0_rows = project(np.eye(n_x)[rows])
    return np.swapaxes(np.linalg.solve(np.swapaxes(M, 1, 2), np.swapaxes(G0_rows, 1, 2)), 1, 2)


def _factor(S: np.ndarray) -> np.ndarray:
    """L with L Lᵀ = S for a stack of real symmetric positive semi-definite matrices."""
    w, V = np.linalg.eigh(S)
    return V * np.sqrt(np.clip(w, 0.0, None))[..., None, :]


def _auto_spectra(jacobians: np.ndarray, W: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """S_yy = Σ_e |(T L)_ye|², T = Σ_j (iω)^j J_j H_q, for every output, (n_f, n_y).

    Most outputs use one jet j (h@x, its acceleration, a coordinate): their S_yy is
    ω^2j |J_j[y] W|², and rows that repeat across jets (h@x and h_ddot@x) are computed
    once. The others (a control law in q and q̇) sum their jets per frequency."""
    n_j, n_y, _ = jacobians.shape
    used = np.any(jacobians != 0, axis=2)  # (n_j, n_y)
    out = np.zeros((omega.size, n_y))
    rows, where, multi = {}, [], []
    for y in range(n_y):
        jets = np.flatnonzero(used[:, y])
        if jets.size > 1:
            multi.append(y)
        elif jets.size == 1:
            key = jacobians[jets[0], y].tobytes()
            where.append((y, int(jets[0]), rows.setdefault(key, len(rows))))
    if rows:
        R = np.frombuffer(b"".join(rows), dtype=float).reshape(len(rows), -1)
        RW = R @ W  # (n_f, n_unique, n_e)
        base = np.sum(RW.real**2 + RW.imag**2, axis=2)
        for y, j, u in where:
            out[:, y] = omega ** (2 * j) * base[:, u]
    if multi:
        powers = (1j * omega[:, None]) ** np.arange(n_j)
        C = np.einsum("fj,jyq->fyq", powers, jacobians[:, multi])
        CW = C @ W
        out[:, multi] = np.sum(CW.real**2 + CW.imag**2, axis=2)
    return out


def _jet_covariance(W: np.ndarray, omega: np.ndarray, f: np.ndarray,
                    power_map: np.ndarray | None = None) -> np.ndarray:
    """The covariance of the jets (q, q̇, …, q^(JET_ORDER)) of the Gaussian response,
    E[q^(j) q^(l)ᵀ] = ∫ Re[(iω)^j (−iω)^l W Wᴴ] df, or of P times them (``power_map``)."""
    powers = (1j * omega[:, None]) ** np.arange(JET_ORDER + 1)
    n_f, n_q, n_F = W.shape
    jets = (powers[:, :, None, None] * W[:, None]).reshape(n_f, -1, n_F)
    if power_map is not None:
        jets = power_map @ jets
    return np.trapezoid((jets @ np.conj(np.swapaxes(jets, 1, 2))).real, f, axis=0)


def _force_spectra(config: Config, model, v: float, tu: float, f: np.ndarray, duration: float,
                   settings: FieldSettings, admittance: str | None, spectra: dict | None,
                   scale_to_band: bool) -> np.ndarray:
    """S_F(f) of the generalised buffeting forces, shape (n_f, n_forces, n_forces)."""
    b, rho = config.section.half_width, config.air.density
    inputs = gust_spectra(settings, v, tu, f, duration, b, admittance, spectra=spectra,
                          scale_to_band=scale_to_band)
    structure = config.structure
    lateral = structure is not None and bool(np.any(structure.shapes[:, 2, :]))
    unit = {"u": station_buffeting(config.static_coefficients, rho, b, v, u=np.array([1.0]),
                                   w=np.array([0.0]), lateral=lateral)[0],
            "w": station_buffeting(config.static_coefficients, rho, b, v, u=np.array([0.0]),
                                   w=np.array([1.0]), lateral=lateral)[0]}
    n_f = model.rhs_forced.size1_in(1)
    S = np.zeros((f.size, n_f, n_f))
    for c, s in inputs.items():
        if structure is None:
            g = unit[c]
            S += s[:, None, None] * np.outer(g, g)[None]
            continue
        x = structure.x
        # Φ[j, m]: modal force of a unit gust at station j alone (the field's quadrature)
        loads = np.zeros((x.size, x.size, unit[c].size))
        loads[np.arange(x.size), np.arange(x.size)] = unit[c]
        phi = structure.modal_forces(x, loads)  # (n_x, n_m)
        S += s[:, None, None] * coherent_sum(phi, x, coherence(
            np.diff(x)[None], f[:, None], v, settings.decay(c)))
    return S


def coherent_sum(phi: np.ndarray, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Σ_jk φ_j φ_kᵀ exp(−a |x_j − x_k|) for stations x in increasing order, per frequency.

    The exponential coherence is a first-order Markov chain along x (docs/turbulence.md
    §2), so with P_j = φ_j + r_j P_(j−1), r_j = exp(−a (x_j − x_(j−1))), the sum is
    Σ_j (φ_j P_jᵀ + P_j φ_jᵀ − φ_j φ_jᵀ): O(n) per frequency instead of the n × n matrix.

    Parameters
    ----------
    phi : numpy.ndarray
        (n_x, n_m) the modal forces of a unit gust at each station.
    x : numpy.ndarray
        Stations [m], increasing.
    r : numpy.ndarray
        (n_f, n_x − 1) the coherence of neighbouring stations.

    Examples
    --------
    >>> x = np.array([0.0, 1.0, 3.0]); phi = np.array([[1.0], [2.0], [-1.0]])
    >>> r = np.exp(-0.5 * np.diff(x))[None]
    >>> full = phi.T @ np.exp(-0.5 * np.abs(x[:, None] - x[None])) @ phi
    >>> bool(np.allclose(coherent_sum(phi, x, r)[0], full))
    True
    """
    n_f, (n_x, n_m) = r.shape[0], phi.shape
    P = np.empty((n_x, n_f, n_m))
    P[0] = phi[0]
    for j in range(1, n_x):
        P[j] = phi[j] + r[:, j - 1, None] * P[j - 1]
    # Σ_j φ_j P_jᵀ as one matrix product
    total = (phi.T @ P.reshape(n_x, n_f * n_m)).reshape(n_m, n_f, n_m).transpose(1, 0, 2)
    return total + np.swapaxes(total, 1, 2) - (phi.T @ phi)[None]


def _variance_split(static: np.ndarray, S_band: np.ndarray, outputs: _Outputs,
                    m0: np.ndarray) -> dict:
    """Background and resonant parts of each output's variance (Davenport's split).

    The background part is the quasi-static response to the same loads, T(0) S_F T(0)^H
    integrated over the band, i.e. T(0) (∫ S_F df) T(0)^H (T(0) the transfer at ω → 0,
    with the static aeroelastic stiffness: no dynamic amplification; ``static`` that of
    the coordinates, ``S_band`` = ∫ S_F df); the resonant part is the rest of the variance.
    Accelerations have no background part."""
    T0 = outputs.jacobians[0] @ static
    background = np.einsum("ye,ed,yd->y", T0, S_band, T0)
    return {"background": dict(zip(outputs.names, map(float, background), strict=True)),
            "resonant": dict(zip(outputs.names, map(float, m0 - background), strict=True))}


def rfa_check(config: Config, damper=None, wind_speed: float = 35.0,
              turbulence_intensity: float = 0.05, *, settings: FieldSettings = DEFAULT_SETTINGS,
              duration: float = 600.0, admittance: str | None = None,
              gamma: float | None = None, exact: BuffetingResult | None = None) -> dict:
    """The same response from the RFA's state space, beside the exact derivatives'.

    The time-domain model (RFA lag states, Eq. 21 linearised) is linearised at the
    operating point (:func:`ersa.flutter.statespace.linearize`, the one linearisation of
    :mod:`ersa.models.linear`, as the exact path's structure) and its frequency response
    to the gusts (python-control ``frequency_response``) replaces H(ω); the input spectra
    are the same.

    The two are compared where the fit was made and accepted: on the frequencies whose
    k = ωb/v lies in the fitted data's range (:func:`ersa.flutter.aeromodel.fit_quality`;
    the whole grid for a given RFA). Outside it neither is data: the exact path holds the
    table's extrapolation (``[aero] extrapolation``), the RFA its own rational function,
    and the low-frequency gusts below the table's lowest k carry much of the quasi-static
    variance (docs/turbulence.md §6).

    Returns
    -------
    dict
        ``rms_rfa``, ``rms_exact`` and ``relative_difference`` per coordinate of the section,
        over the fitted band ``band_hz`` [Hz]; ``relative_difference_all`` over the whole
        grid; ``outside_share``, the exact variance's fraction outside the band; and
        ``psd_alpha_max_relative_difference``, the largest relative difference of the α PSD
        in the band where it exceeds 10⁻⁴ of its peak.

    Examples
    --------
    >>> import ersa
    >>> check = rfa_check(ersa.load_config(ersa.example_path()), "rmd")
    >>> check["relative_difference"]["alpha"] < 0.01
    True
    """
    import control

    from ersa.flutter.aeromodel import build_model as checked_model
    from ersa.flutter.aeromodel import fit_quality
    from ersa.flutter.statespace import linearize

    if config.structure is not None:
        raise ErsaError(f"{config.source}: structure: the RFA check is for the section")
    v = float(wind_speed)
    exact = exact or buffeting_response(config, damper, v, turbulence_intensity,
                                        settings=settings, duration=duration,
                                        admittance=admittance, gamma=gamma)
    model = checked_model(config, damper, turbulence=settings.components)
    x0 = operating_point(model, gamma)
    system = linearize(model, v, x0)
    f = exact.frequencies_hz
    omega = 2 * math.pi * f
    G = np.moveaxis(np.asarray(control.frequency_response(system, omega).complex), -1, 0)
    G = G.reshape(f.size, system.noutputs, system.ninputs)
    inputs = gust_spectra(settings, v, float(turbulence_intensity), f, duration,
                          config.section.half_width, admittance)
    S_in = np.stack([inputs[c] for c in settings.components], axis=-1)
    quality = fit_quality(config)
    b = config.section.half_width
    band = (float(f[0]), float(f[-1])) if quality is None else \
        tuple(sorted(float(k) * v / (2 * math.pi * b) for k in quality["k_range"]))
    inside = (f >= band[0]) & (f <= band[1])
    out = {"band_hz": list(band), "rms_rfa": {}, "rms_exact": {}, "relative_difference": {},
           "relative_difference_all": {}, "outside_share": {}}

    def relative(a: float, b_: float) -> float:
        return abs(a - b_) / b_ if b_ > 0 else 0.0

    for name in model.coordinate_names:
        i = model.index(name)
        s = np.sum(np.abs(G[:, i, :]) ** 2 * S_in, axis=-1)
        s_exact = exact.spectrum(name)
        rms = math.sqrt(np.trapezoid(s[inside], f[inside]))
        rms_exact = math.sqrt(np.trapezoid(s_exact[inside], f[inside]))
        out["rms_rfa"][name], out["rms_exact"][name] = rms, rms_exact
        out["relative_difference"][name] = relative(rms, rms_exact)
        out["relative_difference_all"][name] = relative(
            math.sqrt(np.trapezoid(s, f)), exact.rms[name])
        out["outside_share"][name] = 1.0 - rms_exact**2 / exact.rms[name] ** 2 \
            if exact.rms[name] > 0 else 0.0
        if name == "alpha":
            keep = inside & (s_exact > 1e-4 * s_exact.max())
            out["psd_alpha_max_relative_difference"] = float(
                np.max(np.abs(s[keep] / s_exact[keep] - 1.0)))
    return out


def frequency_comparison(config: Config, turbulence_intensities=(0.01, 0.05, 0.2), *,
                         wind_speed: float = 35.0, duration: float = 300.0,
                         settings: FieldSettings = DEFAULT_SETTINGS) -> dict:
    """Table 2's response criteria in the frequency domain, without simulation.

    Per damper and turbulence intensity: J3 = σ_α,c / σ_α,uc and J5 = σ_α̈,c / σ_α̈,uc of
    the linear responses, J9 = T E|W_c| (the Gaussian response's mean control power over
    the duration T) and ``J10_rms``, the RMS of |W_c| (J10 itself, a maximum, needs the
    time domain). The structure is that of :func:`ersa.scenarios.compare_dampers`, so
    :func:`ersa.scenarios.comparison_markdown` prints it.
    """
    if not config.dampers:
        raise ErsaError(f"{config.source}: dampers: the file has no damper to compare")
    tus = [float(tu) for tu in turbulence_intensities]
    table: dict[str, dict] = {name: {"J3": [], "J5": [], "J9": [], "J10_rms": []}
                              for name in config.dampers}
    for tu in tus:
        bare = buffeting_response(config, None, wind_speed, tu, settings=settings,
                                  duration=duration)
        for name in config.dampers:
            r = buffeting_response(config, name, wind_speed, tu, settings=settings,
                                   duration=duration)
            row = table[name]
            for key, output in (("J3", "alpha"), ("J5", "alpha_ddot")):
                row[key].append(r.rms[output] / bare.rms[output] if bare.rms[output] > 0
                                else math.nan)
            power = r.power.get("power", {"energy": math.nan, "rms": math.nan})
            row["J9"].append(power["energy"])
            row["J10_rms"].append(power["rms"])
    return {"tu": tus, "wind_speed": float(wind_speed), "duration": float(duration),
            "method": "frequency", "dampers": table}


FREQUENCY_KEYS = ("J3", "J5", "J9")
"""The criteria :func:`frequency_comparison` gives that the time domain also gives."""


def beside_time_domain(time_domain: dict, frequency: dict) -> dict:
    """The time-domain Table 2 of :func:`ersa.scenarios.compare_dampers` with the
    frequency-domain criteria beside it, as ``J3_frequency``, ``J5_frequency``,
    ``J9_frequency`` and ``J10_rms`` (same dampers and intensities)."""
    merged = dict(time_domain, method="time and frequency",
                  dampers={n: dict(row) for n, row in time_domain["dampers"].items()})
    for name, row in frequency["dampers"].items():
        for key in FREQUENCY_KEYS:
            merged["dampers"][name][f"{key}_frequency"] = row[key]
        merged["dampers"][name]["J10_rms"] = row["J10_rms"]
    return merged
