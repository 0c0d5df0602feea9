"""The ``quasi-steady`` extrapolation of flutter derivatives beyond the table, on both sides.

Theodorsen's plate is written here from C(k) = F + iG (scipy.special's Hankel functions)
in Scanlan's notation (Simiu & Scanlan, *Wind Effects on Structures*), independently of
ersa.rfa.theodorsen. Its limits are known in closed form: C(k) → 1 as k → 0 and
C(k) → 1/2 as k → ∞, so K H1* → −2π F and K A1* → π F / 2 are bounded at both ends while
H1*, A1* themselves vanish as V* → 0. Below the table the quasi-steady form anchored at
the table's first row must make the damping derivatives fall as V* and the stiffness ones
as V*², so that the aerodynamic damping of p-k at 1 m/s is the structural one plus the
quasi-steady aerodynamic damping, which vanishes with the wind.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import hankel2

from ersa.config import Air, Config, DerivativeAero, Section
from ersa.flutter import pk_critical_speed
from ersa.rfa import FlutterDerivatives

NAMES = ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4")
DAMPING = ("H1", "H2", "A1", "A2")      # ∝ V* in quasi-steady theory
STIFFNESS = ("H3", "H4", "A3", "A4")    # ∝ V*²


def plate_scanlan(K: np.ndarray) -> dict[str, np.ndarray]:
    """Theodorsen's plate (pitch axis at mid-chord) in Scanlan's notation at K = Bω/U."""
    k = np.asarray(K, dtype=float) / 2.0
    h1, h0 = hankel2(1, k), hankel2(0, k)
    C = h1 / (h1 + 1j * h0)
    F, G = C.real, C.imag
    return {"H1": -2 * math.pi * F / K,
            "H2": -math.pi / (2 * K) * (1 + F + 4 * G / K),
            "H3": -2 * math.pi / K**2 * (F - K * G / 4),
            "H4": math.pi / 2 * (1 + 4 * G / K),
            "A1": math.pi * F / (2 * K),
            "A2": -math.pi / (8 * K) * (1 - F - 4 * G / K),
            "A3": math.pi / (2 * K**2) * (K**2 / 32 + F - K * G / 4),
            "A4": -math.pi * G / (2 * K)}


V_TABLE = np.linspace(2.0, 20.0, 10)   # the table's V* = U/(fB) = 2π/K


def plate_table(policy: str = "quasi-steady") -> FlutterDerivatives:
    K = 2 * math.pi / V_TABLE
    return FlutterDerivatives.from_scanlan(K, "plate", policy, **plate_scanlan(K))


def scanlan_at(table: FlutterDerivatives, v_star: np.ndarray) -> dict[str, np.ndarray]:
    """Scanlan's derivatives of ``table`` (interpolated or extrapolated) in the order of
    ``v_star``."""
    k = math.pi / np.asarray(v_star, dtype=float)
    out = FlutterDerivatives.from_transfer_matrix(k, table.interpolate(k)).to_scanlan()
    back = np.argsort(np.argsort(k))       # the table sorts by k: undo it
    return {name: values[back] for name, values in out.items()}


def test_the_plate_written_here_is_ersas_plate():
    """The two closed forms agree (the test's Scanlan forms against ersa's Q(k))."""
    from ersa.rfa.theodorsen import flat_plate_derivatives

    ersa_plate = flat_plate_derivatives(math.pi / V_TABLE).to_scanlan()
    mine = plate_scanlan(ersa_plate["K"])
    for name in NAMES:
        assert np.allclose(ersa_plate[name], mine[name], rtol=1e-12, atol=1e-14), name


@pytest.mark.parametrize("side", ["below", "above"])
def test_quasi_steady_forms_beyond_the_table(side):
    """Damping derivatives ∝ V*, stiffness ones ∝ V*², through the nearest end row."""
    table = plate_table()
    end = V_TABLE[0] if side == "below" else V_TABLE[-1]
    v = end * (np.array([0.05, 0.25, 0.5, 0.9]) if side == "below" else
               np.array([1.2, 3.0, 10.0, 100.0]))
    got = scanlan_at(table, v)
    anchor = plate_scanlan(np.array([2 * math.pi / end]))
    for name in DAMPING:
        assert np.allclose(got[name], anchor[name][0] * v / end, rtol=1e-9), name
    for name in STIFFNESS:
        assert np.allclose(got[name], anchor[name][0] * (v / end) ** 2, rtol=1e-9), name


def test_below_the_table_the_damping_derivatives_vanish_as_the_plates():
    """At V* → 0 the plate's K H1*, K A2* … stay bounded (C → 1/2): the extrapolated
    H1*, A1* follow the plate's own decay to zero within the change of F(k) from the
    first row (F(π/2) = 0.54 against F(∞) = 1/2: under 10 %)."""
    v = np.array([0.1, 0.5, 1.0])
    got, exact = scanlan_at(plate_table(), v), plate_scanlan(2 * math.pi / v)
    for name in ("H1", "A1"):
        assert np.all(np.abs(got[name]) < np.abs(plate_table().to_scanlan()[name][-1]))
        assert np.allclose(got[name], exact[name], rtol=0.10), name
    hold = scanlan_at(plate_table("hold"), v)
    assert np.allclose(hold["H1"], plate_table().to_scanlan()["H1"][-1])  # the old policy


def test_above_the_table_the_static_limit_approaches_the_plates():
    """K → 0: K² H3* → −2π F and K² A3* → π F / 2 with C → 1. Anchored at V* = 20
    (F = 0.77 there, 0.93 at V* = 200) the extrapolated static stiffness lies between the
    row's value and the plate's quasi-steady limit C = 1, nearer the row."""
    got = scanlan_at(plate_table(), np.array([1e4]))
    K = 2 * math.pi / 1e4
    row = plate_scanlan(np.array([2 * math.pi / 20.0]))
    for name, limit in (("H3", -2 * math.pi), ("A3", math.pi / 2)):
        value = K**2 * got[name][0]
        at_row = (2 * math.pi / 20.0) ** 2 * row[name][0]
        assert value == pytest.approx(at_row, rel=1e-9)
        assert abs(value) < abs(limit) and abs(limit - value) / abs(limit) < 0.25


# a 28 m deck (issue 19), structural damping 0.5 % in both modes
SECTION = Section(mass=17000.0, inertia=1.5e6, half_width=14.0, frequency_vertical=0.18,
                  frequency_torsional=0.42, damping_ratio_vertical=0.005,
                  damping_ratio_torsional=0.005)
RHO = 1.25


def pk_damping(policy: str, v: float) -> np.ndarray:
    """(ζ_heave, ζ_torsion) of p-k at wind speed v on the plate table."""
    table = plate_table(policy)
    result = pk_critical_speed(Config(SECTION, Air(RHO), DerivativeAero(table, "plate.csv")),
                               derivatives=table, v_range=(v, v + 1.0), v_step=0.5)
    assert result.labels == ("heave 1", "torsion 1")
    p = result.eigenvalues[0]
    return -p.real / np.abs(p)


@pytest.mark.parametrize("v", [0.5, 1.0])
def test_pk_damping_at_low_wind_is_the_structural_one(v):
    """ζ(v) = ζ_s + the quasi-steady aerodynamic damping of the first row, which is
    −ρ v B K H1* / (4 m ω_h) in heave and −ρ v B³ K A2* / (4 I ω_α) in torsion (from
    L = ½ρU²B K H1* ḣ/U, M = ½ρU²B² K A2* B α̇/U): under 0.15 percentage points at
    1 m/s and proportional to v, so it vanishes with the wind; ``hold`` gave ~1.8 %."""
    B = 2 * SECTION.half_width
    first = plate_table().to_scanlan()
    K0 = first["K"][-1]                     # the first row: the lowest V*
    wh, wa = (2 * math.pi * f for f in (SECTION.frequency_vertical,
                                        SECTION.frequency_torsional))
    expected = np.array([
        0.005 - RHO * v * B * K0 * first["H1"][-1] / (4 * SECTION.mass * wh),
        0.005 - RHO * v * B**3 * K0 * first["A2"][-1] / (4 * SECTION.inertia * wa)])
    zeta = pk_damping("quasi-steady", v)
    assert zeta == pytest.approx(expected, rel=0.02)
    assert np.all(np.abs(zeta - 0.005) < 0.0015 * v)
    assert np.all(pk_damping("hold", v) - 0.005 > 3 * (zeta - 0.005))
