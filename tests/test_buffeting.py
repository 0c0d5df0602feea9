"""Issue 22: frequency-domain buffeting (ersa.buffeting, ``ersa buffeting``).

Each figure is checked against an expectation from outside the code under test: the
closed form of a linear oscillator under white noise, the mean over seeds of the
time-domain scenarios (within their standard error), an independent numpy assembly of the
span's modal equations written here, and the RFA's own state space (python-control).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import simpson

import ersa
from ersa import cli
from ersa.buffeting import buffeting_response, peak_factor, rfa_check
from ersa.wind.field import FieldSettings

EXAMPLE = ersa.example_path()
SPAN = ersa.example_path("multimode_span.toml")


class White:
    """A white one-sided spectrum S(f) = level [(m/s)²/Hz] (not a unit-variance shape)."""

    def __init__(self, level: float) -> None:
        self.level = level

    def density(self, f, mean_speed, sigma=1.0):
        return np.full(np.shape(f), self.level)


def _sdof_config(tmp_path: Path) -> Path:
    path = tmp_path / "sdof.toml"
    path.write_text("""[section]
mass = 17800.0
inertia = 2.1e6
half_width = 15.5
frequency_vertical = 0.1
frequency_torsional = 0.19
damping_ratio_vertical = 0.01
damping_ratio_torsional = 0.01
[air]
density = 1.25
[aero]
model = "theodorsen"
[aero.static]
drag = 0.0
lift = 0.1
lift_slope = 0.0
moment = 0.0
moment_slope = 0.0
""")
    return path


def test_sdof_under_white_noise_matches_the_closed_form(tmp_path):
    """No self-excited forces, lift from u only: h is a linear oscillator m ẍ + c ẋ + k x = F
    under white one-sided S_F, whose variances are S_F / (4 k c) and S_F / (4 m c)."""
    config = ersa.load_config(_sdof_config(tmp_path))
    s = config.section
    v, level = 35.0, 2.0
    result = buffeting_response(config, None, v, 0.05, settings=FieldSettings(f_max=20.0),
                                spectra={"u": White(level)}, scale_to_band=False,
                                transfer=lambda k: np.zeros(np.shape(k) + (2, 2)),
                                duration=3600.0)
    m, omega = s.mass, 2 * math.pi * s.frequency_vertical
    k, c = m * omega**2, 2 * s.damping_ratio_vertical * m * omega
    s_force = (2 * config.air.density * v * s.half_width * 0.1) ** 2 * level  # (ρvB C_L)² S_u
    assert result.rms["h"] == pytest.approx(math.sqrt(s_force / (4 * k * c)), rel=1e-3)
    assert result.rms["h_dot"] == pytest.approx(math.sqrt(s_force / (4 * m * c)), rel=1e-3)
    assert result.rms["alpha"] < 1e-12  # uncoupled: zero to rounding
    # the zero-upcrossing rate of a lightly damped oscillator's displacement is f_n
    expected = math.sqrt(2 * math.log(s.frequency_vertical * 3600.0))
    expected += 0.5772156649015329 / expected
    assert result.peak_factor["h"] == pytest.approx(expected, rel=2e-3)


def test_peak_factor_is_davenports():
    nu_t = 0.2 * 600.0
    root = math.sqrt(2 * math.log(nu_t))
    assert peak_factor(1.0, (2 * math.pi * 0.2) ** 2, 600.0) == pytest.approx(
        root + 0.5772156649015329 / root, rel=1e-12)


def _time_domain(config, damper, seeds, duration, tu=0.05):
    from ersa.scenarios import Scenario, run_scenario

    controlled, bare = [], []
    for seed in seeds:
        run = run_scenario(config, damper, Scenario(35.0, tu, duration, 0.02, seed))
        controlled.append(np.std(run.controlled["alpha"]))
        bare.append(np.std(run.uncontrolled["alpha"]))
    return np.array(controlled), np.array(bare)


def _within_standard_error(value, samples, confidence=0.99):
    """|value − mean| within the two-sided Student-t interval of the mean's standard error."""
    n = samples.size
    error = samples.std(ddof=1) / math.sqrt(n)
    t = stats.t.ppf(0.5 + confidence / 2, n - 1)
    assert abs(value - samples.mean()) <= t * error, (value, samples.mean(), error)
    return error


