"""One checked aerodynamic model per description (issue 19): ``ersa.aero_model``.

The 28 m deck of the issue (m 17 t/m, I 1.5e6 kg m²/m, f 0.18 / 0.42 Hz, ζ 0.5 %, B 28 m)
on a 10-point Scanlan table: Theodorsen's plate with H1* × 0.9, A1* × 0.8 and A2* made
positive above V* = 8 (times 1 − V*/8), 3 % seeded noise. Its flutter speed is checked
against an independent flutter determinant written here (numpy and scipy only: the
Scanlan derivatives interpolated by PCHIP in V*, the 2×2 complex determinant of the
harmonic equations solved for U and ω); then every command must agree with p-k on the
raw derivatives to 0.5 %, and the time domain must decay below and grow above it.
"""

from __future__ import annotations

import json
import math
from functools import cache

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator
from scipy.optimize import fsolve
from sparse_tables import sparse_table

import ersa
from ersa.cli import main
from ersa.config import Air, Config, DerivativeAero, Section
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.rfa.derivatives import SCANLAN_COLUMNS, FlutterDerivatives
from ersa.rfa.theodorsen import flat_plate_transfer

MASS, INERTIA, B, F_H, F_A, ZETA, RHO = 17000.0, 1.5e6, 28.0, 0.18, 0.42, 0.005, 1.25
V_RANGE = (1.0, 150.0)


def deck_table(points: int = 10, noise: float = 0.03, seed: int = 19) -> FlutterDerivatives:
    v_star = np.linspace(2.0, 20.0, points)
    k = math.pi / v_star
    plate = FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k), "plate")
    s = plate.to_scanlan()
    vd = 2 * math.pi / s["K"]
    s["H1"], s["A1"], s["A2"] = 0.9 * s["H1"], 0.8 * s["A1"], s["A2"] * (1 - vd / 8.0)
    rng = np.random.default_rng(seed)
    noisy = {n: s[n] * (1 + noise * rng.uniform(-1, 1, vd.size)) for n in SCANLAN_COLUMNS}
    return FlutterDerivatives.from_scanlan(s["K"], "deck", **noisy)


def write_deck(tmp_path, extra: str = "", damper: bool = True) -> str:
    deck_table().to_csv(tmp_path / "deck.csv", notation="scanlan")
    text = f"""[section]
mass = {MASS}
inertia = {INERTIA}
half_width = {B / 2}
frequency_vertical = {F_H}
frequency_torsional = {F_A}
damping_ratio_vertical = {ZETA}
damping_ratio_torsional = {ZETA}
[air]
density = {RHO}
[aero]
model = "derivatives"
derivatives = "deck.csv"
{extra}
[aero.static]
drag = 0.6
lift = 0.07
lift_slope = 4.4
moment = 0.03
moment_slope = 1.2
"""
    if damper:
        text += ('[dampers.rmd]\ntype = "rmd"\nmass = 340.0\nradius = 4.0\n'
                 '[dampers.rmd.controller]\ntype = "rate"\ngain = 130.0\n')
    path = tmp_path / "deck.toml"
    path.write_text(text)
    return str(path)


def independent_flutter(table: FlutterDerivatives, guess: tuple[float, float]
                        ) -> tuple[float, float]:
    """(U [m/s], f [Hz]) where det of the harmonic 2-DOF equations in (h/B, α) vanishes:
    m(−ω² + 2iζω_hω + ω_h²)h = L_h, I(…)α = M_α with Scanlan's forces
    L_h = ½ρB³ω²[(H4* + iH1*) h/B + (H3* + iH2*) α], M_α = ½ρB⁴ω²[(A4* + iA1*) h/B +
    (A3* + iA2*) α] (K ḣ/U = iK²h/B for h ∝ e^{iωt})."""
    s = table.to_scanlan()
    vs = 2 * math.pi / s["K"]
    order = np.argsort(vs)
    curve = {n: PchipInterpolator(vs[order], s[n][order]) for n in SCANLAN_COLUMNS}
    w_h, w_a = 2 * math.pi * F_H, 2 * math.pi * F_A

    def residual(x):
        u, w = x
        d = {n: float(curve[n](2 * math.pi * u / (w * B))) for n in curve}  # V* = U/(fB)
        half = 0.5 * RHO * w**2
        a = MASS * B * (-w**2 + 2j * ZETA * w_h * w + w_h**2) \
            - half * B**3 * (d["H4"] + 1j * d["H1"])
        b = -half * B**3 * (d["H3"] + 1j * d["H2"])
        c = -half * B**4 * (d["A4"] + 1j * d["A1"])
        e = INERTIA * (-w**2 + 2j * ZETA * w_a * w + w_a**2) \
            - half * B**4 * (d["A3"] + 1j * d["A2"])
        det = (a * e - b * c) / (MASS * B * INERTIA * w_a**4)
        return [det.real, det.imag]

    u, w = fsolve(residual, [guess[0], 2 * math.pi * guess[1]], xtol=1e-12)
    assert np.max(np.abs(residual([u, w]))) < 1e-9
    return float(u), float(w / (2 * math.pi))


