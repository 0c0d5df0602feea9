"""Derivative tables as benchmarks publish them (docs/derivatives.md): columns on their own
grids, the PoliMi reading of the IABSE TG3.1 benchmark's data, and extrapolation policies
per derivative and per notation, the lateral derivatives included."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ersa
from ersa.io import toml_dumps
from ersa.rfa import read_derivatives
from ersa.rfa.derivatives import FlutterDerivatives
from ersa.rfa.notation import polimi_to_scanlan, scanlan_to_polimi
from ersa.rfa.quasisteady import LATERAL_MAP, QuasiSteadyCoefficients
from ersa.rfa.theodorsen import flat_plate_derivatives

# monotone quadratics in V*: the interpolant (parabolic slopes) reproduces them exactly
LIFT = {"H1": (-0.5, -0.1), "H3": (-0.2, -0.05), "A1": (0.1, 0.02), "A2": (-0.05, -0.01),
        "A3": (0.05, 0.01), "H2": (-0.3, -0.02), "H4": (0.2, 0.01), "A4": (-0.1, -0.01)}
DRAG = {"P1": (-0.3, -0.04), "P3": (0.1, 0.02), "P5": (0.2, 0.03)}
GRID_LIFT = np.array([1.0, 2.0, 3.5, 5.0, 7.0, 9.0, 12.0])
GRID_DRAG = np.array([1.5, 2.5, 4.0, 6.0, 8.0])


def _quadratic(name: str, v):
    a, b = {**LIFT, **DRAG}[name]
    return a * np.asarray(v) + b * np.asarray(v) ** 2


def _row(cells) -> str:
    return ",".join("" if c is None else f"{c:.17g}" for c in cells)


def _one_file(path):
    """Both grids in one file, empty cells where a column was not measured."""
    names = [*LIFT, *DRAG]
    lines = ["V*," + ",".join(names)]
    for v in sorted(set(GRID_LIFT) | set(GRID_DRAG)):
        lines.append(_row([v] + [float(_quadratic(n, v)) if v in
                                 (GRID_LIFT if n in LIFT else GRID_DRAG) else None
                                 for n in names]))
    path.write_text("\n".join(lines) + "\n")
    return path


def _two_files(tmp_path):
    paths = []
    for label, group, grid in (("lift", LIFT, GRID_LIFT), ("drag", DRAG, GRID_DRAG)):
        lines = ["V*," + ",".join(group)]
        lines += [_row([v] + [float(_quadratic(n, v)) for n in group]) for v in grid]
        path = tmp_path / f"{label}.csv"
        path.write_text("\n".join(lines) + "\n")
        paths.append(path)
    return paths


def _scanlan_at(data: FlutterDerivatives, v: np.ndarray) -> dict[str, np.ndarray]:
    """Scanlan's derivatives of ``data`` at V* = v, in-plane and lateral."""
    k = math.pi / v
    c = data.coefficients_at(k).reshape(-1, 2, 2)
    from ersa.rfa.notation import complex_to_scanlan

    out = complex_to_scanlan(c)
    out.update({n: q / k**2 for n, q in data.lateral_at(k).items()})
    return out


@pytest.mark.parametrize("form", ["empty cells", "two files"])
def test_each_column_is_interpolated_on_its_own_grid(tmp_path, form):
    paths = _one_file(tmp_path / "table.csv") if form == "empty cells" else _two_files(tmp_path)
    data = read_derivatives(paths, extrapolation="hold")
    v = np.linspace(1.6, 7.9, 37)  # inside both grids
    values = _scanlan_at(data, v)
    for name in (*LIFT, *DRAG):
        assert values[name] == pytest.approx(_quadratic(name, v), rel=1e-12, abs=1e-13), name
    # beyond the drag grid but inside the lift grid, "hold" keeps P* at the drag grid's end
    v_out = np.array([1.0, 1.2, 9.0, 12.0])
    values = _scanlan_at(data, v_out)
    for name in DRAG:
        ends = _quadratic(name, np.where(v_out < 1.5, 1.5, 8.0))
        assert values[name] == pytest.approx(ends, rel=1e-12), name
    for name in LIFT:
        assert values[name] == pytest.approx(_quadratic(name, v_out), rel=1e-12), name


def test_both_forms_are_the_same_table(tmp_path):
    one = read_derivatives(_one_file(tmp_path / "table.csv"))
    two = read_derivatives(_two_files(tmp_path))
    k = np.linspace(0.05, 4.0, 50)
    assert np.allclose(one.interpolate(k), two.interpolate(k), rtol=1e-14, atol=0)
    assert all(np.allclose(one.lateral_at(k)[n], two.lateral_at(k)[n], rtol=1e-14, atol=0)
               for n in DRAG)


