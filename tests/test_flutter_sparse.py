"""Flutter from sparse, noisy derivative tables, static divergence, and p-k robustness.

The sparse tables (tests/sparse_tables.py) have 7 rows evenly spaced in V* = U/(fB) from 5
to 35, from Theodorsen's plate and from a bluff-deck-like set whose A2* changes sign; each
clean and with 3 % noise. p-k on the table, the state space on its 2-lag RFA fitted for
flutter (``ersa.aero_model``: the table's interpolant, weighted around p-k's flutter
frequency, the aerodynamic mass bounded by the section's), and the dense answer (p-k on the
closed form) must agree within 1 % (2 % with noise). A third set, whose A2* has its
minimum between two samples, characterises what sampling misses.
"""

from __future__ import annotations

import dataclasses
import json
import math
from functools import cache

import numpy as np
import pytest
from sparse_tables import BLUFF_V0, a2_star, exact_transfer, sparse_table

import ersa
from ersa.cli import main
from ersa.config import Air, Config, DerivativeAero, Section, TheodorsenAero
from ersa.flutter import (
    critical_speed,
    derivative_check,
    pk_critical_speed,
)
from ersa.flutter.modes import first_crossing
from ersa.rfa import FitConstraints, FlutterDerivatives, fit_rfa, flat_plate_derivatives
from ersa.rfa.theodorsen import flat_plate_transfer

V_RANGE = (1.0, 150.0)
SECTIONS = {
    # the paper's example deck (Great Belt East, erection stage), B = 31 m
    "great-belt": Section(mass=17800.0, inertia=2.10e6, half_width=15.5,
                          frequency_vertical=0.100, frequency_torsional=0.18985),
    # a 30 m box girder with a wider frequency ratio
    "deck-30m": Section(mass=20000.0, inertia=1.5e6, half_width=15.0,
                        frequency_vertical=0.15, frequency_torsional=0.40),
}
CASES = [(s, k, n) for s in SECTIONS for k in ("plate", "bluff") for n in (0.0, 0.03)]


def config(section: str, aero=None) -> Config:
    return Config(SECTIONS[section], Air(1.25), aero or TheodorsenAero())


@cache
def dense(section: str, kind: str):
    return pk_critical_speed(config(section), transfer=exact_transfer(kind), v_range=V_RANGE)


@cache
def table(kind: str, noise: float):
    return sparse_table(kind, noise=noise, seed=1)


@pytest.mark.parametrize("section, kind, noise", CASES)
def test_pk_on_a_sparse_table_agrees_with_the_dense_answer(section, kind, noise):
    exact = dense(section, kind)
    result = pk_critical_speed(config(section), derivatives=table(kind, noise),
                               v_range=V_RANGE)
    assert exact.kind == result.kind == "flutter"
    assert result.critical_mode == exact.critical_mode == "torsion 1"
    # measured: within 0.13 % on the exact tables (docs/derivatives.md: 0.4 %), 0.41 % with
    # 3 % noise (seed 1); the noise's realisation gets twice that
    assert result.v_crit == pytest.approx(exact.v_crit, rel=0.01 if noise else 0.005)


@pytest.mark.parametrize("section, kind, noise", CASES)
def test_statespace_on_the_rfa_of_a_sparse_table_agrees(section, kind, noise):
    """The checked RFA of ersa.aero_model (weighted around p-k's k_f)."""
    described = config(section, DerivativeAero(table(kind, noise), "sparse.csv"))
    assert ersa.aero_model(described).accepted
    result = critical_speed(ersa.build_model(described), v_range=V_RANGE)
    exact = dense(section, kind)
    assert result.kind == "flutter" and result.labels == exact.labels
    # measured: plate within 0.03 % (0.41 % noisy), bluff 0.61-0.79 % (0.59-0.89 % noisy);
    # docs/derivatives.md: within 0.9 %
    assert result.v_crit == pytest.approx(exact.v_crit, rel=0.0125 if noise else 0.01)


