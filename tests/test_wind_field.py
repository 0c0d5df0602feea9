"""Spanwise turbulence (docs/turbulence.md): the multi-point field against its target
coherence and spectra, its reproducibility, the admittance filter against the closed
forms, the buffeting loads, and the section's default left as Eq. (21)."""

import casadi as ca
import numpy as np
import pytest
import scipy.signal
from scipy.integrate import quad
from scipy.special import kv

import ersa
from ersa.config import StaticCoefficients
from ersa.errors import SimulationError
from ersa.models.aero import buffeting_forces, spanwise_buffeting, station_buffeting
from ersa.wind import fft_synthesis, generate_wind, shinozuka
from ersa.wind.admittance import admittance_by_name, fit_admittance, liepmann, sears
from ersa.wind.field import COHERENCE_DECAY, FieldSettings, WindField, coherence, generate_field

V, TU = 35.0, 0.1
SEEDS = range(8)


def _fields(component, stations, duration=7200.0, dt=0.25, seeds=range(16), **settings):
    s = FieldSettings(components=(component,), **settings)
    return [generate_field(V, TU, duration, dt, stations, seed, s) for seed in seeds]


# --------------------------------------------------------------------------- coherence
@pytest.mark.parametrize("component", ["u", "w"])
def test_cross_spectrum_follows_the_target_coherence(component):
    """Co-coherence Re S_jk / √(S_jj S_kk) of the generated field (Welch csd, Hann,
    nperseg 1024 at dt = 0.25 s, averaged over 16 seeds of 2 h) against
    exp(−c f Δx / v) averaged over the same Welch bins, in bands of 8 bins from 0.01 Hz
    up to where the target falls to 0.3, for separations 20, 40 and 60 m.

    TOLERANCE 10 % (the issue's). The relative scatter of the estimate per band is
    ≈ (1 − coh²) / (coh √(2 N)), N = 16 seeds × 55 segments × 8 bins: ≤ 2.6 % down to
    coh = 0.3, so 10 % is ≈ 4σ at the band's low-coherence end.
    Measured max |error|: 4.8 % (u), 4.6 % (w).
    """
    stations = np.array([0.0, 20.0, 60.0])
    decay = COHERENCE_DECAY[component]
    fields = _fields(component, stations)
    fs = 1.0 / fields[0].dt
    measured, bands = [], 0
    for j, k in ((0, 1), (0, 2), (1, 2)):
        dx = stations[k] - stations[j]
        csd = psd_j = psd_k = 0.0
        for field in fields:
            series = field.components[component]
            f, s_jk = scipy.signal.csd(series[:, j], series[:, k], fs=fs, nperseg=1024)
            psd_j = psd_j + scipy.signal.welch(series[:, j], fs=fs, nperseg=1024)[1]
            psd_k = psd_k + scipy.signal.welch(series[:, k], fs=fs, nperseg=1024)[1]
            csd = csd + s_jk
        f_top = np.log(1 / 0.3) * V / (decay * dx)  # coh = 0.3
        bins = np.flatnonzero((f >= 0.01) & (f <= f_top))
        errors = []
        for group in np.array_split(bins, max(1, bins.size // 8)):  # bands of ~8 bins
            inside = group
            estimate = np.mean(csd.real[inside]) / np.sqrt(np.mean(psd_j[inside])
                                                           * np.mean(psd_k[inside]))
            target = np.mean(coherence(dx, f[inside], V, decay))
            errors.append(estimate / target - 1)
        assert np.max(np.abs(errors)) < 0.10, (component, dx, np.round(errors, 3))
        measured.append(np.max(np.abs(errors)))
        bands += len(errors)
    assert bands >= 8


def test_coherence_is_davenports():
    assert coherence(35.0, 0.1, 35.0, 10.0) == pytest.approx(np.exp(-1.0), rel=1e-15)
    assert coherence(-35.0, 0.1, 35.0, 10.0) == coherence(35.0, 0.1, 35.0, 10.0)
    assert coherence(0.0, 3.0, 35.0, 8.0) == 1.0


# --------------------------------------------------------------------------- spectra
@pytest.mark.parametrize("component", ["u", "w"])
def test_point_spectra_follow_the_targets(component):
    """Welch PSD at each of 4 stations 100 m apart, averaged over stations and 8 seeds of
    1 h at dt = 0.1 s (band up to the 5 Hz Nyquist frequency), in octaves 0.01–1 Hz,
    against the target S(f) raised by the exact-σ scaling: S / F with F the fraction of
    the variance inside the synthesised band (from quad, 1/T to 5 Hz).

    TOLERANCE 10 % per octave (the 10 h check of tests/test_wind.py allows 15 %; here 32
    records, not independent across stations). Measured max |error|: 0.5 % (u), 1.8 % (w).
    Below 0.01 Hz a 1 h record holds too few frequencies (+9 % in 0.005–0.01 Hz with
    these seeds), so that octave is left out. u: Davenport, w: von Kármán's w spectrum with
    σ_w = σ_u / 2 (other seeds than u's, whose phases would be the same).
    """
    stations = np.array([0.0, 100.0, 200.0, 300.0])
    settings = FieldSettings(components=(component,), f_max=None)
    spectrum = settings.spectrum_of(component)
    sigma = TU * V * (1.0 if component == "u" else settings.vertical_ratio)
    fraction = quad(lambda f: float(spectrum.density(f, V, 1.0)), 1 / 3600.0, 5.0,
                    limit=400, points=[0.01, 0.1, 1.0])[0]
    psd = 0.0
    for seed in SEEDS if component == "u" else range(100, 108):
        field = generate_field(V, TU, 3600.0, 0.1, stations, seed, settings)
        for j in range(stations.size):
            f, p = scipy.signal.welch(field.components[component][:, j], fs=10.0,
                                      nperseg=9000)
            psd = psd + p / (len(SEEDS) * stations.size)
    edges = np.geomspace(0.01, 1.0, 8)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (f >= lo) & (f < hi)
        target = np.mean(spectrum.density(f[inside], V, sigma)) / fraction
        assert np.mean(psd[inside]) / target - 1 == pytest.approx(0.0, abs=0.10), (lo, hi)
    assert field.components[component].std(axis=0) == pytest.approx(sigma, rel=1e-12)


# --------------------------------------------------------------------------- reproducibility
def test_seeded_fields_are_reproducible():
    x = np.linspace(0.0, 1624.0, 12)
    settings = FieldSettings(components=("u", "w"))
    a = generate_field(V, TU, 300.0, 0.05, x, 5, settings)
    b = generate_field(V, TU, 300.0, 0.05, x, 5, settings)
    c = generate_field(V, TU, 300.0, 0.05, x, 6, settings)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.w, b.w)
    assert not np.allclose(a.u, c.u)
    # the order of the stations does not change the field at a station
    d = generate_field(V, TU, 300.0, 0.05, x[::-1], 5, settings)
    assert np.array_equal(d.u[:, ::-1], a.u)
    # station 1 carries exactly the one-point FFT record of the same seed
    t, u = fft_synthesis("davenport", V, TU, 300.0, 0.05, seed=5, f_max=1.0)
    assert np.array_equal(a.u[:, 0], u) and np.array_equal(a.t, t)


def test_closed_form_factor_equals_cholesky():
    x = np.array([0.0, 7.0, 30.0, 31.0, 90.0, 400.0])
    markov = generate_field(V, TU, 120.0, 0.1, x, 3, FieldSettings(components=("u", "w")))
    chol = generate_field(V, TU, 120.0, 0.1, x, 3,
                          FieldSettings(components=("u", "w"), method="cholesky"))
    assert np.max(np.abs(markov.u - chol.u)) < 1e-11
    assert np.max(np.abs(markov.w - chol.w)) < 1e-11


def test_field_csv_round_trip_and_errors(tmp_path):
    field = generate_field(V, TU, 20.0, 0.5, [0.0, 812.0], 2,
                           FieldSettings(components=("u", "w")))
    path = tmp_path / "field.csv"
    field.to_csv(path)
    assert path.read_text().splitlines()[9] == "t,u@0.0,u@812.0,w@0.0,w@812.0"
    back = WindField.from_csv(path)
    assert np.array_equal(back.u, field.u) and np.array_equal(back.w, field.w)
    assert np.array_equal(back.stations, field.stations) and back.seed == 2
    (tmp_path / "bad.csv").write_text("t,u@0,v@3\n0,1,2\n1,1,2\n")
    with pytest.raises(SimulationError, match=r"bad.csv: column 3: expected C@x"):
        WindField.from_csv(tmp_path / "bad.csv")
    with pytest.raises(SimulationError, match="components must be u, w or both"):
        FieldSettings(components=("u", "v"))


# --------------------------------------------------------------------------- admittance
def test_sears_function_against_the_modified_bessel_form():
    """|φ(k)| = |1 / (ik [K0(ik) + K1(ik)])|, an independent closed form of Sears'."""
    k = np.geomspace(1e-3, 20.0, 60)
    other = np.abs(1.0 / (1j * k * (kv(0, 1j * k) + kv(1, 1j * k))))
    assert np.abs(sears(k)) == pytest.approx(other, rel=1e-10)
    assert abs(sears(1e-6)) == pytest.approx(1.0, abs=1e-4)
    assert np.abs(sears(200.0)) ** 2 == pytest.approx(float(liepmann(200.0)), rel=0.01)


@pytest.mark.parametrize("name, documented", [("liepmann", 0.031), ("sears", 0.023)])
def test_admittance_filter_against_the_closed_form(name, documented):
    """The fit's error is the documented one (docs/turbulence.md: 3.1 %, 2.3 %), and the
    discrete filter run on a record gives output/input PSD = |χ(k)|² within it (plus
    1 % for the Welch estimate of one ratio) up to 1 Hz, k = 2π f b / v."""
    chi = admittance_by_name(name)
    target = (lambda k: liepmann(k)) if name == "liepmann" else \
        (lambda k: np.abs(sears(k)) ** 2)
    k = np.geomspace(1e-3, 10.0, 500)
    error = np.max(np.abs(chi.magnitude_squared(k) / target(k) - 1))
    assert error == pytest.approx(documented, abs=0.002)
    assert chi.max_error == pytest.approx(error, abs=0.002)
    b, dt = 15.5, 0.02
    t, u = fft_synthesis("davenport", V, TU, 3600.0, dt, seed=4, f_max=None)
    filtered = chi.apply(u, dt, b, V)
    f, p_in = scipy.signal.welch(u, fs=1 / dt, nperseg=4096)
    p_out = scipy.signal.welch(filtered, fs=1 / dt, nperseg=4096)[1]
    band = (f > 0.03) & (f <= 1.0)
    ratio = p_out[band] / p_in[band] / target(2 * np.pi * f[band] * b / V)
    assert np.max(np.abs(ratio - 1)) < chi.max_error + 0.01


def test_admittance_table_fit_and_errors():
    k = np.geomspace(1e-2, 5.0, 40)
    table = 1 / (1 + (k / 0.3) ** 2) ** 0.5
    fit = fit_admittance(k, table, 3)
    assert all(p > 0 for p in fit.poles + fit.zeros)
    # the fitted |χ|² against the table between and at its points: measured 0.16 %, the
    # error the fit reports
    fine = np.geomspace(1e-2, 5.0, 400)
    error = np.max(np.abs(fit.magnitude_squared(fine) * np.sqrt(1 + (fine / 0.3) ** 2) - 1))
    assert error < 0.005 and fit.max_error == pytest.approx(error, abs=1e-4)
    assert fit.response(0.0) == pytest.approx(1.0)
    # the table changed in its last bit (as another CPU's exp and log change it) fits to
    # the same optimum: from one start, one of these eight landed at 0.44 %
    eps = np.finfo(float).eps
    for seed in range(8):
        noisy = table * (1 + eps * np.random.default_rng(seed).standard_normal(k.size))
        assert fit_admittance(k, noisy, 3).max_error == pytest.approx(fit.max_error, rel=1e-4)
    with pytest.raises(SimulationError, match="admittance table needs"):
        fit_admittance(k[:4], table[:4], 3)
    with pytest.raises(SimulationError, match="unknown admittance"):
        admittance_by_name("karman")


# --------------------------------------------------------------------------- buffeting
STATIC = StaticCoefficients(drag=0.6, lift=0.07, lift_slope=4.4, moment=0.03, moment_slope=1.2)


def test_station_buffeting_is_the_quasi_steady_form():
    """½ρv²B [2 C_L u/v + (C_L' + C_D) w/v] etc., written out here with B = 2b."""
    rho, b = 1.25, 15.5
    u, w = np.array([1.0, -0.5]), np.array([0.3, 0.8])
    loads = station_buffeting(STATIC, rho, b, V, u, w, lateral=True)
    q, B = 0.5 * rho * V**2, 2 * b
    assert loads[:, 0] == pytest.approx(-q * B * (2 * 0.07 * u + (4.4 + 0.6) * w) / V)
    assert loads[:, 1] == pytest.approx(q * B**2 * (2 * 0.03 * u + 1.2 * w) / V)
    assert loads[:, 2] == pytest.approx(q * B * (2 * 0.6 * u - 0.07 * w) / V)
    # the CasADi section form with w at α = 0 gives the same
    alpha, uu, ww = ca.SX.sym("a"), ca.SX.sym("u"), ca.SX.sym("w")
    fn = ca.Function("f", [alpha, uu, ww],
                     [buffeting_forces(STATIC, rho, b, alpha, V, uu, ww)])
    assert np.array(fn(0.0, 1.0, 0.3)).ravel() == pytest.approx(loads[0, :2], rel=1e-12)


def test_spanwise_loads_of_a_coherent_field_equal_the_coherent_model():
    """A field equal at every station, projected by spanwise_buffeting, drives the span
    model (turbulence="modal") exactly as the span model's own coherent Eq. (21) does at
    α = 0: the two right-hand sides agree at zero rotation."""
    config = ersa.load_config(ersa.example_path().parent / "great_belt_span.toml")
    structure = config.structure
    x = structure.x
    coherent = ersa.build_model(config, None, aerodynamics=True)
    loaded = ersa.build_model(config, None, turbulence="modal")
    assert loaded.wind_names == ("q_VS1", "q_TS1")
    rng = np.random.default_rng(0)
    state = rng.normal(size=coherent.n_states) * 0.01
    state[:2] = 0.0  # q = 0: no α, so Eq. (21) is linear in v(t)
    gust = 1.3
    q_loads = spanwise_buffeting(structure, x, config.static_coefficients,
                                 config.air.density, config.section.half_width, V,
                                 u=np.full((1, x.size), gust))[0]
    a = np.array(coherent.rhs(state, gust, V)).ravel()
    b = np.array(loaded.rhs(state, q_loads, V)).ravel()
    assert b == pytest.approx(a, rel=1e-9, abs=1e-12)


# --------------------------------------------------------------------------- the section default
def test_section_default_is_eq21_unchanged():
    """The default wind record is the one-point Shinozuka record of Eq. (22), and a model
    with the vertical channel, fed w = 0, gives bit for bit the default model's run."""
    config = ersa.load_config(ersa.example_path())
    record = generate_wind(V, 0.05, 60.0, 0.02, seed=1)
    t, u = shinozuka("davenport", V, 0.05, 60.0, 0.02, seed=1, f_max=1.0)
    assert np.array_equal(record.u, u) and np.array_equal(record.t, t)
    default = ersa.build_model(config, "era")
    assert default.wind_names == ("u",)
    both = ersa.build_model(config, "era", turbulence=("u", "w"))
    run = ersa.simulate(default, V, 60.0, {"alpha": 0.01}, wind=record.samples)
    again = ersa.simulate(both, V, 60.0, {"alpha": 0.01},
                          wind=(record.t, np.column_stack([record.u, 0 * record.u])))
    assert np.array_equal(run.states, again.states)
    assert np.array_equal(run.outputs, again.outputs[:, :-1])  # + wind_w
    with pytest.raises(ValueError, match="turbulence must be one of"):
        ersa.build_model(config, "era", turbulence="modal")


def test_cli_defaults_are_the_settings_defaults():
    """The parser writes the defaults out (no numerics at start-up); they must agree."""
    from ersa.cli import build_parser
    from ersa.scenarios import Scenario

    parser = build_parser()
    wind = parser.parse_args(["wind", "--out", "x.csv"])
    d = FieldSettings()
    assert (tuple(wind.components), wind.vertical_spectrum, wind.vertical_ratio,
            wind.decay_u, wind.decay_w) == (d.components, d.vertical_spectrum,
                                            d.vertical_ratio, d.decay_u, d.decay_w)
    scenario = parser.parse_args(["scenario", "x.toml"])
    assert (tuple(scenario.components), scenario.admittance) == \
        (Scenario().components, Scenario().admittance)


def test_scenario_with_vertical_gust_and_admittance():
    """A section scenario with w and Sears' admittance: u is the paper's record, w has
    σ_w = σ_u / 2 from its own phases, both pass the filter; the runs take both."""
    from ersa.scenarios import Scenario, run_scenario

    config = ersa.load_config(ersa.example_path())
    plain = Scenario(duration=30.0)
    scenario = Scenario(duration=30.0, components=("u", "w"), admittance="sears")
    record = scenario.wind()
    assert np.array_equal(record.u, plain.wind().u)
    t, U = Scenario(duration=30.0, components=("u", "w")).wind_input(record, 15.5)
    assert np.array_equal(U[:, 0], record.u)
    assert U[:, 1].std() == pytest.approx(0.5 * record.sigma, rel=1e-12)
    assert abs(np.corrcoef(U[:, 0], U[:, 1])[0, 1]) < 0.3
    filtered = scenario.wind_input(record, config.section.half_width)[1]
    chi = admittance_by_name("sears")
    assert filtered == pytest.approx(chi.apply(U, record.dt, config.section.half_width,
                                               scenario.wind_speed), rel=1e-12)
    result = run_scenario(config, "era", scenario)
    assert not result.diverged and "wind_w" in result.controlled.output_names
    assert result.controlled["wind_w"] == pytest.approx(filtered[:, 1])
    assert plain.wind_input(record, 15.5) is not None and plain.quasi_steady_u
