"""Span models (docs/span.md): section equivalence, multimode flutter against an
independent solver, and the checks of the mode-shape file."""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from figures import check_label, check_line, check_png, data_lines, panels, record, rules
from scipy.optimize import brentq

import ersa
from ersa.flutter import critical_speed
from ersa.io import toml_dumps

SPAN = 1624.0


def write_modes(path: Path, x: np.ndarray, columns: dict[str, np.ndarray],
                header: str | None = None) -> Path:
    names = list(columns)
    lines = [header or ",".join(["x", *names])]
    lines += [",".join(f"{v:.17g}" for v in (xi, *(columns[n][i] for n in names)))
              for i, xi in enumerate(x)]
    path.write_text("\n".join(lines) + "\n")
    return path


def span_data(example_data: dict, modes: dict[str, tuple[float, float]],
              csv: str = "modes.csv") -> dict:
    """The example's section and aerodynamics on a span with the given modes."""
    data = dict(example_data)
    section = data["section"]
    data["section"] = {k: section[k] for k in ("mass", "inertia", "half_width")}
    data["structure"] = {"model": "modal", "span": SPAN, "mode_shapes": csv,
                         "modes": {n: {"frequency": f, "damping_ratio": z}
                                   for n, (f, z) in modes.items()}}
    data.pop("paper_example", None)
    return data


@pytest.fixture
def half_sine(example_data, tmp_path):
    """One vertical and one torsional half-sine mode with the section's frequencies,
    dampers distributed over the whole span."""
    s = example_data["section"]
    x = np.linspace(0.0, SPAN, 9)
    phi = np.sin(np.pi * x / SPAN)
    write_modes(tmp_path / "modes.csv", x, {"VS1.h": phi, "TS1.alpha": phi})
    data = span_data(example_data, {
        "VS1": (s["frequency_vertical"], s["damping_ratio_vertical"]),
        "TS1": (s["frequency_torsional"], s["damping_ratio_torsional"])})
    path = tmp_path / "span.toml"
    path.write_text(toml_dumps(data))
    return ersa.load_config(path)


# --------------------------------------------------------------------------- equivalence
@pytest.mark.parametrize("damper", [None, "rmd", "memd", "era"])
def test_section_equivalence_linear_critical_speed(example, half_sine, damper):
    section = critical_speed(ersa.build_model(example, damper), (20.0, 80.0), tol=1e-9)
    span = critical_speed(ersa.build_model(half_sine, damper), (20.0, 80.0), tol=1e-9)
    assert span.v_crit == pytest.approx(section.v_crit, rel=1e-6)
    assert span.frequency_hz == pytest.approx(section.frequency_hz, rel=1e-6)
    # both modes take part in the (classical, coupled) flutter mode
    assert set(span.details["flutter_modes"]) == {"VS1", "TS1"}


def test_section_equivalence_bare_deck_time_response(example, half_sine):
    section = ersa.simulate(ersa.build_model(example), 37.0, 20.0, {"alpha": 0.01})
    span = ersa.simulate(ersa.build_model(half_sine), 37.0, 20.0, {"alpha": 0.01})
    # the outputs h, alpha of a span model are taken at midspan, where the shapes are 1
    assert span["alpha"] == pytest.approx(section["alpha"], abs=1e-12)
    assert span["h"] == pytest.approx(section["h"], abs=1e-10)
    assert span["q_TS1"] == pytest.approx(section["alpha"], abs=1e-12)
    assert np.max(np.abs(section["h"])) > 1e-4  # the heave is excited, not trivially zero


def test_generalised_quantities_are_section_times_half_span(example, half_sine):
    """Section 5's rule M* = m L/2 follows from the modal model's energies: the mass matrix
    of (q_VS1, q_TS1, γ) is the section's (h, α, γ) times L/2, damper included."""
    for damper in (None, "rmd", "era"):
        section = ersa.build_model(example, damper, aerodynamics=False)
        span = ersa.build_model(half_sine, damper, aerodynamics=False)
        n = len(section.coordinate_names)
        Mm = _at_zero(span.equations.mass_matrix)
        Ms = _at_zero(section.equations.mass_matrix)
        assert Mm.shape == (n, n)
        assert Mm == pytest.approx(Ms * SPAN / 2, rel=1e-12, abs=1e-9)
    M = half_sine.structure.generalized_mass(17800.0, 2.10e6)
    assert M == pytest.approx(np.diag([17800.0, 2.10e6]) * SPAN / 2, rel=1e-12)