def test_plate_quasi_static_limits_in_the_polimi_reading():
    """The plate's PoliMi derivatives tend to its quasi-static slopes as V* → ∞ (h1*, h3*
    → dC_L/dα = 2π, a1*, a3* → dC_M/dα = π/2) and h4* to 1 as V* → 0: Theodorsen's
    H4* = (π/2)(1 + 4G/K) → π/2, the added mass, read as H4* = (π/2) h4*."""
    plate = flat_plate_derivatives(np.pi / np.geomspace(2000.0, 0.2, 60))
    polimi = plate.to_polimi()
    order = np.argsort(polimi["K"])
    low_K, high_K = order[0], order[-1]
    assert polimi["h1"][low_K] == pytest.approx(2 * math.pi, rel=1e-2)
    assert polimi["h3"][low_K] == pytest.approx(2 * math.pi, rel=1e-2)
    assert polimi["a1"][low_K] == pytest.approx(math.pi / 2, rel=1e-2)
    assert polimi["a3"][low_K] == pytest.approx(math.pi / 2, rel=1e-2)
    assert polimi["K"][high_K] > 30  # V* = 0.2
    assert polimi["h4"][high_K] == pytest.approx(1.0, abs=5e-3)


def test_lateral_quasi_static_limits_in_the_polimi_reading():
    """Quasi-steady forces read in the PoliMi notation: every derivative is a static
    coefficient combination, independent of V* (docs/derivatives.md, "Politecnico di Milano")."""
    qs = QuasiSteadyCoefficients(lift=0.1, lift_slope=4.4, moment=0.03, moment_slope=1.2,
                                 drag=0.6, drag_slope=0.25, rotation_lever=0.0)
    K = np.array([0.2, 1.0, 3.0])
    polimi = scanlan_to_polimi(K, qs.scanlan(K))
    expected = {"h1": 4.4 + 0.6, "h3": 4.4, "a1": 1.2, "a3": 1.2, "h5": 2 * 0.1,
                "a5": 2 * 0.03, "p5": 2 * 0.6, "p1": 0.25 - 0.1, "p3": 0.25}
    for name, value in expected.items():
        assert polimi[name] == pytest.approx(np.full(3, value), rel=1e-12), name


def test_benchmark_conversion_of_h4_and_the_p1_p5_names():
    """The benchmark's data, as knutankv/wawi's tests convert them: H4* = (π/2) h4*, so
    at V* = 1.3 an h4* of 1.05 is the plate-like added mass H4* = 1.65 (h4*/K² would give
    0.045); H1* = −h1*/K, A2* = −a2*/K, H3* = −h3*/K², and P1* is the benchmark's p5*."""
    v_star = 1.3
    K = np.array([2 * math.pi / v_star])
    out = polimi_to_scanlan(K, {"h4": [1.05], "h1": [3.0], "a2": [0.4], "h3": [2.0],
                                "p5": [1.2], "p1": [0.3]})
    assert out["H4"][0] == pytest.approx(1.649, abs=1e-3)
    assert 1.05 / K[0] ** 2 == pytest.approx(0.045, abs=1e-3)
    assert out["H1"][0] == pytest.approx(-3.0 / K[0], rel=1e-14)
    assert out["A2"][0] == pytest.approx(-0.4 / K[0], rel=1e-14)
    assert out["H3"][0] == pytest.approx(-2.0 / K[0] ** 2, rel=1e-14)
    assert out["P1"][0] == pytest.approx(-1.2 / K[0], rel=1e-14)  # drag from ṗ
    assert out["P5"][0] == pytest.approx(0.3 / K[0], rel=1e-14)   # drag from ḣ