@pytest.mark.parametrize("damper", ["era", "rmd", "memd"])
def test_section_alpha_rms_matches_time_domain_scenarios(damper):
    """σ_α with and without the damper at Tu = 5 % against 6 seeds of 600 s scenarios,
    within the 99 % Student-t interval of their mean (the full study is slow, below)."""
    config = ersa.load_config(EXAMPLE)
    controlled, bare = _time_domain(config, damper, range(1, 7), 600.0)
    frequency = buffeting_response(config, damper, 35.0, 0.05, duration=600.0)
    error = _within_standard_error(frequency.rms["alpha"], controlled)
    assert error < 0.1 * controlled.mean()  # the tolerance is a real one
    uncontrolled = buffeting_response(config, None, 35.0, 0.05, duration=600.0)
    _within_standard_error(uncontrolled.rms["alpha"], bare)


@pytest.mark.slow
@pytest.mark.parametrize("damper, tu", [("era", 0.002), ("rmd", 0.05), ("memd", 0.05)])
def test_section_alpha_rms_matches_twenty_one_hour_scenarios(damper, tu):
    """20 seeds of 1 h: their standard error is about 0.07 % (each record has exactly
    σ_u = Tu v). ERA is checked at Tu = 0.2 %: at 5 % its arms' nonlinearity lifts the
    time-domain σ_α 0.6 % above the linear one, 8 standard errors (the test below)."""
    config = ersa.load_config(EXAMPLE)
    controlled, bare = _time_domain(config, damper, range(1, 21), 3600.0, tu)
    frequency = buffeting_response(config, damper, 35.0, tu, duration=3600.0)
    _within_standard_error(frequency.rms["alpha"], controlled)
    _within_standard_error(buffeting_response(config, None, 35.0, tu,
                                              duration=3600.0).rms["alpha"], bare)


@pytest.mark.slow
def test_era_nonlinearity_at_five_percent_is_below_one_percent():
    """ERA at Tu = 5 %, 20 × 1 h: the time-domain mean exceeds the linear σ_α by 0.6 %
    (measured), more than its standard error: the arms' kinematics and the scheduled law
    are amplitude-dependent. At Tu = 0.2 % the two agree within the standard error."""
    config = ersa.load_config(EXAMPLE)
    controlled, _ = _time_domain(config, "era", range(1, 21), 3600.0)
    linear = buffeting_response(config, "era", 35.0, 0.05, duration=3600.0).rms["alpha"]
    assert 0 < controlled.mean() / linear - 1 < 0.01


def _test_transfer(k):
    """A smooth Q(k) in Starossek's notation (made up, lightly aerodynamic)."""
    k = np.asarray(k, dtype=float)[..., None, None]
    q0 = np.array([[0.0, -1.5], [0.0, 0.8]])
    q1 = np.array([[-0.8, -0.7], [0.5, -0.1]])
    return q0 + 1j * k * q1