def _at_zero(matrix: ca.SX) -> np.ndarray:
    symbols = ca.symvar(matrix)
    if not symbols:
        return np.array(ca.evalf(matrix))
    values = ca.substitute([matrix], symbols, [ca.SX(0)] * len(symbols))[0]
    return np.array(ca.evalf(values))


def test_discrete_damper_at_midspan_equals_short_distributed_one(half_sine):
    """An RMD of length ℓ at midspan: its energies are ℓ times the per-length ones at
    the station, so it adds m_c ℓ to the generalised mass of VS1 (shape 1 there)."""
    placed = ersa.config.Config(**{**half_sine.__dict__, "placements": {
        "rmd": ersa.structure.Placement(positions=(SPAN / 2,), length=100.0)}})
    model = ersa.build_model(placed, "rmd", aerodynamics=False)
    M = _at_zero(model.equations.mass_matrix)
    assert M[0, 0] == pytest.approx((17800.0 * SPAN / 2) + 356.0 * 100.0, rel=1e-12)
    assert M[2, 2] == pytest.approx(0.5 * 356.0 * 16.0 * 100.0, rel=1e-12)


# --------------------------------------------------------------------------- multimode
MODES = {"VS1": (0.10, 0.005), "VS2": (0.14, 0.005), "VS3": (0.21, 0.005),
         "TS1": (0.19, 0.005), "TS2": (0.27, 0.005)}
# component, {wave number n: amplitude of sin(nπx/L)}: TS1 is not a pure half-sine, so it
# couples with VS3 as well as VS1 through the aerodynamics
SHAPES = {"VS1": ("h", {1: 1.0}), "VS2": ("h", {2: 1.0}), "VS3": ("h", {3: 1.0}),
          "TS1": ("alpha", {1: 1.0, 3: 0.4}), "TS2": ("alpha", {2: 1.0})}


def _write_span(tmp_path, example_data, names, csv="modes.csv", toml="multi.toml"):
    x = np.linspace(0.0, SPAN, 49)
    columns = {f"{n}.{SHAPES[n][0]}": sum(a * np.sin(w * np.pi * x / SPAN)
                                          for w, a in SHAPES[n][1].items()) for n in names}
    write_modes(tmp_path / csv, x, columns)
    data = span_data(example_data, {n: MODES[n] for n in names}, csv)
    path = tmp_path / toml
    path.write_text(toml_dumps(data))
    return ersa.load_config(path)


@pytest.fixture
def multimode(example_data, tmp_path):
    return _write_span(tmp_path, example_data, list(MODES))


def _closed_form_integrals(names) -> np.ndarray:
    """∫ φ_a,i φ_b,j dx = (L/2) Σ_n A_a,i,n A_b,j,n, in closed form (orthogonal sines)."""
    A = np.zeros((2, len(names), 4))
    for i, name in enumerate(names):
        component, waves = SHAPES[name]
        for w, a in waves.items():
            A[0 if component == "h" else 1, i, w] = a
    return SPAN / 2 * np.einsum("ain,bjn->abij", A, A)