def _polimi_table(path, v):
    """A PoliMi file whose h_j*, a_j*, p_j* are linear in V*."""
    names = ("h1", "h3", "h4", "a2", "p5", "p3")
    lines = ["# notation: polimi", "V*," + ",".join(names)]
    lines += [_row([x] + [1.0 + 0.1 * (i + 1) * x for i in range(len(names))]) for x in v]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_extrapolation_per_derivative_and_per_notation(tmp_path):
    v = np.array([1.0, 2.0, 3.0, 4.0])
    path = _polimi_table(tmp_path / "polimi.csv", v)
    hold_h4 = read_derivatives(path, extrapolation={"default": "quasi-steady", "H4": "hold"})
    hold_polimi = read_derivatives(path, extrapolation={"default": "hold",
                                                        "notation": "polimi"})
    linear_h1 = read_derivatives(path, extrapolation={"default": "hold", "h1": "linear"})
    end = _scanlan_at(hold_h4, np.array([4.0]))
    v_out = np.array([6.0, 20.0])
    K_out = 2 * math.pi / v_out
    a = _scanlan_at(hold_h4, v_out)
    assert a["H4"] == pytest.approx(np.full(2, end["H4"][0]), rel=1e-12)  # held
    assert a["H1"] == pytest.approx(end["H1"][0] * v_out / 4.0, rel=1e-12)  # ∝ V*
    assert a["H3"] == pytest.approx(end["H3"][0] * (v_out / 4.0) ** 2, rel=1e-12)  # ∝ V*²
    assert a["P1"] == pytest.approx(end["P1"][0] * v_out / 4.0, rel=1e-12)  # lateral too
    # holding every PoliMi value: h3* held is H3* ∝ V*², h4* held is H4* held
    b = polimi_to_scanlan(K_out, {n: np.full(2, 1.0 + 0.1 * (i + 1) * 4.0) for i, n in
                                  enumerate(("h1", "h3", "h4", "a2", "p5", "p3"))})
    got = _scanlan_at(hold_polimi, v_out)
    for name in ("H1", "H3", "H4", "A2", "P1", "P3"):
        assert got[name] == pytest.approx(b[name], rel=1e-12), name
    # h1* linear in V* continues its line: h1* = 1.1 + 0.1 V* ... = 1 + 0.1 V*
    got = _scanlan_at(linear_h1, v_out)
    assert got["H1"] == pytest.approx(-(1.0 + 0.1 * v_out) / K_out, rel=1e-12)
    assert hold_h4.policy_of("H4") == "hold" and hold_polimi.policy_of("H3") == "hold (polimi)"


def test_lateral_derivatives_follow_the_policy_in_a_span(tmp_path):
    """ersa.models.modal.lateral_transfer extrapolates P*, H5*, A5* … by the policy
    (it held them whatever the policy said)."""
    from ersa.models.modal import lateral_transfer

    v = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    K = 2 * math.pi / v
    qs = QuasiSteadyCoefficients(lift=0.1, lift_slope=4.4, moment=0.03, moment_slope=1.2,
                                 drag=0.6, drag_slope=0.25, rotation_lever=0.0)
    scanlan = qs.scanlan(K)
    names = [n for n in scanlan if np.any(scanlan[n])]
    lines = ["V*," + ",".join(names)]
    lines += [_row([x] + [float(scanlan[n][i]) for n in names]) for i, x in enumerate(v)]
    (tmp_path / "qs.csv").write_text("\n".join(lines) + "\n")
    x = np.linspace(0.0, 1000.0, 21)
    shapes = np.sin(np.pi * x / 1000.0)
    (tmp_path / "modes.csv").write_text("x,L1.p,T1.alpha\n" + "".join(
        f"{a:.17g},{s:.17g},{s:.17g}\n" for a, s in zip(x, shapes, strict=True)))
    for policy in ("quasi-steady", "hold"):
        data = {"section": {"mass": 1.5e4, "inertia": 1.5e6, "half_width": 12.0},
                "structure": {"model": "modal", "span": 1000.0, "mode_shapes": "modes.csv",
                              "modes": {"L1": {"frequency": 0.1}, "T1": {"frequency": 0.3}}},
                "aero": {"model": "derivatives", "derivatives": "qs.csv",
                         "extrapolation": policy}}
        (tmp_path / "span.toml").write_text(toml_dumps(data))
        q = lateral_transfer(ersa.load_config(tmp_path / "span.toml"))
        k = math.pi / 30.0  # V* = 30, five times the data's end
        K_here = 2 * k
        exact = qs.scanlan(np.array([K_here if policy == "quasi-steady" else K[-1]]))
        factor, re, im = LATERAL_MAP[(2, 2)]  # c_pp = 2/π (P4* + i P1*)
        expected = k**2 * factor * (exact.get(re, [0.0])[0] + 1j * exact[im][0])
        assert q(k)[2, 2] == pytest.approx(expected, rel=1e-12), policy


def test_resampled_table_keeps_lateral_derivatives_and_policies(tmp_path):
    """A dense resampling (what a fit around the flutter frequency uses) keeps the lateral
    derivatives and the per-derivative policies, and equals the quadratics it came from."""
    data = read_derivatives(_two_files(tmp_path), extrapolation={"default": "linear",
                                                                 "H4": "hold"})
    k = math.pi / np.linspace(1.6, 7.9, 30)
    dense = data.resampled(k)
    assert sorted(dense.lateral) == sorted(DRAG) and dense.policies == {"H4": "hold"}
    values = _scanlan_at(dense, np.array([2.2, 5.3]))
    for name in (*LIFT, *DRAG):
        assert values[name] == pytest.approx(_quadratic(name, np.array([2.2, 5.3])),
                                             rel=1e-6), name