def test_no_traceback_over_the_sparse_set(tmp_path, capsys):
    """Every table through the command line, both methods: exit 0, valid JSON, and the
    comparison of the RFA with p-k on the raw derivatives."""
    for kind in ("plate", "bluff"):
        for noise in (0.0, 0.03):
            csv = tmp_path / f"{kind}-{noise}.csv"
            table(kind, noise).to_csv(csv, notation="scanlan")
            toml = tmp_path / f"{kind}-{noise}.toml"
            s = SECTIONS["great-belt"]
            toml.write_text(
                "[section]\n" + "".join(f"{f.name} = {getattr(s, f.name)!r}\n"
                                        for f in dataclasses.fields(s)) +
                f'[aero]\nmodel = "derivatives"\nderivatives = "{csv.name}"\n')
            for method in ("statespace", "pk"):
                assert main(["flutter", str(toml), "--method", method, "--v-range", "1",
                             "150", "--json"]) == 0
                out = json.loads(capsys.readouterr().out)
                # the API's tolerances above, against p-k on the closed-form derivatives
                assert out["kind"] == "flutter"
                assert out["v_crit"] == pytest.approx(dense("great-belt", kind).v_crit,
                                                      rel=0.0125)
                assert [m["label"] for m in out["modes"]] == ["heave 1", "torsion 1"]
                if method == "statespace":
                    check = out["pk_on_derivatives"]
                    assert check["relative_difference"] == pytest.approx(
                        abs(out["v_crit"] - check["v_crit_pk"]) / check["v_crit_pk"])
                    assert (check["warning"] is not None) == (
                        check["relative_difference"] > 0.01)