def _independent_critical_speed(config, v_lo: float, v_hi: float) -> float:
    """numpy state space of the strip-theory modal system with N lag states per mode
    and per lag (no rank reduction), from the closed-form shape integrals."""
    rfa, s, rho = config.aero, config.section, config.air.density
    b = s.half_width
    names = list(MODES)
    I = _closed_form_integrals(names)
    scale = np.array([1 / b, 1.0])
    Is = I * scale[:, None, None, None] * scale[None, :, None, None]
    M = s.mass * I[0, 0] + s.inertia * I[1, 1]
    omega = np.array([2 * math.pi * MODES[n][0] for n in names])
    zeta = np.array([MODES[n][1] for n in names])
    K = np.diag(omega**2 * np.diag(M))
    C = np.diag(2 * zeta * omega * np.diag(M))
    n, N = len(names), rfa.n_lags

    def project(matrix):
        return np.einsum("ab,abij->ij", matrix, Is)

    def growth(v: float) -> float:
        p = math.pi * rho * b**2
        Mt = M - p * b**2 * project(rfa.A2)
        Kt = K - p * v**2 * project(rfa.A0)
        Ct = C - p * v * b * project(rfa.A1)
        # lag j, mode m: z_jm' = -(v/b) R_j z_jm + q_m'; force p v² Σ_m G_j[:, m] z_jm
        size = 2 * n + N * n
        A = np.zeros((size, size))
        Minv = np.linalg.inv(Mt)
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ Kt
        A[n:2 * n, n:2 * n] = -Minv @ Ct
        for j in range(N):
            G = project(np.outer(rfa.D[:, j], rfa.E[j, :]))
            rows = slice(2 * n + j * n, 2 * n + (j + 1) * n)
            A[n:2 * n, rows] = Minv @ (p * v**2 * G)
            A[rows, rows] = -(v / b) * rfa.lags[j] * np.eye(n)
            A[rows, n:2 * n] = np.eye(n)
        return float(np.max(np.linalg.eigvals(A).real))

    return brentq(growth, v_lo, v_hi, xtol=1e-10)


def test_multimode_flutter_against_an_independent_eigen_solver(multimode):
    model = ersa.build_model(multimode)
    result = critical_speed(model, (10.0, 80.0), tol=1e-9)
    assert result.v_crit is not None
    expected = _independent_critical_speed(multimode, result.v_crit - 1.0, result.v_crit + 1.0)
    assert result.v_crit == pytest.approx(expected, rel=1e-6)
    # lag states: per lag, the rank of its strip coupling, at most one per mode
    assert all(0 < r <= 5 for r in model.modal.lag_ranks)
    # p-k with the RFA's own Q(k) is exact at flutter (p = iω): the same speed
    pk = ersa.pk_critical_speed(multimode, transfer=multimode.aero.evaluate, v_range=(10.0, 80.0),
                      tol=1e-8)
    assert pk.v_crit == pytest.approx(result.v_crit, rel=1e-5)
    assert {"TS1", "VS1"} <= set(pk.details["flutter_modes"])


def test_one_mode_pair_is_not_enough(multimode, tmp_path, example_data):
    """TS1 couples with VS3 too: the pair (VS1, TS1) misses it, while the modes of another
    wave number (VS2, TS2) do not take part (orthogonal shapes)."""
    full = critical_speed(ersa.build_model(multimode), (10.0, 80.0), tol=1e-8).v_crit
    pair = _write_span(tmp_path, example_data, ["VS1", "TS1"], "pair.csv", "pair.toml")
    v_pair = critical_speed(ersa.build_model(pair), (10.0, 80.0), tol=1e-8).v_crit
    odd = _write_span(tmp_path, example_data, ["VS1", "VS3", "TS1"], "odd.csv", "odd.toml")
    v_odd = critical_speed(ersa.build_model(odd), (10.0, 80.0), tol=1e-8).v_crit
    assert abs(v_pair - full) > 1e-3 * full
    assert v_odd == pytest.approx(full, rel=1e-6)


# --------------------------------------------------------------------------- the CSV
GOOD = "x,VS1.h,TS1.alpha\n0,0,0\n812,1,1\n1624,0,0\n"