def deck_config(table: FlutterDerivatives, **aero) -> Config:
    section = Section(mass=MASS, inertia=INERTIA, half_width=B / 2, frequency_vertical=F_H,
                      frequency_torsional=F_A, damping_ratio_vertical=ZETA,
                      damping_ratio_torsional=ZETA)
    return Config(section, Air(RHO), DerivativeAero(table, "deck.csv", **aero))


@cache
def deck_pk():
    return pk_critical_speed(deck_config(deck_table()), v_range=V_RANGE)


def test_pk_on_the_deck_agrees_with_an_independent_flutter_determinant():
    pk = deck_pk()
    assert pk.kind == "flutter"
    u, f = independent_flutter(deck_table(), (pk.v_crit, pk.frequency_hz))
    assert u == pytest.approx(pk.v_crit, rel=0.005)
    assert f == pytest.approx(pk.frequency_hz, rel=0.01)


def test_the_deck_model_is_accepted_and_the_python_api_agrees_with_pk():
    config = deck_config(deck_table())
    record = ersa.aero_model(config)
    pk = deck_pk()
    assert record.accepted, record.tried
    assert record.checks["pk"]["v_crit"] == pytest.approx(pk.v_crit, rel=1e-9)
    assert set(record.errors_at_flutter) == set(record.max_errors) == {"hh", "ha", "ah", "aa"}
    result = critical_speed(ersa.build_model(config), V_RANGE)
    assert result.kind == "flutter"
    assert result.v_crit == pytest.approx(pk.v_crit, rel=0.005)
    assert result.frequency_hz == pytest.approx(pk.frequency_hz, rel=0.01)


def _json(capsys, argv) -> dict:
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_flutter_both_methods_agree_with_pk_on_the_deck(tmp_path, capsys):
    path = write_deck(tmp_path)
    v_pk = deck_pk().v_crit
    for method in ("pk", "statespace"):
        out = _json(capsys, ["flutter", path, "--damper", "none", "--method", method,
                             "--v-range", "1", "150", "--json"])
        assert out["v_crit"] == pytest.approx(v_pk, rel=0.005), method
    assert out["rfa_fit"]["record"]["accepted"] is True


def test_verify_and_flutter_agree_on_the_controlled_deck(tmp_path, capsys):
    """The issue's 'one RMD controller, verify 88.56 m/s and flutter 86.16': both now run
    the one checked model, whose closed loop is within 0.5 % of p-k's."""
    from ersa.verification import verify_design

    config = ersa.load_config(write_deck(tmp_path))
    check = verify_design(config, "rmd", alpha0=[0.0349], duration=20.0)
    assert check.v_crit_statespace == pytest.approx(check.v_crit_pk, rel=0.005)
    out = _json(capsys, ["flutter", str(tmp_path / "deck.toml"), "--damper", "rmd",
                         "--v-range", "1", "150", "--json"])
    assert out["v_crit"] == pytest.approx(check.v_crit_statespace, rel=1e-6)


@pytest.mark.parametrize("factor, grows", [(0.97, False), (1.03, True)])
def test_simulate_decays_below_and_grows_above_pk(tmp_path, capsys, factor, grows):
    path = write_deck(tmp_path)
    v = factor * deck_pk().v_crit
    out = _json(capsys, ["simulate", path, "--damper", "none", "--v", f"{v:.3f}",
                         "--duration", "400", "--json"])
    assert out["response"]["unstable"] is grows, out["response"]


