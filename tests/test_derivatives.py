"""Measured flutter derivatives: notations, reading, averaging, interpolation, extrapolation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import ersa
from ersa.rfa import FlutterDerivatives, flat_plate_transfer, read_derivatives
from ersa.rfa.derivatives import MAX_BYTES, MAX_ROWS, check_convention
from ersa.rfa.notation import (
    LATERAL_COLUMNS,
    SCANLAN_ALL,
    SCANLAN_COLUMNS,
    complex_to_scanlan,
    polimi_to_scanlan,
    scanlan_to_complex,
    scanlan_to_polimi,
)
from ersa.rfa.theodorsen import flat_plate_derivatives

V_STAR = np.arange(5.0, 36.0, 5.0)  # 7 points evenly spaced in V* = U/(fB), as tested
A3_SHARP = np.array([0.2, 2.84, 0.85, 1.0, 1.6, 2.5, 3.6])  # the 2.84 → 0.85


def _plate_scanlan(k: np.ndarray) -> dict[str, np.ndarray]:
    q = flat_plate_transfer(k)
    return complex_to_scanlan(q / k[:, None, None] ** 2)


# --------------------------------------------------------------------------- notations
def test_every_notation_round_trips():
    rng = np.random.default_rng(11)
    K = np.sort(rng.uniform(0.05, 3.0, 9))
    scanlan = {name: rng.normal(size=K.size) for name in SCANLAN_COLUMNS}
    c = scanlan_to_complex(scanlan, K.size)
    back = complex_to_scanlan(c)  # Scanlan → complex → Scanlan
    for name in SCANLAN_COLUMNS:
        np.testing.assert_allclose(back[name], scanlan[name], rtol=1e-12, atol=0)
    polimi = scanlan_to_polimi(K, scanlan)  # Scanlan → PoliMi → Scanlan
    again = polimi_to_scanlan(K, polimi)
    for name in SCANLAN_COLUMNS:
        np.testing.assert_allclose(again[name], scanlan[name], rtol=1e-12, atol=0)
    # complex → PoliMi → complex, through the objects
    fd = FlutterDerivatives(K / 2, c)
    fp = FlutterDerivatives.from_polimi(**fd.to_polimi())
    np.testing.assert_allclose(fp.coefficients, fd.coefficients, rtol=1e-12, atol=0)
    np.testing.assert_allclose(fp.k, fd.k, rtol=1e-15)
    fs = FlutterDerivatives.from_scanlan(**fd.to_scanlan())
    np.testing.assert_allclose(fs.coefficients, fd.coefficients, rtol=1e-12, atol=0)


def test_polimi_derivatives_of_the_plate_tend_to_the_quasi_static_slopes():
    # Zasso's derivatives are finite as V* → ∞: h1*, h3* → dC_L/dα = 2π and
    # a1*, a3* → dC_M/dα = π/2 (B-based coefficients, moment about mid-chord)
    k = np.array([1e-5])
    polimi = scanlan_to_polimi(2 * k, _plate_scanlan(k))
    assert polimi["h1"][0] == pytest.approx(2 * math.pi, rel=1e-3)
    assert polimi["h3"][0] == pytest.approx(2 * math.pi, rel=1e-3)
    assert polimi["a1"][0] == pytest.approx(math.pi / 2, rel=1e-3)
    assert polimi["a3"][0] == pytest.approx(math.pi / 2, rel=1e-3)


def test_csv_in_polimi_notation_reads_as_the_same_forces(tmp_path):
    k = math.pi / V_STAR
    fd = FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k))
    fd.to_csv(tmp_path / "polimi.csv", "polimi")
    back = read_derivatives(tmp_path / "polimi.csv")
    np.testing.assert_allclose(back.coefficients, fd.coefficients, rtol=1e-12)
    # the same file without its '# notation: polimi' line is taken as Scanlan's, and the
    # sign check names the mix-up
    text = (tmp_path / "polimi.csv").read_text().replace("# notation: polimi\n", "")
    (tmp_path / "as_scanlan.csv").write_text(text)
    warnings = check_convention(read_derivatives(tmp_path / "as_scanlan.csv"))
    assert len(warnings) == 1 and "Politecnico di Milano" in warnings[0]


# --------------------------------------------------------------------------- reading
def test_scanlan_csv_with_all_18_derivatives(tmp_path):
    rng = np.random.default_rng(3)
    values = {name: rng.normal(size=V_STAR.size) for name in SCANLAN_ALL}
    header = "V*," + ",".join(f"{name}*" for name in SCANLAN_ALL)
    rows = [",".join([f"{v:.17g}"] + [f"{values[n][i]:.17g}" for n in SCANLAN_ALL])
            for i, v in enumerate(V_STAR)]
    path = tmp_path / "all18.csv"
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    fd = read_derivatives(path)
    assert fd.given == frozenset(SCANLAN_ALL)
    assert fd.unused == LATERAL_COLUMNS
    assert "P1*" in fd.unused_note() and "unused" in fd.unused_note()
    order = np.argsort(math.pi / V_STAR)
    for name in LATERAL_COLUMNS:
        np.testing.assert_array_equal(fd.lateral[name], values[name][order])
    scanlan = fd.to_scanlan()
    np.testing.assert_allclose(scanlan["K"], (2 * math.pi / V_STAR)[order], rtol=1e-15)
    for name in SCANLAN_COLUMNS:
        np.testing.assert_allclose(scanlan[name], values[name][order], rtol=1e-13)
    # written back with the lateral columns, read again unchanged
    fd.to_csv(tmp_path / "again.csv", "scanlan")
    again = read_derivatives(tmp_path / "again.csv")
    assert again.given == fd.given
    np.testing.assert_allclose(again.lateral["A6"], fd.lateral["A6"], rtol=1e-15)


def test_subset_headers_separators_and_comments(tmp_path):
    # H1 = -3 and A2 = -0.4 at V* = 10 (K = 2π/10); everything else zero
    variants = {
        "star": "V*,H1*,A2*\n10,-3,-0.4\n",
        "lower": "v_red,h1,a2\n10,-3,-0.4\n",
        "semicolon": "U/(fB);H1;A2\n10;-3;-0,4\n",  # decimal comma beside semicolons
        "comments": "# measured 2026\nK , H1* , A2*   # columns\n"
                    f"{2 * math.pi / 10!r},-3,-0.4  # first point\n# end\n",
        "k": f"k,H1,A2\n{math.pi / 10!r},-3,-0.4,\n",  # a spreadsheet's trailing comma
        "crlf": "\ufeffV*,H1,A2\r\n10,-3,-0.4\r\n",  # BOM and Windows line ends
        "tab": "V*\tH1\tA2\n10\t-3\t-0.4\n",  # pasted from a spreadsheet
    }
    for name, body in variants.items():
        path = tmp_path / f"{name}.csv"
        path.write_text(body, newline="")
        fd = read_derivatives(path)
        assert fd.k[0] == pytest.approx(math.pi / 10, rel=1e-15), name
        assert fd.given == {"H1", "A2"}, name
        c = fd.coefficients[0]
        assert c[0, 0] == pytest.approx(2 / math.pi * -3j), name   # c''_hh = 2/π H1*
        assert c[1, 1] == pytest.approx(8 / math.pi * -0.4j), name  # c''_αα = 8/π A2*
        assert c[0, 1] == 0 and c[1, 0] == 0, name


def test_repeated_rows_are_averaged_with_their_scatter(tmp_path):
    rng = np.random.default_rng(7)
    lines = ["V*,H1,A2,P1"]
    measured: dict[float, list[tuple[float, float, float]]] = {}
    for v, repeats in zip((5.0, 10.0, 15.0, 20.0), (3, 1, 4, 2), strict=True):
        for _ in range(repeats):
            row = tuple(rng.normal(size=3))
            measured.setdefault(v, []).append(row)
    for v in (15.0, 5.0, 20.0, 10.0):  # rows in any order, repeats apart
        for row in measured[v]:
            lines.append(f"{v:g}," + ",".join(f"{x:.17g}" for x in row))
    (tmp_path / "repeat.csv").write_text("\n".join(lines) + "\n")
    fd = read_derivatives(tmp_path / "repeat.csv", min_points=4)
    v_sorted = [20.0, 15.0, 10.0, 5.0]  # ascending k
    np.testing.assert_array_equal(fd.counts, [2, 4, 1, 3])
    scanlan = fd.to_scanlan()
    for j, name in enumerate(("H1", "A2", "P1")):
        values = [np.array([row[j] for row in measured[v]]) for v in v_sorted]
        mean = np.array([x.mean() for x in values])
        std = np.array([x.std(ddof=1) if x.size > 1 else 0.0 for x in values])
        got = fd.lateral["P1"] if name == "P1" else scanlan[name]
        np.testing.assert_allclose(got, mean, rtol=1e-13)
        np.testing.assert_allclose(fd.scatter[name], std, rtol=1e-12, atol=1e-15)
    with pytest.raises(ersa.ConfigError, match="has 4 distinct reduced velocities in 10 "
                                               "data rows; the fit needs at least 5"):
        read_derivatives(tmp_path / "repeat.csv", min_points=5)


# --------------------------------------------------------------------------- bad files
BAD_FILES = [
    (b"", "", "no header and no data"),
    (b"# only a comment\n\n", "", "no header and no data"),
    (b"V*,H1\n", "", "no data rows"),
    (b"V*,H1\n5,1\n\x00\x01\x02binary\n", "row 3", "NUL bytes"),
    (b"x,H1\n5,1\n", "row 1, column x", "first column must be"),
    (b"V* H1\n5 1\n", "row 1, column V* H1", "separate the columns by commas"),
    (b"U/(fb),H1\n5,1\n", "row 1, column U/(fb)", "full width B"),
    (b"V*\n5\n", "row 1", "no derivative columns"),
    (b"V*,H1,Q7\n5,1,1\n", "row 1, column Q7", "unknown column"),
    (b"V*,H1,h1*\n5,1,1\n", "row 1, column h1*", "repeats a column"),
    (b"k,H1,chh_re\n5,1,1\n", "row 1", "mixes"),
    (b"V*,H1\n5,nan\n", "row 2, column H1", "finite number"),
    (b"V*,H1\n5,inf\n", "row 2, column H1", "finite number"),
    (b"V*,H1\n5,\n", "row 2", "has no derivative value"),  # an empty cell: not measured
    (b"V*,H1\n5,1,2\n", "row 2", "has 3 values, expected 2"),
    (b"k,H1\n-0.2,1\n", "row 2, column k", "must be positive"),
    (b"k,H1\n0,1\n", "row 2, column k", "must be positive"),
    (b"V*,H1\n1e-9,1\n", "row 2, column V*", "outside"),
    (b"# notation: polimi\nK,h1,P7\n0.5,1,1\n", "row 2, column P7", "unknown column"),
    (b"# notation: nasa\nK,H1\n0.5,1\n", "row 1", "unknown notation"),
    (b"# notation: polimi\nK,h3\n2e-6,1e300\n", "row 3", "overflows"),
]


@pytest.mark.parametrize("content, key, problem", BAD_FILES)
def test_bad_file_gives_one_line_naming_file_row_and_column(tmp_path, content, key, problem):
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    with pytest.raises(ersa.ConfigError) as info:
        read_derivatives(path)
    text = str(info.value)
    assert "\n" not in text and problem in text
    assert text.startswith(f"{path}: {key}: " if key else f"{path}: ")


def test_files_too_large_or_not_files(tmp_path):
    big = tmp_path / "big.csv"
    big.write_bytes(b"V*,H1\n" + b"5,1 # padding padding padding\n" * (MAX_BYTES // 20))
    with pytest.raises(ersa.ConfigError, match="larger than 16.8 MB"):  # 16 MiB
        read_derivatives(big)
    long = tmp_path / "long.csv"
    long.write_text("V*,H1\n" + "".join(f"{5 + i * 1e-3:.4f},1\n" for i in range(MAX_ROWS + 1)))
    with pytest.raises(ersa.ConfigError, match=f"row {MAX_ROWS + 2}: more than {MAX_ROWS}"):
        read_derivatives(long)
    with pytest.raises(ersa.ConfigError, match="is not a regular file"):
        read_derivatives(tmp_path)
    with pytest.raises(ersa.ConfigError, match="does not exist"):
        read_derivatives(tmp_path / "missing.csv")
    latin = tmp_path / "latin.csv"  # a comment in a Windows code page still reads
    latin.write_bytes("# Prüfung bei 20 °C\nV*,H1\n5,-1\n".encode("cp1252"))
    assert read_derivatives(latin).given == {"H1"}


def test_no_content_gives_anything_but_a_config_error(tmp_path):
    rng = np.random.default_rng(2026)
    good = b"V*;H1*;A2*\n5;-1;-0.1 # c\n10;-3;-0.4\n"
    alphabet = np.frombuffer(b"0123456789.,;-+eE#*\n\r VvKkHhAaPp_/()nai\x00\xff\xc3", np.uint8)
    loaded = failed = 0
    for trial in range(300):
        if trial % 3 == 0:  # random bytes
            content = rng.integers(0, 256, rng.integers(0, 200), dtype=np.uint8).tobytes()
        elif trial % 3 == 1:  # the good file, mutated
            raw = bytearray(good)
            for _ in range(rng.integers(1, 6)):
                raw[rng.integers(0, len(raw))] = int(rng.choice(alphabet))
            content = bytes(raw)
        else:  # random text from a CSV-like alphabet
            content = rng.choice(alphabet, rng.integers(1, 120)).tobytes()
        path = tmp_path / f"fuzz{trial}.csv"
        path.write_bytes(content)
        try:
            fd = read_derivatives(path)
        except ersa.ConfigError as error:
            assert "\n" not in str(error) and str(error).startswith(str(path))
            failed += 1
        else:
            assert np.all(np.isfinite(fd.coefficients)) and np.all(fd.k > 0)
            loaded += 1
    assert failed > 100 and loaded > 0  # both outcomes were exercised


# --------------------------------------------------------------------------- interpolation
def _bracketed(fd: FlutterDerivatives, v_star: np.ndarray, values: dict[str, np.ndarray],
               samples: int = 60) -> None:
    """Every derivative between two points stays within its two neighbours' values."""
    for lo, hi, i in zip(v_star[:-1], v_star[1:], range(v_star.size - 1), strict=True):
        v = np.linspace(lo, hi, samples)
        scanlan = complex_to_scanlan(fd.coefficients_at(math.pi / v))
        for name, table in values.items():
            a, b = sorted((table[i], table[i + 1]))
            tol = 1e-12 * max(1.0, abs(a), abs(b))
            assert np.all(scanlan[name] >= a - tol) and np.all(scanlan[name] <= b + tol), \
                (name, lo, hi, scanlan[name].min(), scanlan[name].max(), a, b)