@pytest.mark.parametrize("text, where, problem", [
    ("x,VS1.h,TS1.alpha\n0,0,0\n812,1,1\n800,0,0\n", "row 4, column x", "must increase"),
    ("x,VS1.h,TS1.alpha\n0,0,0\n812,nan,1\n1624,0,0\n", "row 3, column VS1.h", "finite"),
    ("x,VS1.h,TS1.alpha\n0,0,0\n812,1,abc\n1624,0,0\n", "row 3, column TS1.alpha",
     "must be a number"),
    ("x,VS1.h,TS1.alpha\n10,0,0\n812,1,1\n1624,0,0\n", "row 2, column x", "start at 0"),
    ("x,VS1.h,TS1.alpha\n0,0,0\n812,1,1\n1600,0,0\n", "row 4, column x", "end at the span"),
    ("x,VS1.h,TS1.alpha\n0,0,0\n812,1\n1624,0,0\n", "row 3", "has 2 columns"),
    ("x,VS1.h,TS1.alfa\n0,0,0\n812,1,1\n1624,0,0\n", "row 1, column 3", "must be NAME.h"),
    ("x,VS1.h,TS1.alpha,VS2.h\n0,0,0,0\n812,1,1,1\n1624,0,0,0\n", "row 1, column VS2",
     "has no [structure.modes.VS2]"),
    ("x,VS1.h\n0,0\n812,1\n1624,0\n", "structure.modes.TS1", "has no column"),
    ("x,VS1.h,TS1.alpha,mass\n0,0,0,1\n812,1,1,-5\n1624,0,0,1\n", "row 3, column mass",
     "must be positive"),
    ("s,VS1.h,TS1.alpha\n0,0,0\n812,1,1\n1624,0,0\n", "row 1, column 1", "must be x"),
])
def test_bad_mode_shape_files_name_file_row_and_column(example_data, tmp_path, text, where,
                                                       problem):
    (tmp_path / "modes.csv").write_text(text)
    data = span_data(example_data, {"VS1": (0.1, 0.0), "TS1": (0.19, 0.0)})
    path = tmp_path / "span.toml"
    path.write_text(toml_dumps(data))
    with pytest.raises(ersa.ConfigError) as info:
        ersa.load_config(path)
    text = str(info.value)
    assert "\n" not in text
    assert "modes.csv" in text or "span.toml" in text
    assert where in text and problem in text


def test_good_file_and_bad_tables(example_data, tmp_path):
    (tmp_path / "modes.csv").write_text(GOOD)
    data = span_data(example_data, {"VS1": (0.1, 0.0), "TS1": (0.19, 0.0)})
    (tmp_path / "span.toml").write_text(toml_dumps(data))
    config = ersa.load_config(tmp_path / "span.toml")
    assert config.structure.names == ("VS1", "TS1")
    assert config.section.frequency_torsional == 0.19  # the torsional mode's
    data["section"]["frequency_torsional"] = 0.2
    (tmp_path / "bad.toml").write_text(toml_dumps(data))
    with pytest.raises(ersa.ConfigError, match="section.frequency_torsional: the modes"):
        ersa.load_config(tmp_path / "bad.toml")
    del data["section"]["frequency_torsional"]
    data["dampers"]["rmd"]["position"] = 2000.0
    data["dampers"]["rmd"]["length"] = 10.0
    (tmp_path / "bad.toml").write_text(toml_dumps(data))
    with pytest.raises(ersa.ConfigError, match="dampers.rmd.position: 2000 m lies beyond"):
        ersa.load_config(tmp_path / "bad.toml")


def test_modal_forces_of_station_loads(half_sine):
    """The turbulence's per-station loads to modal forces: a uniform moment of 1 N m/m on
    a half-sine mode gives ∫ sin = 2L/π (Simpson on 41 stations; the shape between the
    file's 9 stations is a cubic spline, whose error is a few 1e-5)."""
    x = np.linspace(0.0, SPAN, 41)
    loads = np.zeros((3, x.size, 2))
    loads[:, :, 1] = 1.0
    Q = half_sine.structure.modal_forces(x, loads)
    assert Q.shape == (3, 2)
    assert Q[:, 1] == pytest.approx(2 * SPAN / math.pi, rel=1e-4)
    assert Q[:, 0] == pytest.approx(0.0, abs=1e-9)


# --------------------------------------------------------------------------- quasi-steady
RHO, B_HALF, MASS, INERTIA = 1.25, 15.5, 17800.0, 2.10e6


def _quasi_steady_span(tmp_path, shapes: dict[str, np.ndarray], modes, static, lever=0.25,
                       aero=None, name="qs"):
    x = np.linspace(0.0, SPAN, 33)
    write_modes(tmp_path / f"{name}.csv", x, {k: f(x) for k, f in shapes.items()})
    data = {"section": {"mass": MASS, "inertia": INERTIA, "half_width": B_HALF},
            "structure": {"model": "modal", "span": SPAN, "mode_shapes": f"{name}.csv",
                          "modes": {n: {"frequency": f, "damping_ratio": z}
                                    for n, (f, z) in modes.items()}},
            "air": {"density": RHO},
            "aero": aero or {"model": "quasi-steady", "rotation_lever": lever,
                             "static": static}}
    path = tmp_path / f"{name}.toml"
    path.write_text(toml_dumps(data))
    return ersa.load_config(path)


