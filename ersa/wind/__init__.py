"""Turbulent fluctuations u(t) (along-wind) and w(t) (vertical): target spectra and
synthetic records, at one point or at stations along the span.

Spectra (:mod:`ersa.wind.spectra`) give one-sided S(f) [(m/s)²/Hz] normalised to the
variance σ² = (Tu v)² of Eq. (23); synthesis (:mod:`ersa.wind.synthesis`) draws records by
the sum of cosines of Eq. (22) or by FFT, with the requested Tu exactly, into a
:class:`WindRecord` (:mod:`ersa.wind.records`, CSV in and out); :func:`band_spectrum`
(:mod:`ersa.wind.check`) compares a record's spectrum with its target. Spanwise fields
with Davenport coherence: :func:`generate_field` (:mod:`ersa.wind.field`); aerodynamic
admittance as a time-domain filter: :mod:`ersa.wind.admittance` (docs/turbulence.md).

>>> from ersa.wind import generate_wind
>>> record = generate_wind(35.0, 0.05, 600.0, 0.1, seed=3)
>>> round(record.sigma, 9), record.spectrum_name
(1.75, 'davenport')
"""

from ersa.wind.admittance import RationalAdmittance, admittance_by_name, fit_admittance
from ersa.wind.check import BandSpectrum, band_spectrum
from ersa.wind.field import FieldSettings, WindField, coherence, generate_field
from ersa.wind.records import WindRecord
from ersa.wind.spectra import (
    SPECTRA,
    VERTICAL_SPECTRA,
    VON_KARMAN_CONSTANT,
    Davenport,
    Kaimal,
    PanofskyMcCormick,
    Spectrum,
    VonKarman,
    VonKarmanVertical,
    spectrum_by_name,
)
from ersa.wind.synthesis import (
    AUTO_SHINOZUKA_SAMPLES,
    F_MAX_CAP,
    F_MIN_DEFAULT,
    SCENARIO_CUTOFF,
    SHINOZUKA_FREQUENCIES,
    default_band,
    fft_synthesis,
    generate_wind,
    record_grid,
    shinozuka,
    shinozuka_frequencies,
)

__all__ = [
    "AUTO_SHINOZUKA_SAMPLES", "BandSpectrum", "Davenport", "F_MAX_CAP", "F_MIN_DEFAULT",
    "FieldSettings", "Kaimal", "PanofskyMcCormick", "RationalAdmittance", "SCENARIO_CUTOFF",
    "SHINOZUKA_FREQUENCIES", "SPECTRA", "Spectrum", "VERTICAL_SPECTRA", "VON_KARMAN_CONSTANT",
    "VonKarman", "VonKarmanVertical", "WindField", "WindRecord", "admittance_by_name",
    "band_spectrum", "coherence", "default_band", "fft_synthesis", "fit_admittance",
    "generate_field", "generate_wind", "record_grid", "shinozuka", "shinozuka_frequencies",
    "spectrum_by_name",
]