def test_span_matches_an_independent_numpy_assembly():
    """The bare span with coherent-in-part u: modal mass, stiffness, damping, strip
    self-excited forces and coherent buffeting assembled here in numpy, solved per
    frequency, against buffeting_response on the same frequency grid."""
    config = ersa.load_config(SPAN)
    st, s = config.structure, config.section
    v, tu, rho, b = 35.0, 0.05, config.air.density, s.half_width
    f = np.geomspace(1e-3, 1.0, 3000)
    settings = FieldSettings(f_max=1.0)
    result = buffeting_response(config, None, v, tu, settings=settings, frequencies=f,
                                scale_to_band=False, transfer=_test_transfer,
                                stations=[812.0])
    x, phi = st.x, st.shapes  # (n_x, 3, n_m)
    n_m = phi.shape[2]
    mass = simpson(s.mass * phi[:, 0, :, None] * phi[:, 0, None, :]
                   + s.inertia * phi[:, 1, :, None] * phi[:, 1, None, :], x=x, axis=0)
    omega_n = np.array([2 * math.pi * m.frequency for m in st.modes])
    zeta = np.array([m.damping_ratio for m in st.modes])
    K = np.diag(omega_n**2 * np.diag(mass))
    C = np.diag(2 * zeta * omega_n * np.diag(mass))
    S = np.diag([1 / b, 1.0])
    coeff = config.static_coefficients
    g_u = np.array([-rho * v * b * 2 * coeff.lift, 2 * rho * v * b**2 * 2 * coeff.moment])
    w = simpson(np.eye(x.size), x=x, axis=1)  # Simpson weights of the stations
    load = w[:, None] * np.einsum("c,xcm->xm", g_u, phi[:, :2, :])  # (n_x, n_m)
    davenport = ersa.wind.Davenport()
    s_u = davenport.density(f, v, tu * v)
    h_mid = st.shape_at(np.array([812.0]))[0, 0, :]
    psd = np.empty(f.size)
    for i, fi in enumerate(f):
        om = 2 * math.pi * fi
        q_aero = math.pi * rho * v**2 * b**2 * (S @ _test_transfer(om * b / v) @ S)
        aero = simpson(np.einsum("xcm,cd,xdn->xmn", phi[:, :2, :], q_aero, phi[:, :2, :]),
                       x=x, axis=0)
        coh = np.exp(-10.0 * fi * np.abs(x[:, None] - x[None, :]) / v)
        s_q = s_u[i] * load.T @ coh @ load
        H = np.linalg.inv(-om**2 * mass + 1j * om * C + K - aero)
        t = h_mid @ H
        psd[i] = (t @ s_q @ t.conj()).real
    expected = math.sqrt(np.trapezoid(psd, f))
    assert n_m == 5
    assert result.rms["h@812"] == pytest.approx(expected, rel=2e-3)
    assert np.allclose(result.spectrum("h@812"), psd, rtol=5e-3, atol=1e-6 * psd.max())


def test_span_variance_splits_into_background_and_resonant():
    config = ersa.load_config(SPAN)
    r = buffeting_response(config, None, 35.0, 0.05, stations=[812.0])
    background, resonant = r.modal["background"]["h@812"], r.modal["resonant"]["h@812"]
    assert background > 0 and resonant > 0
    assert background + resonant == pytest.approx(r.rms["h@812"] ** 2, rel=1e-12)
    assert r.modal["background"]["h_ddot@812"] == 0.0


def test_rfa_state_space_gives_the_same_psd_on_its_own_q():
    """The example's aerodynamics is an RFA: p-k style Q(k) of the RFA and the time-domain
    state space with lag states are the same linear system, to rounding."""
    config = ersa.load_config(EXAMPLE)
    for damper in (None, "era", "rmd", "memd"):
        check = rfa_check(config, damper)
        assert max(check["relative_difference"].values()) < 1e-9
        assert check["psd_alpha_max_relative_difference"] < 1e-9


def _measured_config(tmp_path):
    """The example with its derivative table (sampled from the paper's RFA, Eq. 25, at
    k = 0.157 to 1.571) in place of the RFA: the fit is ersa's own."""
    text = Path(str(EXAMPLE)).read_text()
    csv = Path(str(EXAMPLE)).parent / "great_belt_derivatives.csv"
    start, end = text.index("[aero]"), text.index("[aero.static]")
    path = tmp_path / "measured.toml"
    path.write_text(text[:start] + f'[aero]\nmodel = "derivatives"\nderivatives = "{csv}"\n\n'
                    + text[end:])
    return ersa.load_config(path)


@pytest.mark.slow  # fitting the RFA to the table takes minutes on a loaded machine
def test_rfa_check_on_measured_derivatives_agrees_within_one_percent_in_the_fitted_band(
        tmp_path):
    """Where the fit was made (k in the table's range: 0.056 to 0.56 Hz at 35 m/s) the RFA
    state space and the exact derivatives give the same RMS within 1 %, for every
    coordinate with and without each damper. Over the whole 1 Hz band they differ by up
    to 1.5 % (ERA's σ_α): below the table's lowest k the exact path holds the table's
    quasi-steady extrapolation (Re Q kept at its k = 0.157 value), while the fit follows
    the RFA the table was sampled from: with that RFA as Q(k) (the truth, from outside the
    fit) the whole band agrees with the fit's within 0.3 % (measured 0.11-0.23 %)."""
    from ersa.flutter.aeromodel import aero_model

    config = _measured_config(tmp_path)
    paper = ersa.load_config(EXAMPLE).aero
    fit = aero_model(config).rfa
    for damper in (None, "era", "rmd", "memd"):
        check = rfa_check(config, damper)
        assert check["band_hz"] == pytest.approx([0.0565, 0.5645], rel=1e-3)
        assert max(check["relative_difference"].values()) < 0.01, check
        assert 0.1 < check["outside_share"]["h"] < 0.4  # the gusts below the table
        truth = buffeting_response(config, damper, transfer=paper.evaluate)
        fitted = buffeting_response(config, damper, transfer=fit.evaluate)
        for name in ("h", "alpha"):
            assert fitted.rms[name] == pytest.approx(truth.rms[name], rel=3e-3)
    assert check["relative_difference_all"]["h"] > 0.01  # the extrapolation, not the fit