def _sine(n: int):
    return lambda x: np.sin(n * np.pi * x / SPAN)


@pytest.mark.parametrize("case", ["vertical", "torsional", "lateral"])
def test_quasi_steady_single_mode_instabilities_in_closed_form(tmp_path, case):
    """Den Hartog galloping (C_L' + C_D < 0): U = −4 ζ ω m / (ρ B (C_L' + C_D));
    torsional galloping from the rotation lever: U = 2 ζ ω I / (½ ρ B³ m_θ C_M');
    lateral, with a (negative) drag: U = −2 ζ ω m / (ρ B C_D). A second mode of another
    wave number (orthogonal, so aerodynamically uncoupled) sits beside each."""
    B, zeta, f = 2 * B_HALF, 0.01, 0.19
    omega = 2 * math.pi * f
    if case == "vertical":
        static = {"lift_slope": -1.0, "drag": 0.3}
        shapes = {"V1.h": _sine(1), "T1.alpha": _sine(2)}
        expected = -4 * zeta * omega * MASS / (RHO * B * (-1.0 + 0.3))
        modes = {"V1": (f, zeta), "T1": (0.5, 0.02)}
    elif case == "torsional":
        static = {"moment_slope": 0.5}
        shapes = {"V1.h": _sine(2), "T1.alpha": _sine(1)}
        expected = 2 * zeta * omega * INERTIA / (0.5 * RHO * B**3 * 0.25 * 0.5)
        modes = {"V1": (0.3, 0.02), "T1": (f, zeta)}
    else:
        static = {"drag": -0.2}
        shapes = {"L1.p": _sine(1), "V1.h": _sine(2)}
        expected = -2 * zeta * omega * MASS / (RHO * B * -0.2)
        modes = {"L1": (f, zeta), "V1": (0.3, 0.02)}
    config = _quasi_steady_span(tmp_path, shapes, modes, static)
    model = ersa.build_model(config)
    assert model.modal.lag_ranks == ()  # exact without lag states
    ss = critical_speed(model, (1.0, 200.0), tol=1e-9)
    pk = ersa.pk_critical_speed(config, v_range=(1.0, 200.0), tol=1e-9)
    assert ss.v_crit == pytest.approx(expected, rel=1e-6)
    assert pk.v_crit == pytest.approx(expected, rel=1e-6)
    # only the torsional case has an aerodynamic stiffness on its own mode, −½ρU²B²C_M'
    stiffness = 0.5 * RHO * expected**2 * B**2 * 0.5 / INERTIA if case == "torsional" else 0
    assert ss.frequency_hz == pytest.approx(math.sqrt(omega**2 - stiffness) / (2 * math.pi),
                                            rel=1e-6)


