"""Wind fluctuation spectra and synthesis (ersa.wind): Eqs. (22) and (23)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.fft
from scipy.integrate import quad

from ersa.errors import SimulationError
from ersa.wind import (
    VON_KARMAN_CONSTANT,
    Davenport,
    Kaimal,
    VonKarman,
    WindRecord,
    band_spectrum,
    default_band,
    fft_synthesis,
    generate_wind,
    shinozuka,
    shinozuka_frequencies,
    spectrum_by_name,
)

V, TU = 35.0, 0.05
SIGMA = TU * V  # Eq. (23): 1.75 m/s
SPECTRA = [Davenport(), Kaimal(), Kaimal(coefficient=6.868), VonKarman(), VonKarman(length=90.0)]
METHODS = [shinozuka, fft_synthesis]


# --------------------------------------------------------------------------- spectra
@pytest.mark.parametrize("spectrum", SPECTRA, ids=repr)
def test_variance_integral_is_one(spectrum):
    """∫ f S / σ² d(ln f) = 1 by quadrature over log f (tails beyond 1e-10–1e12 Hz < 1e-8)."""
    f = np.logspace(-10.0, 12.0, 220_001)
    integral = np.trapezoid(spectrum.normalised(f, V), np.log(f))
    assert abs(integral - 1.0) < 1e-6  # brief asks 1e-3; the forms are exact
    # the density itself integrates to σ²
    assert np.trapezoid(spectrum.density(f, V, SIGMA) * f, np.log(f)) == pytest.approx(
        SIGMA**2, rel=1e-6)


def test_von_karman_constant():
    # 4 π Γ(1/3)² / Γ(5/6)² = 70.780…; the rounded 70.8 would leave 1.4e-4 of σ² out
    assert VON_KARMAN_CONSTANT == pytest.approx(70.78013, abs=1e-5)
    exact = quad(lambda x: 4.0 / (1.0 + VON_KARMAN_CONSTANT * x**2) ** (5 / 6), 0, np.inf)[0]
    rounded = quad(lambda x: 4.0 / (1.0 + 70.8 * x**2) ** (5 / 6), 0, np.inf)[0]
    assert exact == pytest.approx(1.0, abs=1e-9)
    assert rounded == pytest.approx(0.999860, abs=1e-6)


def test_davenport_by_hand():
    # L = 1200 m, v = 30 m/s, f = 0.025 Hz: x = 1, f S / σ² = (2/3) / 2^(4/3) = 0.2645668
    spectrum = Davenport()
    assert spectrum.normalised(0.025, 30.0) == pytest.approx(0.26456684, rel=1e-7)
    # σ = 1.5 m/s: S = 0.2645668 · 2.25 / 0.025 = 23.811016 (m/s)²/Hz
    assert spectrum.density(0.025, 30.0, 1.5) == pytest.approx(23.811016, rel=1e-7)
    # peak of f S at x = √3, value (2/3) · 3 / 4^(4/3) = 0.31498
    f_peak = math.sqrt(3.0) * 30.0 / 1200.0
    assert spectrum.normalised(f_peak, 30.0) == pytest.approx(2.0 / 4.0 ** (4 / 3), rel=1e-12)
    assert spectrum.density(0.0, 30.0, 1.5) == 0.0


def test_low_frequency_limits_and_consistency():
    f = np.array([0.0, 0.01, 0.1, 1.0])
    assert Kaimal().density(0.0, V, SIGMA) == pytest.approx(6.8 * SIGMA**2 * 180.0 / V)
    assert VonKarman().density(0.0, V, SIGMA) == pytest.approx(4.0 * SIGMA**2 * 180.0 / V)
    for spectrum in SPECTRA:
        s = spectrum.density(f, V, SIGMA)
        assert np.allclose(f * s / SIGMA**2, spectrum.normalised(f, V), rtol=1e-13, atol=0)


def test_spectrum_by_name():
    assert spectrum_by_name("davenport") == Davenport()
    assert spectrum_by_name("Kaimal", length=150.0) == Kaimal(length=150.0)
    assert spectrum_by_name("von_karman") == VonKarman()
    assert spectrum_by_name("Von Kármán").name == "vonkarman"
    with pytest.raises(SimulationError, match="unknown wind spectrum 'harris'"):
        spectrum_by_name("harris")
    with pytest.raises(SimulationError, match="bad parameters for the davenport spectrum"):
        spectrum_by_name("davenport", coefficient=2.0)
    with pytest.raises(SimulationError, match="length scale must be positive"):
        Davenport(length=-1.0)


# --------------------------------------------------------------------------- synthesis
@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.__name__)
@pytest.mark.parametrize("duration, dt", [(3600.0, 0.1), (300.0, 0.02), (20.0, 0.005)])
def test_exact_turbulence_intensity(method, duration, dt):
    t, u = method("davenport", V, TU, duration, dt, seed=11)
    assert t.size == round(duration / dt) + 1 and t[-1] == pytest.approx(duration)
    assert abs(u.std() / SIGMA - 1.0) < 1e-3  # brief: 0.1 %; measured ~1e-16
    assert u.std() == pytest.approx(1.75, rel=1e-12)
    assert abs(u.mean()) < 1e-12 * SIGMA
    assert np.all(np.isfinite(u))


def test_zero_intensity_is_calm():
    t, u = shinozuka("kaimal", V, 0.0, 10.0, 0.1, seed=1)
    assert np.array_equal(u, np.zeros_like(t))


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.__name__)
def test_seeds(method):
    a = method("davenport", V, TU, 600.0, 0.1, seed=5)[1]
    b = method("davenport", V, TU, 600.0, 0.1, seed=5)[1]
    c = method("davenport", V, TU, 600.0, 0.1, seed=6)[1]
    d = method("davenport", V, TU, 600.0, 0.1, rng=np.random.default_rng(5))[1]
    assert np.array_equal(a, b) and np.array_equal(a, d)
    assert not np.array_equal(a, c)
    assert np.abs(a - c).max() > SIGMA  # not a rounding difference: another record


def test_shinozuka_frequencies_are_proportional():
    f_min, f_max = default_band(3600.0, 0.1)
    assert (f_min, f_max) == (1 / 3600.0, 5.0)
    f, df = shinozuka_frequencies(f_min, f_max, 1000)
    ratio = f[1:] / f[:-1]
    assert np.allclose(ratio, ratio[0], rtol=1e-12, atol=0)
    assert ratio[0] == pytest.approx((f_max / f_min) ** (1 / 1000), rel=1e-12)
    assert np.allclose(df[1:] / df[:-1], ratio[0], rtol=1e-12, atol=0)  # proportional Δf
    assert df.sum() == pytest.approx(f_max - f_min, rel=1e-12)
    edges = np.concatenate([[f_min], f_min + np.cumsum(df)])
    assert np.allclose(f, 0.5 * (edges[:-1] + edges[1:]), rtol=1e-12)  # mean of interval
    assert default_band(300.0, 0.02) == (1e-3, 10.0)


def test_shinozuka_is_eq22():
    """The blocked evaluation equals Eq. (22) summed directly, cosine by cosine."""
    spectrum, n_f, duration, dt = VonKarman(), 40, 200.0, 0.05
    t, u = shinozuka(spectrum, V, TU, duration, dt, seed=3, n_frequencies=n_f,
                     f_min=0.002, f_max=2.0)
    f, df = shinozuka_frequencies(0.002, 2.0, n_f)
    phases = np.random.default_rng(3).uniform(0.0, 2 * np.pi, n_f)
    amplitudes = np.sqrt(2 * spectrum.density(f, V, 1.0) * df)
    direct = np.cos(2 * np.pi * np.outer(t, f) + phases) @ amplitudes
    direct = (direct - direct.mean()) * SIGMA / (direct - direct.mean()).std()
    assert np.abs(u - direct).max() < 1e-10 * SIGMA


def test_fft_synthesis_is_a_cosine_sum():
    """The FFT record equals Σ √(2 S Δf) cos(2π k Δf t + φ_k) on its grid."""
    spectrum, duration, dt = Kaimal(), 50.0, 0.1
    t, u = fft_synthesis(spectrum, V, TU, duration, dt, seed=4, f_max=1.0)
    m = scipy.fft.next_fast_len(t.size, real=True)
    df = 1.0 / (m * dt)
    k = np.arange(1, (m - 1) // 2 + 1)
    phases = np.random.default_rng(4).uniform(0.0, 2 * np.pi, k.size)
    keep = k * df <= 1.0
    f = k[keep] * df
    direct = np.cos(2 * np.pi * np.outer(t, f) + phases[keep]) @ np.sqrt(
        2 * spectrum.density(f, V, 1.0) * df)
    direct = (direct - direct.mean()) * SIGMA / (direct - direct.mean()).std()
    assert np.abs(u - direct).max() < 1e-10 * SIGMA


# --------------------------------------------------------------------------- spectra of records
def _band_errors(method, duration, seed):
    spectrum = Davenport()
    t, u = method(spectrum, V, TU, duration, 0.1, seed=seed)
    bands = band_spectrum(t, u, 1, 0.005, 0.5,
                          target=lambda f: spectrum.density(f, V, SIGMA))
    return bands


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.__name__)
def test_one_hour_follows_target_in_octaves(method):
    """Welch PSD of 3600 s at dt = 0.1 s (v = 35 m/s, Tu = 0.05, Davenport), seed 1.

    TOLERANCE 25 % in every band of 0.005–0.5 Hz (7 bands of ≤ 1 octave). Measured max
    |error|: 0.19 (shinozuka), 0.16 (fft). The sampling error of a band average is
    ≈ 1/√(B T): 24 % in the lowest octave of a 1 h record, so 25 % is only ~1σ there
    (over seeds 0–199, 65 % of shinozuka and 95 % of fft records pass); the 10 h test
    below is the seed-robust check. All bands also carry +3.3 %: the variance above
    5 Hz, put back into the band by the exact-Tu scaling.
    """
    bands = _band_errors(method, 3600.0, seed=1)
    assert bands.lower[0] == 0.005 and bands.upper[-1] == 0.5 and bands.centres.size == 7
    assert np.all(bands.upper / bands.lower <= 2.0 + 1e-12)
    assert np.all(bands.counts >= 4)
    assert np.max(np.abs(bands.relative_error)) < 0.25


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.__name__)
def test_ten_hours_follow_target_in_octaves(method):
    """36000 s: sampling error ≤ 8 % in the lowest octave. TOLERANCE 15 % in every band.
    Measured max |error| for seed 2: 0.053 (shinozuka), 0.048 (fft); over seeds 0–39 it
    stays ≤ 0.11 for both methods."""
    bands = _band_errors(method, 36000.0, seed=2)
    assert np.max(np.abs(bands.relative_error)) < 0.15


def test_band_spectrum_of_a_sine():
    """A pure tone of amplitude a: its band holds a²/2 of power, the others almost none."""
    t = 0.1 * np.arange(36000)
    u = 2.0 * np.sin(2 * np.pi * 0.1 * t)
    bands = band_spectrum(t, u, 3, 0.01, 1.0)
    power = bands.psd * bands.counts * (1 / (t.size // 4 * 0.1))  # Σ PSD · bin width
    assert power.sum() == pytest.approx(2.0, rel=1e-3)
    assert np.argmax(power) == np.flatnonzero((bands.lower <= 0.1) & (bands.upper > 0.1))[0]
    with pytest.raises(SimulationError, match="no target"):
        _ = bands.relative_error
    with pytest.raises(SimulationError, match="holds no Welch bin"):
        band_spectrum(t, u, 3, 1e-4, 1.0)


# --------------------------------------------------------------------------- records
def test_generate_wind_and_csv_round_trip(tmp_path):
    record = generate_wind(V, TU, 300.0, 0.02, seed=9, spectrum="vonkarman")
    assert record.method == "shinozuka" and record.spectrum_name == "vonkarman"
    assert record.sigma == pytest.approx(SIGMA, rel=1e-12) and record.dt == pytest.approx(0.02)
    assert generate_wind(V, TU, 3600.0, 0.1).method == "fft"  # 36001 samples > 20000
    path = tmp_path / "wind.csv"
    text = record.to_csv(path)
    assert path.read_text() == text
    assert [line for line in text.splitlines() if not line.startswith("#")][0] == "t,u"
    back = WindRecord.from_csv(path)
    assert np.array_equal(back.t, record.t) and np.array_equal(back.u, record.u)
    assert (back.mean_speed, back.turbulence_intensity, back.spectrum_name, back.seed,
            back.method) == (V, TU, "vonkarman", 9, "shinozuka")
    plain = tmp_path / "plain.csv"
    plain.write_text("t,u\n0,0.5\n0.5,-0.5\n")
    other = WindRecord.from_csv(plain)
    assert other.u.tolist() == [0.5, -0.5] and other.seed is None
    assert math.isnan(other.mean_speed)
    bad = tmp_path / "bad.csv"
    bad.write_text("time,speed\n0,1\n")
    with pytest.raises(SimulationError, match="expected the header 't,u'"):
        WindRecord.from_csv(bad)


# --------------------------------------------------------------------------- bad arguments
@pytest.mark.parametrize("kwargs, message", [
    ({"turbulence_intensity": -0.05}, "turbulence intensity must lie in 0 to 1"),
    ({"dt": 0.0}, "dt must be positive"),
    ({"dt": -0.1}, "dt must be positive"),
    ({"duration": 0.0}, "duration must be positive"),
    ({"duration": -10.0}, "duration must be positive"),
    ({"duration": 0.01}, "shorter than dt"),
    ({"mean_speed": 0.0}, "mean speed must be positive"),
    ({"mean_speed": float("nan")}, "mean speed must be finite"),
    ({"spectrum": "karman-vortex"}, "unknown wind spectrum 'karman-vortex'"),
    ({"method": "wavelet"}, "method must be auto, shinozuka or fft"),
    ({"seed": -3}, "seed must be a non-negative integer"),
])
def test_bad_arguments(kwargs, message):
    args = {"mean_speed": V, "turbulence_intensity": TU, "duration": 60.0, "dt": 0.1,
            **kwargs}
    with pytest.raises(SimulationError, match=message) as error:
        generate_wind(**args)
    assert "\n" not in str(error.value)


def test_bad_synthesis_arguments():
    with pytest.raises(SimulationError, match="exceeds the Nyquist frequency 5 Hz"):
        shinozuka("davenport", V, TU, 60.0, 0.1, f_max=8.0)
    with pytest.raises(SimulationError, match="exceeds the Nyquist frequency 5 Hz"):
        fft_synthesis("davenport", V, TU, 60.0, 0.1, f_max=8.0)
    with pytest.raises(SimulationError, match="not both"):
        shinozuka("davenport", V, TU, 60.0, 0.1, seed=1, rng=np.random.default_rng(1))
    with pytest.raises(SimulationError, match="n_frequencies must be at least 1"):
        shinozuka("davenport", V, TU, 60.0, 0.1, n_frequencies=0)
    with pytest.raises(SimulationError, match="f_max .* must exceed f_min"):
        shinozuka_frequencies(1.0, 0.5)
    with pytest.raises(SimulationError, match="frequencies must be finite and not negative"):
        Davenport().density(-0.1, V, SIGMA)
    with pytest.raises(SimulationError, match="sigma must be finite and not negative"):
        Davenport().density(0.1, V, -1.0)


def test_record_grid_is_the_simulation_grid_and_refuses_what_a_record_refuses():
    """The public grid of a record: t = 0, dt, …, round(T/dt) dt and σ = Tu v (Eq. 23),
    the same samples as a generated record; bad inputs name their parameter."""
    from ersa.wind import record_grid

    v, sigma, t = record_grid(35.0, 0.05, 10.0, 0.3)
    assert (v, sigma) == (35.0, pytest.approx(1.75, rel=1e-15))
    assert t.size == 34 and t[-1] == pytest.approx(9.9, rel=1e-15)  # round(10 / 0.3) = 33
    np.testing.assert_array_equal(t, generate_wind(35.0, 0.05, 10.0, 0.3, seed=1).t)
    for args, parameter in (((0.0, 0.05, 10.0, 0.1), "mean_speed"),
                            ((35.0, 1.5, 10.0, 0.1), "turbulence_intensity"),
                            ((35.0, 0.05, 0.05, 0.1), "dt")):
        with pytest.raises(SimulationError) as error:
            record_grid(*args)
        assert error.value.parameter == parameter