def test_pchip_stays_between_neighbours_where_the_cubic_spline_overshot():
    fd = FlutterDerivatives.from_scanlan(2 * math.pi / V_STAR, A3=A3_SHARP)
    _bracketed(fd, V_STAR, {"A3": A3_SHARP})
    # the former cubic spline of c(k) in k leaves the bracket on this very table
    k = math.pi / V_STAR[::-1]
    spline = CubicSpline(k, A3_SHARP[::-1])
    dense = spline(math.pi / np.linspace(V_STAR[0], V_STAR[1], 200))
    assert dense.max() > 2.84 + 1.0
    # and the data points themselves are reproduced
    back = complex_to_scanlan(fd.coefficients_at(math.pi / V_STAR))["A3"]
    np.testing.assert_allclose(back, A3_SHARP, rtol=1e-13)


@pytest.mark.parametrize("seed", range(8))
def test_pchip_stays_between_neighbours_on_random_tables(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    v_star = np.sort(rng.uniform(1.0, 60.0, n))
    if np.any(np.diff(v_star) < 1e-3):
        v_star = np.linspace(2.0, 40.0, n)
    values = {name: rng.normal(scale=rng.uniform(0.1, 10), size=n) *
              (rng.random(n) < 0.8) for name in SCANLAN_COLUMNS}  # some flat zero stretches
    fd = FlutterDerivatives.from_scanlan(2 * math.pi / v_star, **values)
    _bracketed(fd, v_star, values, samples=40)


def test_transfer_interpolate_and_spline_agree():
    data = read_derivatives(ersa.example_path("great_belt_derivatives.csv"))
    k = np.geomspace(0.01, 3.0, 57)  # inside and on both sides of the data
    many = data.interpolate(k)
    one = np.array([data.transfer(x) for x in k])
    np.testing.assert_allclose(one, many, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(data.spline()(k).reshape(-1, 2, 2), many / k[:, None, None]**2,
                               rtol=1e-13)
    np.testing.assert_allclose(data.interpolate(data.k), data.transfer_matrix(), rtol=1e-13)
    assert data.k_min == pytest.approx(math.pi / 20) and data.k_max == pytest.approx(math.pi / 2)


# --------------------------------------------------------------------------- extrapolation
def test_extrapolation_policies_beyond_the_data():
    k_data = math.pi / V_STAR
    plate = FlutterDerivatives.from_transfer_matrix(k_data, flat_plate_transfer(k_data))
    k_far = math.pi / 70.0  # V* = 70, twice the data's highest
    exact = flat_plate_transfer(np.array([k_far]))[0]
    error = {}
    for policy in ("hold", "linear", "quasi-steady"):
        fd = plate.with_extrapolation(policy)
        error[policy] = np.abs(fd.transfer(k_far) - exact).max() / np.abs(exact).max()
        for edge in (fd.k_min, fd.k_max):  # continuous at both ends of the data
            np.testing.assert_allclose(fd.transfer(edge * (1 - 1e-10)),
                                       fd.transfer(edge * (1 + 1e-10)), rtol=1e-8, atol=1e-12)
    # the quasi-steady forms keep the plate's aerodynamic stiffness (within the change of
    # F(k) from V* = 35 to 70); hold loses most of it, linear half of what it misses
    # Theodorsen's C(k) = H1(k) / (H1(k) + i H0(k)) (Hankel functions of the second kind,
    # scipy.special): the quasi-steady error is |C(π/35) − C(π/70)| (measured 0.0837
    # against 0.0839)
    from scipy.special import hankel2

    def theodorsen(k: float) -> complex:
        return hankel2(1, k) / (hankel2(1, k) + 1j * hankel2(0, k))
    change = abs(theodorsen(k_data.min()) - theodorsen(k_far))
    assert error["quasi-steady"] == pytest.approx(change, rel=0.01)
    assert error["hold"] > 0.7
    assert error["quasi-steady"] < error["linear"] / 3
    qs = plate.with_extrapolation("quasi-steady")
    q_end = plate.transfer_matrix()[0]
    q0 = qs.transfer(0.0)  # the static limit: Re Q held, Im Q → 0
    np.testing.assert_allclose(q0, q_end.real, rtol=1e-14)
    # Scanlan's forms: K H1* and K² H3* are constant beyond the data
    far = complex_to_scanlan(qs.coefficients_at(np.array([k_far])))
    end = plate.to_scanlan()
    K_far, K_end = 2 * k_far, end["K"][0]
    assert K_far * far["H1"][0] == pytest.approx(K_end * end["H1"][0], rel=1e-13)
    assert K_far**2 * far["H3"][0] == pytest.approx(K_end**2 * end["H3"][0], rel=1e-13)
    # hold keeps the derivatives; linear continues the end secant in V*
    held = complex_to_scanlan(plate.with_extrapolation("hold").coefficients_at(
        np.array([k_far])))
    assert held["A2"][0] == pytest.approx(end["A2"][0], rel=1e-13)
    lin = complex_to_scanlan(plate.with_extrapolation("linear").coefficients_at(
        np.array([k_far, math.pi / 2.0])))
    s = (end["A2"][0] - end["A2"][1]) / (V_STAR[-1] - V_STAR[-2])
    assert lin["A2"][0] == pytest.approx(end["A2"][0] + s * (70.0 - 35.0), rel=1e-12)
    s0 = (end["A2"][-2] - end["A2"][-1]) / (V_STAR[1] - V_STAR[0])
    assert lin["A2"][1] == pytest.approx(end["A2"][-1] + s0 * (2.0 - 5.0), rel=1e-12)


def test_range_note_names_the_data_range():
    fd = FlutterDerivatives.from_scanlan(2 * math.pi / V_STAR, A3=A3_SHARP, source="deck.csv")
    assert fd.range_note(fd.k_min, fd.k_max) is None
    note = fd.range_note(math.pi / 50.0, math.pi / 3.0)
    assert note.startswith("deck.csv: ") and "\n" not in note
    assert "V* = U/(fB) = 5–35" in note and "up to V* = 50" in note
    assert "down to V* = 3" in note and "'quasi-steady'" in note
    assert fd.contains(math.pi / 20) and not fd.contains(math.pi / 40)


def test_aero_extrapolation_key(example_data, write_config, tmp_path):
    csv = tmp_path / "deck.csv"
    csv.write_text("V*,H1,A2,A3\n" + "".join(f"{v},-{v / 5},-{v / 50},{v / 20}\n"
                                            for v in V_STAR))
    example_data["aero"] = {"model": "derivatives", "derivatives": str(csv),
                            "extrapolation": "linear", "static": example_data["aero"]["static"]}
    config = ersa.load_config(write_config(example_data))
    assert config.aero.derivatives().extrapolation == "linear"
    np.testing.assert_array_equal(config.aero.transfer(0.3), config.aero.data.transfer(0.3))
    del example_data["aero"]["extrapolation"]
    assert ersa.load_config(write_config(example_data)).aero.data.extrapolation == \
        "quasi-steady"
    example_data["aero"]["extrapolation"] = "spline"
    with pytest.raises(ersa.ConfigError, match="aero.extrapolation: must be one of hold, "
                                               "linear, quasi-steady"):
        ersa.load_config(write_config(example_data))


def test_theodorsen_model_is_exact_at_every_k(example_data, write_config):
    example_data["aero"] = {"model": "theodorsen", "pitch_axis": -0.2}
    aero = ersa.load_config(write_config(example_data)).aero
    for k in (1e-4, math.pi / 40, 0.3, 3.0):  # far outside the fitted table's 2 ≤ V* ≤ 20
        np.testing.assert_allclose(aero.transfer(k),
                                   flat_plate_transfer(np.array([k]), -0.2)[0], rtol=1e-14)
    # an independent value: the steady lift slope of the plate, Q_hα(0) = −2 at a = 0
    assert ersa.config.TheodorsenAero().transfer(1e-9)[0, 1].real == pytest.approx(-2, 1e-6)


# --------------------------------------------------------------------------- convention
def test_flat_plate_signs_and_flipped_conventions():
    plate = flat_plate_derivatives()
    assert check_convention(plate) == []
    scanlan = plate.to_scanlan()
    assert np.all(scanlan["H1"] < 0) and np.all(scanlan["A2"] < 0)
    cases = {  # sign flips of a convention → the derivatives that change sign
        "lift": ("H1", "H2", "H3", "H4"),
        "moment": ("A1", "A2", "A3", "A4"),
        "heave and lift positive upward": ("H2", "H3", "A1", "A4"),
    }
    hints = {"lift": "lift of the opposite sign", "moment": "moment of the opposite sign",
             "heave and lift positive upward": "heave and lift positive upward"}
    for case, names in cases.items():
        flipped = {key: (-v if key in names else v) for key, v in scanlan.items()}
        warnings = check_convention(FlutterDerivatives.from_scanlan(**flipped))
        assert len(warnings) == 1 and hints[case] in warnings[0], case
    # a bluff deck whose A2* changes sign at high V* (torsional flutter) passes
    bluff = dict(scanlan)
    bluff["A2"] = np.where(math.pi / plate.k > 12, 0.5, scanlan["A2"])
    assert check_convention(FlutterDerivatives.from_scanlan(**bluff)) == []
    # only the derivatives given are checked
    only = FlutterDerivatives.from_scanlan(scanlan["K"], H1=-scanlan["H1"])
    assert "H1* > 0" in check_convention(only)[0]
    assert check_convention(FlutterDerivatives.from_scanlan(scanlan["K"], H4=scanlan["H4"])) \
        == []