def test_quasi_steady_derivatives_as_a_scanlan_csv(tmp_path):
    """The checks' path: quasi-steady derivatives tabulated in Scanlan's notation, the
    lateral ones included, and read as measured data give the quasi-steady model's coupled
    flutter speed, by p-k and by the state space (fitted RFA, lateral terms lag-free). A
    lateral mode near the torsional one takes part and lowers the speed; the fit's check
    keeps the table's lateral derivatives (it once dropped them and flew 5.7 % high)."""
    from ersa.rfa.quasisteady import QuasiSteadyCoefficients

    static = {"lift_slope": 4.37, "moment_slope": 1.17, "drag": 0.597, "drag_slope": 0.5,
              "lift": 0.3, "moment": 0.1}
    shapes = {"VS1.h": _sine(1), "TS1.alpha": _sine(1), "LS1.p": _sine(1)}
    modes = {"VS1": (0.10, 0.005), "TS1": (0.19, 0.005), "LS1": (0.18, 0.005)}
    exact = _quasi_steady_span(tmp_path, shapes, modes, static, lever=0.0)
    reference = ersa.pk_critical_speed(exact, v_range=(5.0, 150.0), tol=1e-6)
    assert reference.details["mode_shares"]["LS1"] > 0.05
    ss_exact = critical_speed(ersa.build_model(exact), (5.0, 150.0), tol=1e-6)
    assert ss_exact.v_crit == pytest.approx(reference.v_crit, rel=1e-6)
    in_plane = _quasi_steady_span(tmp_path, {k: shapes[k] for k in ("VS1.h", "TS1.alpha")},
                                  {k: modes[k] for k in ("VS1", "TS1")}, static, lever=0.0,
                                  name="plane")
    without = ersa.pk_critical_speed(in_plane, v_range=(5.0, 150.0), tol=1e-6).v_crit
    assert without > 1.02 * reference.v_crit
    qs = QuasiSteadyCoefficients(**static, rotation_lever=0.0)
    v_star = np.linspace(1.0, 40.0, 40)
    K = 2 * math.pi / v_star
    table = qs.scanlan(K)
    names = list(table)
    lines = ["V*," + ",".join(names)] + [
        ",".join(f"{v:.10g}" for v in (vs, *(table[n][i] for n in names)))
        for i, vs in enumerate(v_star)]
    (tmp_path / "qs_derivatives.csv").write_text("\n".join(lines) + "\n")
    measured = _quasi_steady_span(tmp_path, shapes, modes, static, aero={
        "model": "derivatives", "derivatives": "qs_derivatives.csv"}, name="measured")
    pk = ersa.pk_critical_speed(measured, v_range=(5.0, 150.0), tol=1e-6)
    assert pk.v_crit == pytest.approx(reference.v_crit, rel=1e-3)  # interpolation in V*
    ss = critical_speed(ersa.build_model(measured), (5.0, 150.0), tol=1e-6)
    assert ss.v_crit == pytest.approx(reference.v_crit, rel=1e-4)  # Q = A0 + ik A1 fits


# --------------------------------------------------------------------------- the examples
def test_the_span_example_reproduces_the_section_example(example):
    """examples/great_belt_span.toml: the paper's deck on 1624 m with half-sine modes and
    the dampers over the whole span gives the section's critical speeds."""
    span = ersa.load_config(Path(__file__).parents[1] / "examples" / "great_belt_span.toml")
    for damper in (None, "rmd", "memd", "era"):
        a = critical_speed(ersa.build_model(example, damper), (20.0, 80.0), tol=1e-8).v_crit
        b = critical_speed(ersa.build_model(span, damper), (20.0, 80.0), tol=1e-8).v_crit
        assert b == pytest.approx(a, rel=1e-6), damper


def test_cli_on_a_span_model(tmp_path, capsys, monkeypatch):
    import json

    from ersa.cli import main

    config = str(Path(__file__).parents[1] / "examples" / "multimode_span.toml")
    assert main(["flutter", config, "--damper", "none", "--v-range", "30", "60",
                 "--json"]) == 0
    full = json.loads(capsys.readouterr().out)
    assert full["flutter_modes"][:2] == ["VS1", "TS1"]
    assert abs(sum(full["mode_shares"].values()) - 1) < 1e-12
    assert main(["flutter", config, "--damper", "none", "--v-range", "30", "60",
                 "--modes", "VS1", "TS1", "--method", "pk", "--json"]) == 0
    pair = json.loads(capsys.readouterr().out)
    assert set(pair["mode_shares"]) == {"VS1", "TS1"}
    assert abs(pair["v_crit"] - full["v_crit"]) > 0.01 * full["v_crit"]
    drawn = record(monkeypatch, "plot_placement")
    assert main(["placement", config, "--damper", "rmd", "--positions", "406", "812",
                 "--v-range", "30", "60", "--json", "--plot", str(tmp_path / "p.png")]) == 0
    study = json.loads(capsys.readouterr().out)
    assert study["best_position"] == 406.0 and study["v_crit"][0] > study["bare"]
    check_png(tmp_path / "p.png")
    figure, _ = drawn.one()
    (ax,) = panels(figure, 1)
    check_label(ax.get_xlabel(), "station x", "m")
    check_label(ax.get_ylabel(), "critical speed", "m/s")
    (line,) = data_lines(ax)
    check_line(line, [406.0, 812.0], study["v_crit"])
    assert rules(ax, "h") == [study["bare"]]
    out = tmp_path / "run.csv"
    assert main(["simulate", config, "--damper", "rmd", "--v", "40", "--duration", "4",
                 "--stations", "406", "812", "--out", str(out)]) == 0
    header = out.read_text().splitlines()[0].split(",")
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    column = {name: data[:, i] for i, name in enumerate(header)}
    # α at 812 m from the modes: TS1's shape there is sin(π/2) + 0.4 sin(3π/2) = 0.6
    assert column["alpha@812"] == pytest.approx(0.6 * column["q_TS1"], abs=1e-9)
    assert main(["flutter", config, "--damper", "none", "--modes", "XX"]) == 2
    assert "no mode XX" in capsys.readouterr().err


