"""H2 performance under turbulence: shaping filter, exact integral and simulation agree."""

from __future__ import annotations

import numpy as np
import pytest

import ersa
from ersa.design.h2 import (
    Turbulence,
    buffeting_rms,
    fit_shaping_filter,
    h2_variance,
    output_matrix,
    spectral_variance,
)
from ersa.flutter.statespace import state_matrices
from ersa.scenarios import Scenario, run_scenario
from ersa.wind.spectra import spectrum_by_name


@pytest.mark.parametrize("name", ["davenport", "kaimal", "vonkarman"])
def test_filter_reproduces_the_spectrum(name):
    turbulence = Turbulence(35.0, 0.05, name)
    shaping = fit_shaping_filter(turbulence)
    # |G|² = S / 2 (two-sided density of unit white noise) where the variance lies
    f = np.geomspace(0.01, 0.25, 40)
    exact = spectrum_by_name(name).density(f, 35.0, turbulence.sigma) / turbulence.band_fraction()
    # measured within 0.63-0.67 % (docs/design.md: a least-squares fit on log |G|²)
    assert np.max(np.abs(2 * np.abs(shaping.response(f)) ** 2 / exact - 1)) < 0.01
    # its Lyapunov variance is σ² plus the smooth tail beyond f_max: the integral of the
    # filter's target S_band / (1 + (f / 3 f_max)²) (docs/design.md), by the trapezoidal
    # rule in log f over 1e-7-1e5 Hz; measured within 1e-4, 2.6-4.4 % above σ²
    x = np.geomspace(1e-7, 1e5, 40001)
    rolled = spectrum_by_name(name).density(x, 35.0, turbulence.sigma) \
        / turbulence.band_fraction() / (1 + (x / (3 * turbulence.f_max)) ** 2)
    target = np.trapezoid(rolled * x, np.log(x))
    assert shaping.variance() == pytest.approx(target, rel=1e-3)
    assert shaping.variance() > 1.02 * turbulence.sigma**2
    assert np.allclose(shaping.C @ shaping.B, 0.0)  # relative degree 2: ẇ has a variance


@pytest.mark.parametrize("damper", [None, "rmd", "memd", "era"])
@pytest.mark.parametrize("name", ["davenport", "vonkarman"])
def test_filter_against_exact_integral(example, damper, name):
    model = ersa.build_model(example, damper)
    turbulence = Turbulence(35.0, 0.05, name)
    A, B_w, _ = state_matrices(model, 35.0)
    C = output_matrix(model, ["alpha", "alpha_dot", "h"])
    h2 = h2_variance(A, B_w, C, fit_shaping_filter(turbulence))
    exact = spectral_variance(A, B_w, C, turbulence)
    # measured at most 0.29 % (docs/design.md: 0.3 %), the filter's fit error
    assert np.all(np.abs(h2 / exact - 1) < 0.005), (h2, exact)


@pytest.mark.parametrize("damper, tol", [(None, 0.03), ("rmd", 0.01), ("era", 0.01)])
def test_h2_against_long_scenario(example, damper, tol):
    """σ_α of a one-hour run at Tu = 1 % (linear response) against the H2 value, the
    inputs' RMS and (ERA, RMD) the J9 proxy too. Measured (docs/design.md): σ_α within
    0.1 % (ERA), 0.4 % (RMD), 1.9 % (bare deck, lightly damped, so its one-hour record
    holds fewer independent cycles); inputs within 0.4 %; J9 proxy within 0.7-1.2 %. The
    tolerances leave room for the record's sampling error, not for a wrong filter."""
    scenario = Scenario(35.0, 0.01, 3600.0, 0.02, seed=1, method="fft")
    result = run_scenario(example, damper or "rmd", scenario)
    run = result.uncontrolled if damper is None else result.controlled
    model = ersa.build_model(example, damper)
    rms = buffeting_rms(model, Turbulence(35.0, 0.01), duration=3600.0)
    assert rms.sigma_alpha == pytest.approx(np.std(run["alpha"]), rel=tol)
    for name, sigma in rms.sigma_inputs.items():
        assert sigma == pytest.approx(np.std(run[name]), rel=0.01)
    if damper is not None:
        assert rms.j9_proxy == pytest.approx(result.criteria["J9"], rel=0.02)


def test_turbulence_scales_the_rms(example):
    """A linear response: σ_α ∝ Tu, so J3 does not depend on Tu."""
    model = ersa.build_model(example, "rmd")
    low, high = (buffeting_rms(model, Turbulence(35.0, tu), samples=2000).sigma_alpha
                 for tu in (0.01, 0.2))
    assert high / low == pytest.approx(20.0, rel=1e-6)