def test_a_bad_lag_bound_is_refused_unless_the_fit_is_accepted(tmp_path, capsys):
    path = write_deck(tmp_path, "lags = 2\nlag_bounds = [5.0, 10.0]")
    capsys.readouterr()
    assert main(["simulate", path, "--damper", "none", "--v", "30", "--duration", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    line = [e for e in err if e.startswith("ersa: error:")]
    assert len(line) == 1 and "p-k" in line[0] and "tried" in line[0]
    assert "accept_fit" in line[0]
    path = write_deck(tmp_path, "lags = 2\nlag_bounds = [5.0, 10.0]\naccept_fit = true")
    assert main(["simulate", path, "--damper", "none", "--v", "30", "--duration", "5"]) == 0
    assert "accept_fit = true" in capsys.readouterr().err


@pytest.mark.parametrize("kind, noise", [("plate", 0.0), ("bluff", 0.03)])
def test_sparse_tables_give_a_model_that_agrees_with_pk(kind, noise):
    section = Section(mass=20000.0, inertia=1.5e6, half_width=15.0,
                      frequency_vertical=0.15, frequency_torsional=0.40)
    config = Config(section, Air(1.25),
                    DerivativeAero(sparse_table(kind, noise=noise, seed=1), "sparse.csv"))
    pk = pk_critical_speed(config, v_range=V_RANGE)
    assert ersa.aero_model(config).accepted
    result = critical_speed(ersa.build_model(config), V_RANGE)
    assert result.v_crit == pytest.approx(pk.v_crit, rel=0.005)


def test_an_unresolved_table_is_never_fitted_silently():
    from ersa.models.system import build_model

    with pytest.raises(ersa.ErsaError, match="no checked RFA"):
        build_model(deck_config(deck_table()))


def _span(tmp_path, aero: str) -> str:
    """The multimode span of ersa/data with its [aero] replaced."""
    import shutil

    text = ersa.example_path("multimode_span.toml").read_text()
    start, end = text.index('[aero]\nmodel = "rfa"'), text.index("[aero.static]")
    shutil.copy(ersa.example_path("multimode_span_modes.csv"), tmp_path)
    path = tmp_path / "span.toml"
    path.write_text(text[:start] + aero + "\n\n" + text[end:])
    return str(path)


def test_a_quasi_steady_span_agrees_with_pk_in_every_linear_command(tmp_path):
    """Quasi-steady aerodynamics are exact without lags: nothing is fitted, and the state
    space, placement's bare deck and p-k agree."""
    from ersa.placement import placement_study

    config = ersa.load_config(_span(tmp_path, '[aero]\nmodel = "quasi-steady"'))
    record = ersa.aero_model(config)
    assert record.kind == "quasi-steady" and record.accepted and record.rfa.n_lags == 0
    pk = pk_critical_speed(config, None, v_range=V_RANGE)
    assert critical_speed(ersa.build_model(config), V_RANGE).v_crit == \
        pytest.approx(pk.v_crit, rel=0.005)
    study = placement_study(config, "rmd", [812.0], v_range=V_RANGE)
    assert study.bare == pytest.approx(pk.v_crit, rel=0.005)


def test_a_span_on_measured_derivatives_agrees_with_pk(tmp_path):
    """The deck table on the multimode span (five modes, RMD and MEMD with controllers:
    the closed loops are checked too; 18 s). In the default suite since it found that the
    span's fits were all refused with an internal error: their lag rows are 10⁷ times the
    structural ones, and the free-coordinate reduction took every mode for free
    (tests/test_flutter_free_coordinates.py::test_the_units_of_the_states_change_no_removal)."""
    from ersa.placement import placement_study

    deck_table().to_csv(tmp_path / "deck.csv", notation="scanlan")
    config = ersa.load_config(_span(tmp_path, '[aero]\nmodel = "derivatives"\n'
                                               'derivatives = "deck.csv"'))
    assert ersa.aero_model(config).accepted
    pk = pk_critical_speed(config, None, v_range=V_RANGE)
    study = placement_study(config, "rmd", [812.0], v_range=V_RANGE)
    assert study.bare == pytest.approx(pk.v_crit, rel=0.005)


def test_flutter_pk_check_is_cached_by_description_damper_and_speeds(tmp_path, monkeypatch):
    """``ersa flutter``'s p-k check beside the state space is solved once and then read
    from the cache: the same figures as an uncached p-k, another entry for another speed
    range (where the p-k of the check finds no flutter)."""
    from ersa.flutter import derivative_check
    from ersa.flutter.aeromodel import derivative_check_cached

    monkeypatch.setenv("ERSA_CACHE_DIR", str(tmp_path / "cache"))
    config = deck_config(deck_table())
    model = ersa.build_model(config)
    result = critical_speed(model, V_RANGE)
    first = derivative_check_cached(config, None, result)
    entries = list((tmp_path / "cache" / "pkcheck").glob("*.json"))
    assert len(entries) == 1
    fresh = derivative_check(config, None, result)  # p-k solved here, no cache
    assert first == fresh and first["v_crit_pk"] == pytest.approx(deck_pk().v_crit, rel=1e-12)
    entries[0].write_text("{damaged")  # a damaged entry is solved again, never trusted
    assert derivative_check_cached(config, None, result) == fresh
    assert derivative_check_cached(config, None, result) == fresh  # from the cache
    low = critical_speed(model, (1.0, 0.5 * fresh["v_crit_pk"]))
    narrow = derivative_check_cached(config, None, low)
    assert narrow["v_crit_pk"] is None and narrow == derivative_check(config, None, low)
    assert len(list((tmp_path / "cache" / "pkcheck").glob("*.json"))) == 2


def test_the_fit_cache_tells_a_span_from_its_subset_and_its_lateral_data():
    """The key of the fit's selection (and of the p-k check) holds the span's modes and the
    table's lateral derivatives: ``--modes`` on a bridge once reused the whole bridge's
    checked fit, and two tables differing only in P1* shared one."""
    import dataclasses
    from pathlib import Path

    from ersa.flutter.aeromodel import _key

    config = ersa.load_config(Path(__file__).parents[1] / "examples" / "fe_bridge.toml")
    names = [m for m in config.structure.names if m != "VS3"]
    subset = dataclasses.replace(config, structure=config.structure.select(names))
    data = config.aero.data
    lateral = dict(data.lateral) | {"P1": 1.1 * data.lateral["P1"]}
    other = dataclasses.replace(config, aero=dataclasses.replace(
        config.aero, data=dataclasses.replace(data, lateral=lateral)))
    keys = {_key(c, V_RANGE, 0.5) for c in (config, subset, other)}
    assert len(keys) == 3