def test_mass_ratio_counts_the_deck_the_devices_occupy():
    config = ersa.load_config(Path(__file__).parents[1] / "examples" / "multimode_span.toml")
    rmd = ersa.build_model(config, "rmd", aerodynamics=False).modal.mass_ratio
    memd = ersa.build_model(config, "memd", aerodynamics=False).modal.mass_ratio
    assert rmd == pytest.approx(200.0 * 356.0 / (17800.0 * SPAN), rel=1e-12)
    assert memd == pytest.approx(2 * 150.0 * 356.0 / (17800.0 * SPAN), rel=1e-12)


def test_per_station_mass_and_inertia(example_data, tmp_path):
    """mass and inertia columns replace the section's, which may then be left out: a deck
    twice as heavy on its middle half has M_VS1 = m0 (L/2 + L/4 + L/(2π)) in closed form."""
    x = np.linspace(0.0, SPAN, 401)
    phi = np.sin(np.pi * x / SPAN)
    mass = np.where(np.abs(x - SPAN / 2) <= SPAN / 4, 2.0, 1.0) * 17800.0
    inertia = np.full(x.size, 2.10e6)
    write_modes(tmp_path / "modes.csv", x, {"VS1.h": phi, "TS1.alpha": phi, "mass": mass,
                                            "inertia": inertia})
    data = span_data(example_data, {"VS1": (0.1, 0.0), "TS1": (0.19, 0.0)})
    del data["section"]["mass"], data["section"]["inertia"]
    (tmp_path / "span.toml").write_text(toml_dumps(data))
    config = ersa.load_config(tmp_path / "span.toml")
    # ∫ sin² over the middle half = L/4 + L/(2π); over the whole span L/2
    expected = 17800.0 * (SPAN / 2 + SPAN / 4 + SPAN / (2 * math.pi))
    M = config.structure.generalized_mass(config.section.mass, config.section.inertia)
    assert M[0, 0] == pytest.approx(expected, rel=1e-3)  # a step sampled at 401 stations
    assert config.section.mass == pytest.approx(1.5 * 17800.0, rel=1e-2)


def test_tabulated_static_coefficients_on_a_span(half_sine, example):
    """A table that is linear in α gives the span model's buffeting of the linear
    coefficients (casadi.pw_lin per station)."""
    import dataclasses

    from ersa.config import StaticCoefficients

    s = half_sine.static_coefficients
    alpha = (-0.2, 0.0, 0.2)
    table = StaticCoefficients(drag=s.drag, alpha_table=alpha,
                               lift_table=tuple(s.lift + s.lift_slope * a for a in alpha),
                               moment_table=tuple(s.moment + s.moment_slope * a for a in alpha))
    linear = ersa.build_model(half_sine)
    tabulated = ersa.build_model(dataclasses.replace(half_sine, static_coefficients=table))
    x = np.random.default_rng(1).normal(scale=0.01, size=linear.n_states)
    a = np.array(linear.rhs(x, 1.5, 35.0)).ravel()
    b = np.array(tabulated.rhs(x, 1.5, 35.0)).ravel()
    assert b == pytest.approx(a, rel=1e-12, abs=1e-15)
    assert np.max(np.abs(a - np.array(linear.rhs(x, 0.0, 35.0)).ravel())) > 0  # it loads