def test_the_bluff_set_is_bluff():
    """A2* of the bluff set changes sign at V0 and rises monotonically over the data, as
    measured on bluff decks; the plate's stays negative; the tables hold the closed form."""
    plate, bluff = (sparse_table(kind, points=31).to_scanlan()["A2"] for kind in
                    ("plate", "bluff"))
    V = sparse_table("plate", points=31).reduced_velocity  # in the order of K ascending
    assert np.all(plate < 0)
    assert np.all(bluff[V < BLUFF_V0] < 0) and np.all(bluff[V > BLUFF_V0] > 0)
    assert np.all(np.diff(bluff[::-1]) > 0)  # increasing with V* (K descending)
    np.testing.assert_allclose(bluff, a2_star("bluff", V), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("section", SECTIONS)
def test_a_sparse_table_misses_an_extremum_between_its_points(section):
    """The hump set's A2* has its minimum, −0.1466 at V* ≈ 6.5, between the samples at
    V* = 5 (−0.1334) and 10 (0), where both decks flutter (V* ≈ 5.5–6.5). An interpolant
    that never leaves its neighbours' range (as the issue requires) reads at most −0.1334
    there, so p-k on 7 points (ΔV* = 5) and 13 points (2.5) is 1.3–2.1 % low, more than
    the 1 % of better-sampled sets; with 25 points (ΔV* = 1.25, a sample at 6.25) the
    minimum is caught and p-k is within 0.2 %. Sample measured derivatives densely where
    A2* turns (docs/derivatives.md)."""
    exact = dense(section, "hump")
    coarse = sparse_table("hump")
    V = np.linspace(5.0, 10.0, 201)
    a2 = np.imag(coarse.coefficients_at(math.pi / V)[:, 1, 1]) * math.pi / 8
    assert a2.min() >= coarse.to_scanlan()["A2"].min() - 1e-12 > -0.14
    for points in (7, 13):
        result = pk_critical_speed(config(section), derivatives=sparse_table("hump", points),
                                   v_range=V_RANGE)
        assert 0.01 < 1 - result.v_crit / exact.v_crit < 0.025
    fine = pk_critical_speed(config(section), derivatives=sparse_table("hump", 25),
                             v_range=V_RANGE)
    assert fine.v_crit == pytest.approx(exact.v_crit, rel=0.005)


# --------------------------------------------------------------------------- divergence
def divergence_config(pitch_axis: float) -> Config:
    """The example deck with a stiff heave (f_h = 0.5 Hz): no coupled flutter first."""
    section = dataclasses.replace(SECTIONS["great-belt"], frequency_vertical=0.5,
                                  frequency_torsional=0.19)
    return Config(section, Air(1.25), TheodorsenAero(pitch_axis=pitch_axis))


def test_static_divergence_against_the_closed_form():
    """Flat plate with its pitch axis a half-chords aft of mid-chord: at k → 0, C = 1 and
    S Q(0) S = [[0, −2/b], [0, 1 + 2a]] is upper triangular, so
    det(K_s − πρU²b² S Q(0) S) = k_h (k_α − πρU²b²(1 + 2a)) vanishes at
    U_D = sqrt(k_α / (πρb²(1 + 2a))) (lift 2πρU²bα at the quarter chord, b(½ + a) ahead
    of the axis)."""
    a = 0.2
    cfg = divergence_config(a)
    s, rho = cfg.section, cfg.air.density
    k_alpha = s.inertia * (2 * math.pi * s.frequency_torsional) ** 2
    U_D = math.sqrt(k_alpha / (math.pi * rho * s.half_width**2 * (1 + 2 * a)))
    pk = pk_critical_speed(cfg, v_range=(1.0, 80.0), tol=1e-4)
    assert pk.kind == "divergence" and pk.v_flutter is None
    assert pk.v_divergence == pk.v_crit == pytest.approx(U_D, rel=1e-4)
    assert pk.frequency_hz == 0.0 and "static divergence at v_D" in pk.message
    assert "f = 0.0000 Hz" not in pk.message and pk.critical_mode == "torsion 1"
    # the state space on an RFA whose A0 is the plate's Q(0) (Roger's form with fixed lags:
    # at rest the lag states vanish, so only A0 sets the static speed): the same speed
    Q0 = np.array([[0.0, -2.0], [0.0, 1 + 2 * a]])
    rfa = fit_rfa(flat_plate_derivatives(pitch_axis=a), [0.2, 0.6], "roger",
                  constraints=FitConstraints(steady_state=Q0)).rfa
    ss = critical_speed(ersa.build_model(dataclasses.replace(cfg, aero=rfa)),
                        v_range=(1.0, 80.0), tol=1e-4)
    assert ss.kind == "divergence" and ss.v_crit == pytest.approx(U_D, rel=1e-4)
    assert ss.critical_mode == "torsion 1"
    summary = pk.summary()
    assert summary["kind"] == "divergence" and summary["v_divergence"] == pk.v_crit


def test_flutter_and_divergence_are_reported_apart(example):
    """The example flutters first and diverges later, by the RFA's A0 in both methods."""
    ss = critical_speed(ersa.build_model(example, None))
    pk = pk_critical_speed(example)
    for result in (ss, pk):
        assert result.kind == "flutter" and result.v_flutter == result.v_crit
        assert result.v_divergence > result.v_crit
    assert pk.v_divergence == pytest.approx(ss.v_divergence, abs=0.02)
    assert pk.details["aero"] == "rfa" and "checks the eigenvalue analysis" in \
        pk.details["note"]


# --------------------------------------------------------------------------- robustness
def test_a_noisy_sign_change_is_uncertain_not_raised():
    """The reported bug: growth −0.0054 at one end of the bracket, but the re-solve inside
    it gives +0.0039 everywhere; the search keeps the sweep's ends and flags the jump."""
    speeds = np.array([42.0, 42.5, 43.0])
    values = np.array([-0.0054, -0.0054, 0.002])
    crossing = first_crossing(values, speeds, lambda v, i: 0.0039, tol=0.01)
    assert crossing is not None and 42.5 <= crossing.v <= 43.0
    assert crossing.uncertain and "jump" in crossing.message


def test_pk_never_raises_on_a_jumping_transfer(example):
    """A Q(k) with a step in it (as noisy tables give): a result, flagged if uncertain."""
    def stepped(k):
        k = np.asarray(k, dtype=float)
        q = exact_transfer("plate")(k)
        return q * np.where(k < 0.35, 1.03, 1.0)[..., None, None]

    result = pk_critical_speed(config("great-belt"), transfer=stepped, v_range=V_RANGE)
    assert result.v_crit is not None and result.kind == "flutter"
    assert result.uncertain == any("uncertain" in w for w in result.warnings)


def test_theodorsen_is_exact_in_pk():
    """In-wind torsional damping of the example deck on the plate at 15 m/s, against an
    independent p-k iteration written here with numpy on Q(k) in closed form."""
    cfg = config("great-belt")
    result = pk_critical_speed(cfg, v_range=(1.0, 60.0))
    v = 15.0
    i = int(np.flatnonzero(result.speeds == v)[0])
    zeta = result.damping_ratios[i, list(result.labels).index("torsion 1")]
    s, rho, b = cfg.section, cfg.air.density, cfg.section.half_width
    M = np.diag([s.mass, s.inertia])
    K = np.diag([s.mass * (2 * math.pi * s.frequency_vertical) ** 2,
                 s.inertia * (2 * math.pi * s.frequency_torsional) ** 2])
    S = np.diag([1 / b, 1.0])
    p = 2j * math.pi * s.frequency_torsional
    for _ in range(200):
        k = p.imag * b / v
        F = math.pi * rho * v**2 * b**2 * S @ flat_plate_transfer(k) @ S
        A = np.block([[np.zeros((2, 2)), np.eye(2)],
                      [np.linalg.solve(M, F - K), np.zeros((2, 2))]])
        values = np.linalg.eigvals(A)
        p = values[np.argmin(np.abs(values - p))]
    assert zeta == pytest.approx(-p.real / abs(p), rel=1e-6)


def test_pk_warns_once_outside_the_data_range():
    result = pk_critical_speed(config("great-belt"), derivatives=table("plate", 0.0),
                               v_range=V_RANGE)
    notes = [w for w in result.warnings if "outside the data" in w]
    assert len(notes) == 1 and "V* = U/(fB) = 5–35" in notes[0]
    assert "the flutter frequency" in notes[0] and "lies inside the data" in notes[0]


def test_the_rfa_and_pk_on_raw_derivatives_are_compared():
    data = table("plate", 0.0)
    cfg = config("great-belt", DerivativeAero(data, "sparse.csv"))
    ss = critical_speed(ersa.build_model(cfg), v_range=V_RANGE)
    check = derivative_check(cfg, None, ss)
    assert check["v_crit_pk"] == pytest.approx(ss.v_crit, rel=0.01)
    assert check["warning"] is None
    off = derivative_check(cfg, None, dataclasses.replace(ss, v_crit=1.05 * ss.v_crit))
    assert off["relative_difference"] == pytest.approx(0.05, abs=0.012)
    assert "differs from p-k on the raw derivatives" in off["warning"]
    assert derivative_check(config("great-belt"), None, ss) is None  # not measured data


def test_an_indefinite_aeroelastic_mass_is_named(example):
    """An RFA whose A2_hh (24.7, as a bad fit gave) cancels the heave mass: the message
    says so instead of advising another speed range."""
    A2 = np.array(example.aero.A2)
    A2[0, 0] = 24.7
    bad = dataclasses.replace(example, aero=dataclasses.replace(example.aero, A2=A2))
    result = critical_speed(ersa.build_model(bad, None))
    assert result.v_crit is None and result.unstable_at_lowest_speed
    assert "mass matrix" in result.message and "not positive definite" in result.message
    low = critical_speed(ersa.build_model(example, None), v_range=(45.0, 60.0))
    assert "grows at +" in low.message and "lower the start of the speed range" in low.message


def test_modes_have_the_same_labels_and_order_in_both_methods(example):
    for damper in ("none", "rmd", "era"):
        ss = critical_speed(ersa.build_model(example, damper))
        pk = pk_critical_speed(example, damper)
        assert ss.labels == pk.labels and len(set(ss.labels)) == len(ss.labels)
        assert ss.critical_mode == pk.critical_mode
        np.testing.assert_allclose(ss.frequencies_hz[0], pk.frequencies_hz[0], rtol=0.01)
    assert critical_speed(ersa.build_model(example, None)).labels == ("heave 1", "torsion 1")


def test_pk_reports_modes_that_do_not_converge(example):
    """One iteration allowed: every mode is reported as not converged, nothing raised."""
    result = pk_critical_speed(example, max_iterations=1, v_range=(1.0, 60.0))
    stuck = [w for w in result.warnings if "did not converge" in w]
    assert {w.split(" for ")[1].split(" at ")[0] for w in stuck} <= set(result.labels)
    assert stuck and all("speed(s) from" in w for w in stuck)


def test_growth_read_from_the_extrapolation_is_named():
    """A table with A2* > 0 down to its lowest V* (negative torsional damping): at 1 m/s
    p-k reads it at V* ≈ 0.2, so the message blames the extrapolation, not the data."""
    scanlan = table("plate", 0.0).to_scanlan()
    scanlan["A2"] = 5 * np.abs(scanlan["A2"])
    data = FlutterDerivatives.from_scanlan(**scanlan)
    result = pk_critical_speed(config("great-belt"), derivatives=data, v_range=V_RANGE)
    assert result.unstable_at_lowest_speed and result.v_crit is None
    assert "from the 'quasi-steady' extrapolation, not from the data" in result.message
    assert "start the speed range there" in result.message