def test_cli_json_has_the_issues_keys(capsys):
    assert cli.main(["buffeting", str(EXAMPLE), "--damper", "rmd", "--v", "30", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("rms", "peak", "peak_factor", "wind_speed", "turbulence_intensity", "damper",
                "duration"):
        assert key in data
    assert data["damper"] == "rmd" and data["wind_speed"] == 30.0
    for name in ("h", "alpha", "h_ddot", "alpha_ddot", "gamma", "Mc"):
        assert data["rms"][name] > 0 and data["peak"][name] > data["rms"][name]


def test_cli_writes_the_psd_csv_and_plot(tmp_path, capsys):
    out, plot = tmp_path / "psd.csv", tmp_path / "psd.png"
    assert cli.main(["buffeting", str(EXAMPLE), "--damper", "era", "--out", str(out),
                     "--plot", str(plot)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[0] == "f_hz" and "S_alpha" in header and "S_gamma1" in header
    assert plot.stat().st_size > 1000


@pytest.mark.parametrize("argv, words", [
    (["--damper", "none", "--v", "-3"], ("wind speed",)),
    (["--damper", "none", "--tu", "2"], ("turbulence intensity",)),
    (["--damper", "none", "--duration", "0"], ("duration",)),
    (["--damper", "none", "--stations", "10"], ("span model",)),
    (["--damper", "none", "--f-max", "-1"], ("f_max",)),
    (["--damper", "nope"], ("nope",)),
])
def test_cli_refuses_bad_input_in_one_line(argv, words, capsys):
    assert cli.main(["buffeting", str(EXAMPLE), *argv]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("ersa: error:")]
    assert len(lines) == 1 and "Traceback" not in err
    for word in words:
        assert word in lines[0]


@pytest.mark.slow
def test_twelve_mode_span_matches_the_multi_point_synthesis(tmp_path):
    """The 12-mode span of ``ersa bench`` with u and w and coherence, bare deck: h and α at
    mid-span against 8 time-domain runs on the multi-point field (750 s, the first 150 s
    of build-up dropped), within the 99 % Student-t interval of their mean. At 25 m/s
    every mode decays within 60 s; at 35 m/s one has ζ = 0.0007 (a 1450 s decay time) and
    no 600 s record is stationary."""
    import sys

    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from bench import span_benchmark_config

    from ersa.models.aero import spanwise_buffeting
    from ersa.models.modal import station_response
    from ersa.wind.field import generate_field

    span = span_benchmark_config(tmp_path, 12, 50)
    x, v = span.structure.x, 25.0
    settings = FieldSettings(components=("u", "w"))
    frequency = buffeting_response(span, None, v, 0.05, settings=settings, stations=[812.0],
                                   duration=750.0)
    model = ersa.build_model(span, None, turbulence="modal")
    alpha, h = [], []
    for seed in range(1, 9):
        field = generate_field(v, 0.05, 750.0, 0.02, x, seed, settings)
        loads = spanwise_buffeting(span.structure, x, span.static_coefficients,
                                   span.air.density, span.section.half_width, v, field.u,
                                   field.w)
        run = ersa.simulate(model, v, 750.0, wind=(field.t, loads))
        deck = station_response(model, run.states, [812.0])
        alpha.append(deck["alpha@812"][7500:].std())
        h.append(deck["h@812"][7500:].std())
    _within_standard_error(frequency.rms["alpha@812"], np.array(alpha))
    _within_standard_error(frequency.rms["h@812"], np.array(h))


def test_mean_control_power_is_the_gaussian_closed_form():
    """RMD: W_c = I_c γ̈ γ̇ with γ̇, γ̈ jointly Gaussian and uncorrelated (a stationary
    process and its derivative), so E|W_c| = (2/π) I_c σ_γ̇ σ_γ̈ and its RMS
    I_c σ_γ̇ σ_γ̈ (E[X²Y²] = σ_x² σ_y² (1 + 2ρ²), ρ = 0)."""
    config = ersa.load_config(EXAMPLE)
    r = buffeting_response(config, "rmd", 35.0, 0.05)
    inertia = config.dampers["rmd"].rotor_inertia
    product = inertia * r.rms["gamma_dot"] * r.rms["gamma_ddot"]
    assert r.power["power"]["mean"] == pytest.approx(2 / math.pi * product, rel=0.01)
    assert r.power["power"]["rms"] == pytest.approx(product, rel=0.01)
    assert r.power["power"]["energy"] == pytest.approx(600.0 * r.power["power"]["mean"])


def test_compare_frequency_gives_table_two_without_simulation(capsys):
    assert cli.main(["compare", str(EXAMPLE), "--method", "frequency", "--tu", "0.05",
                     "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["method"] == "frequency" and data["tu"] == [0.05]
    for name in ("era", "rmd", "memd"):
        row = data["dampers"][name]
        assert 0 < row["J3"][0] < 1 and 0 < row["J5"][0] < 1
        assert row["J9"][0] > 0 and row["J10_rms"][0] > 0
    # the paper's ordering of the control energy: ERA < MEMD < RMD
    j9 = {n: data["dampers"][n]["J9"][0] for n in ("era", "rmd", "memd")}
    assert j9["era"] < j9["memd"] < j9["rmd"]


def test_cli_on_a_span_reports_stations_devices_and_the_split(capsys):
    assert cli.main(["buffeting", str(SPAN), "--damper", "memd", "--components", "u", "w",
                     "--stations", "406", "812", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for name in ("h@406", "alpha@812", "alpha_ddot@812", "q_TS1", "u_1", "u_2"):
        assert data["rms"][name] > 0
    split = data["variance_split"]
    assert split["background"]["h@812"] + split["resonant"]["h@812"] == pytest.approx(
        data["rms"]["h@812"] ** 2)


def test_cross_spectra_are_hermitian_with_the_auto_spectra_on_the_diagonal():
    r = buffeting_response(ersa.load_config(EXAMPLE), "era", 35.0, 0.05)
    S = r.cross_spectra(["h", "alpha", "gamma1"])
    assert np.allclose(S, np.conj(np.swapaxes(S, 1, 2)))
    assert np.allclose(np.einsum("fii->fi", S).real, r.psd[:, [r.names.index(n) for n in
                                                                ("h", "alpha", "gamma1")]])
    # a PSD matrix: |S_xy|² <= S_xx S_yy (coherence at most 1)
    assert np.all(np.abs(S[:, 0, 1]) ** 2 <= S[:, 0, 0].real * S[:, 1, 1].real * (1 + 1e-9))


def test_compare_both_puts_the_frequency_domain_beside_the_scenarios(capsys):
    assert cli.main(["compare", str(EXAMPLE), "--method", "both", "--tu", "0.05",
                     "--duration", "20"]) == 0
    table = capsys.readouterr().out
    for row in ("| J3 |", "| J3_frequency |", "| J9_frequency |", "| J10_rms |", "| J11 |"):
        assert row in table


def _variance(c, r, power):
    """∫ ω^(2 power) c H_q S_F H_qᴴ cᴴ df for a row c(ω) on the coordinates (numpy)."""
    omega = 2 * math.pi * r.frequencies_hz
    t = np.einsum("fq,fqe->fe", c, r.coordinate_transfer)
    s = np.einsum("fe,fed,fd->f", t, r.force_psd, t.conj()).real
    return float(np.trapezoid(omega ** (2 * power) * s, r.frequencies_hz))


def test_span_control_power_is_the_devices_gaussian_sum():
    """A span's control power is the damper's Eq. (29) summed over its devices, each times
    its length ℓ, for the Gaussian response: written here in numpy from the coordinates'
    response. RMD at mid-span (ℓ = 200 m): W = ℓ I_c |γ̈ γ̇|, E|W| = (2/π) ℓ I_c σ_γ̇ σ_γ̈
    and RMS ℓ I_c σ_γ̇ σ_γ̈ (a stationary γ̇ and γ̈ are uncorrelated). Two MEMD devices
    (ℓ = 150 m each): u_k = (P + iωD) α(x_k), E|W| = Σ_k (2/π) ℓ m_c σ_u̇k σ_ük."""
    config = ersa.load_config(SPAN)
    st = config.structure
    rmd = buffeting_response(config, "rmd", 35.0, 0.05)
    omega = 2 * math.pi * rmd.frequencies_hz
    n_q = rmd.coordinate_transfer.shape[1]
    gamma = np.zeros((omega.size, n_q))
    gamma[:, st.n_modes] = 1.0  # the rotor angle follows the modal coordinates
    inertia = config.dampers["rmd"].rotor_inertia
    product = 200.0 * inertia * math.sqrt(_variance(gamma, rmd, 1) * _variance(gamma, rmd, 2))
    assert rmd.power["power"]["mean"] == pytest.approx(2 / math.pi * product, rel=0.01)
    assert rmd.power["power"]["rms"] == pytest.approx(product, rel=0.01)
    assert rmd.power["power"]["energy"] == pytest.approx(600.0 * rmd.power["power"]["mean"])

    memd = buffeting_response(config, "memd", 35.0, 0.05)
    omega = 2 * math.pi * memd.frequencies_hz
    gains = config.dampers["memd"].controller
    phi_alpha = st.shape_at(np.array([600.0, 1024.0]))[:, 1, :]  # (device, mode)
    expected = 0.0
    for k in range(2):
        u = np.zeros((omega.size, memd.coordinate_transfer.shape[1]), dtype=complex)
        u[:, :st.n_modes] = (gains.proportional + 1j * omega * gains.derivative)[:, None] \
            * phi_alpha[k]
        expected += 2 / math.pi * 150.0 * config.dampers["memd"].mass * math.sqrt(
            _variance(u, memd, 1) * _variance(u, memd, 2))
        # the device's input is the same linear law
        assert memd.rms[f"u_{k + 1}"] == pytest.approx(math.sqrt(_variance(u, memd, 0)),
                                                       rel=1e-9)
    assert memd.power["power"]["mean"] == pytest.approx(expected, rel=0.01)


# IABSE benchmark step 11a (a 2-DOF section of B = 31 m, flat-plate aerodynamics, vertical
# turbulence only), as wawi's tests set it up (knutankv/wawi, tests/test_IABSE_step11a.py
# and tests/models/model_11a): m = 22 740 kg/m, I = 2.47e6 kg m²/m, k_z = 8977.39 N/m²,
# k_θ = 7.536e6 N m/m, ζ = 0.3 %, ρ = 1.22 kg/m³, C_L' = 2π, C_M' = π/2, I_w = 5 %, a von
# Kármán w spectrum with L_w = 20 m and an admittance χ(f̂) = 2(7f̂ − 1 + e^−7f̂)/(7f̂)²,
# f̂ = fB/V, on the force amplitude. The RMS values are the IABSE report's (wawi's test
# accepts 10 % on σ_z and 20 % on B/2·σ_θ: the report's participants spread 5–25 %).
IABSE_11A = {"mass": 22740.0, "inertia": 2.47e6, "k_z": 8977.39216323088,
             "k_theta": 7536093.564553846, "zeta": 0.003, "rho": 1.22, "B": 31.0,
             "Iw": 0.05, "Lw": 20.0}
IABSE_11A_RMS = {15: (0.2603, 0.0419), 30: (0.778, 0.2027), 45: (1.3404, 0.4792),
                 60: (2.1601, 0.9306)}


def _davenport_admittance(f, v):
    x = 7.0 * f * IABSE_11A["B"] / v
    return 2 * (x - 1 + np.exp(-x)) / x**2


class IabseVerticalGusts:
    """The w spectrum of step 11a times χ²: one-sided per Hz, its own σ_w = I_w V."""

    def density(self, f, mean_speed, sigma=1.0):
        f = np.asarray(f, dtype=float)
        s2 = (IABSE_11A["Iw"] * mean_speed) ** 2
        n = f * IABSE_11A["Lw"] / mean_speed
        s = s2 * 4 * n * (1 + 755.2 * n**2) / (1 + 283.2 * n**2) ** (11 / 6) / f
        return s * _davenport_admittance(f, mean_speed) ** 2


def _wawi_style_rms(v, f, rotary_inertia=False):
    """σ_z, σ_θ of step 11a in wawi's formulation, written here in numpy: z up, θ of
    wawi's sign; Scanlan's flat-plate derivatives at v_r = V/(Bω) from Theodorsen's
    C(k) = F + iG, k = 1/(2 v_r); K_ae = ½ρB²ω² [[H4, −B H3], [−B A4, B² A3]],
    C_ae = ½ρB²ω [[H1, −B H2], [−B A1, B² A2]]; the buffeting load per unit w
    ½ρVB (C_L' + D/B C_D, −B C_M') χ; H(ω) = (−ω²M + iω(C − C_ae) + K − K_ae)⁻¹.

    wawi's flat-plate A3* omits the plate's apparent rotary inertia πρb⁴/8 of
    Theodorsen's moment (its H4* keeps the apparent heave mass): ``rotary_inertia``
    adds it, A3* += π/64."""
    from scipy.special import hankel2

    p = IABSE_11A
    B, rho = p["B"], p["rho"]
    M = np.diag([p["mass"], p["inertia"]])
    K = np.diag([p["k_z"], p["k_theta"]])
    C = 2 * p["zeta"] * np.sqrt(K * M)
    omega = 2 * math.pi * f
    vr = v / (B * omega)
    k = 1 / (2 * vr)
    theodorsen = hankel2(1, k) / (hankel2(1, k) + 1j * hankel2(0, k))
    F, G = theodorsen.real, theodorsen.imag
    H1, H2 = -2 * math.pi * F * vr, math.pi / 2 * (1 + F + 4 * G * vr) * vr
    H3, H4 = 2 * math.pi * (F * vr - G / 4) * vr, math.pi / 2 * (1 + 4 * G * vr)
    A1, A2 = -math.pi / 2 * F * vr, -math.pi / 8 * (1 - F - 4 * G * vr) * vr
    A3, A4 = math.pi / 2 * (F * vr - G / 4) * vr, math.pi / 2 * G * vr
    if rotary_inertia:
        A3 = A3 + math.pi / 64
    half = 0.5 * rho * B**2
    Kae = half * omega[:, None, None] ** 2 * np.stack(
        [np.stack([H4, -B * H3], -1), np.stack([-B * A4, B**2 * A3], -1)], -2)
    Cae = half * omega[:, None, None] * np.stack(
        [np.stack([H1, -B * H2], -1), np.stack([-B * A1, B**2 * A2], -1)], -2)
    impedance = (-omega[:, None, None] ** 2 * M + 1j * omega[:, None, None] * (C - Cae)
                 + K - Kae)
    load = 0.5 * rho * v * B * np.array([2 * math.pi, -B * math.pi / 2])
    response = np.linalg.solve(impedance, np.broadcast_to(load, (f.size, 2))[..., None])[..., 0]
    s_w = IabseVerticalGusts().density(f, v)
    psd = np.abs(response) ** 2 * s_w[:, None]
    return np.sqrt(np.trapezoid(psd, f, axis=0))


def _iabse_config(tmp_path):
    p = IABSE_11A
    path = tmp_path / "iabse_11a.toml"
    path.write_text(f"""[section]
mass = {p['mass']}
inertia = {p['inertia']}
half_width = {p['B'] / 2}
frequency_vertical = {math.sqrt(p['k_z'] / p['mass']) / (2 * math.pi)!r}
frequency_torsional = {math.sqrt(p['k_theta'] / p['inertia']) / (2 * math.pi)!r}
damping_ratio_vertical = {p['zeta']}
damping_ratio_torsional = {p['zeta']}
[air]
density = {p['rho']}
[aero]
model = "theodorsen"
[aero.static]
drag = 0.0
lift = 0.0
lift_slope = {2 * math.pi!r}
moment = 0.0
moment_slope = {math.pi / 2!r}
""")
    return ersa.load_config(path)


@pytest.mark.parametrize("v", sorted(IABSE_11A_RMS))
def test_iabse_step_11a_against_wawis_formulation_and_the_report(tmp_path, v):
    """ersa's section under vertical gusts on Theodorsen's plate against an independent
    numpy implementation of wawi's frequency-domain buffeting (Scanlan derivatives,
    aerodynamic stiffness and damping matrices, Øiseth's load matrix) within 2 %
    (measured 0.02-0.12 % on σ_z, 0.2-0.9 % on σ_θ), and against the IABSE report's RMS
    within wawi's own tolerances (10 %, 20 %; measured 1-4 % and 5-17 %). The residual is
    the plate's apparent rotary inertia, which wawi's A3* drops: with it the two agree
    within 10⁻⁴ (measured < 10⁻⁵)."""
    config = _iabse_config(tmp_path)
    f = np.unique(np.concatenate([np.geomspace(1e-4, 2.0, 20000),
                                  np.linspace(0.05, 0.35, 20000)]))
    result = buffeting_response(config, None, float(v), 0.05,
                                settings=FieldSettings(components=("w",)), frequencies=f,
                                spectra={"w": IabseVerticalGusts()}, scale_to_band=False)
    sigma_z, sigma_theta = _wawi_style_rms(float(v), f)
    assert result.rms["h"] == pytest.approx(sigma_z, rel=0.02)
    assert result.rms["alpha"] == pytest.approx(sigma_theta, rel=0.02)
    full = _wawi_style_rms(float(v), f, rotary_inertia=True)
    assert result.rms["h"] == pytest.approx(full[0], rel=1e-4)
    assert result.rms["alpha"] == pytest.approx(full[1], rel=1e-4)
    report_z, report_theta = IABSE_11A_RMS[v]
    assert result.rms["h"] == pytest.approx(report_z, rel=0.10)
    assert IABSE_11A["B"] / 2 * result.rms["alpha"] == pytest.approx(report_theta, rel=0.20)


def test_cli_reports_the_rfa_check(capsys):
    """On the example (an RFA given as such) the state space and the exact path are the
    same linear system: the reported difference is zero to rounding."""
    assert cli.main(["buffeting", str(EXAMPLE), "--damper", "era", "--rfa-check",
                     "--json"]) == 0
    captured = capsys.readouterr()
    check = json.loads(captured.out)["rfa_check"]
    assert set(check["relative_difference"]) == {"h", "alpha", "gamma1", "gamma2"}
    assert max(check["relative_difference"].values()) < 1e-9
    assert "RFA check: sigma_alpha" in captured.err


def test_the_share_of_variance_outside_the_table_is_reported(tmp_path, capsys):
    """On a table, σ² from frequencies whose k = 2πfb/v lies outside the data is the
    extrapolation's, not the measurement's: its share is integrated here from the PSD with
    the table's band read from the CSV and converted by f = kv/(2πb) in the test."""
    config = _measured_config(tmp_path)
    v = 35.0
    result = buffeting_response(config, "era", v, 0.05)
    lines = (Path(str(EXAMPLE)).parent / "great_belt_derivatives.csv").read_text().splitlines()
    k_data = np.array([float(line.split(",")[0]) for line in lines
                       if line.strip() and not line.startswith(("#", "k,"))])
    b = config.section.half_width
    f_lo, f_hi = k_data.min() * v / (2 * math.pi * b), k_data.max() * v / (2 * math.pi * b)
    f = result.frequencies_hz
    outside = (f < f_lo * (1 - 1e-9)) | (f > f_hi * (1 + 1e-9))
    shares = result.extrapolated["share"]
    assert result.extrapolated["band_hz"] == pytest.approx([f_lo, f_hi], rel=1e-9)
    for name in ("h", "alpha", "gamma1"):
        S = result.spectrum(name)
        expected = np.trapezoid(np.where(outside, S, 0.0), f) / np.trapezoid(S, f)
        assert shares[name] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    # the wind's energy below 0.0565 Hz carries a large part of the deck's pitch
    assert 0.05 < shares["alpha"] < 0.9
    assert cli.main(["buffeting", str(tmp_path / "measured.toml"), "--damper", "era",
                     "--json"]) == 0
    captured = capsys.readouterr()
    assert "outside the table's k = 0.157-1.57" in captured.err
    assert json.loads(captured.out)["extrapolated"]["share"]["alpha"] == \
        pytest.approx(shares["alpha"], rel=1e-9)


def test_a_closed_form_model_reports_no_extrapolation():
    """Theodorsen's plate and the RFA hold at every k: nothing is extrapolated."""
    assert buffeting_response(ersa.load_config(EXAMPLE), "rmd", 30.0, 0.05).extrapolated == {}
