"""Modal input as FE programs give it (docs/span.md): generalised masses and stiffnesses
given per mode, mass-normalised shapes, a lateral mass of its own, the sign and unit
conventions of an exported file, and the modal JSON file."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import ersa
from ersa.flutter.statespace import state_matrices
from ersa.io import toml_dumps

L, B_HALF, RHO = 1000.0, 12.0, 1.25
M0, I0, MP0, EPS, C_P = 15000.0, 1.5e6, 9000.0, 0.2, 0.5
STATIC = {"lift_slope": 5.0, "drag": 0.08, "moment_slope": 1.2, "drag_slope": 0.3,
          "lift": 0.1, "moment": 0.02}
MODES = {"VS1": (0.10, 0.005), "VS2": (0.16, 0.005), "TS1": (0.25, 0.004)}


def _sine(n: int, x: np.ndarray) -> np.ndarray:
    return np.sin(n * math.pi * x / L)


def _columns(x: np.ndarray) -> dict[str, np.ndarray]:
    """VS1, VS2 vertical; TS1 torsional with a lateral component C_P b sin."""
    return {"VS1.h": _sine(1, x), "VS2.h": _sine(2, x), "TS1.alpha": _sine(1, x),
            "TS1.p": C_P * B_HALF * _sine(1, x)}


def _closed_form_masses() -> dict[str, float]:
    """∫ m φ² dx with m = m0 (1 + ε cos 2πx/L), in closed form (independent of any
    quadrature): ∫ sin²(πx/L) cos(2πx/L) dx = −L/4, ∫ sin²(2πx/L) cos(2πx/L) dx = 0."""
    return {"VS1": M0 * (L / 2 - EPS * L / 4), "VS2": M0 * L / 2,
            "TS1": I0 * (L / 2 - EPS * L / 4) + (C_P * B_HALF) ** 2 * MP0 * L / 2}


def _write_csv(path, x, columns):
    names = list(columns)
    lines = [",".join(["x", *names])]
    lines += [",".join(f"{v:.17g}" for v in (xi, *(columns[n][i] for n in names)))
              for i, xi in enumerate(x)]
    path.write_text("\n".join(lines) + "\n")


def _config(tmp_path, name, columns, modes, structure_extra=None, section=None, aero=None):
    x = np.linspace(0.0, L, 41)
    _write_csv(tmp_path / f"{name}.csv", x, {k: f(x) if callable(f) else f
                                             for k, f in columns.items()})
    data = {"section": section or {"mass": M0, "inertia": I0, "half_width": B_HALF},
            "structure": {"model": "modal", "span": L, "mode_shapes": f"{name}.csv",
                          "modes": modes, **(structure_extra or {})},
            "air": {"density": RHO},
            "aero": aero or {"model": "quasi-steady", "rotation_lever": 0.0,
                             "static": STATIC}}
    path = tmp_path / f"{name}.toml"
    path.write_text(toml_dumps(data))
    return ersa.load_config(path)


def _integrated(tmp_path):
    """The span by m(x), I(x) and a lateral mass per station."""
    x = np.linspace(0.0, L, 41)
    columns = {**_columns(x), "mass": M0 * (1 + EPS * np.cos(2 * math.pi * x / L)),
               "inertia": I0 * (1 + EPS * np.cos(2 * math.pi * x / L)),
               "lateral_mass": np.full(x.size, MP0)}
    modes = {n: {"frequency": f, "damping_ratio": z} for n, (f, z) in MODES.items()}
    return _config(tmp_path, "integrated", columns, modes)


def _given(tmp_path):
    """The same span by its modal masses and stiffnesses; the section's mass is unrelated."""
    x = np.linspace(0.0, L, 41)
    masses = _closed_form_masses()
    modes = {n: {"modal_mass": masses[n],
                 "modal_stiffness": (2 * math.pi * f) ** 2 * masses[n], "damping_ratio": z}
             for n, (f, z) in MODES.items()}
    return _config(tmp_path, "given", _columns(x), modes,
                   section={"mass": 1.0, "inertia": 1.0, "half_width": B_HALF})


def test_modal_masses_equal_the_integrated_span(tmp_path):
    integrated, given = _integrated(tmp_path), _given(tmp_path)
    expected = np.diag(list(_closed_form_masses().values()))
    M_int = integrated.structure.generalized_mass(M0, I0)
    M_given = given.structure.generalized_mass(1.0, 1.0)
    assert np.allclose(M_int, expected, rtol=1e-10, atol=1e-10 * expected.max())
    assert np.allclose(M_given, expected, rtol=0, atol=1e-12 * expected.max())
    for mode, (f, _) in zip(given.structure.modes, MODES.values(), strict=True):
        assert mode.frequency == pytest.approx(f, rel=1e-12)
    # the whole linear model, aerodynamics included, at a wind speed
    for v in (0.0, 35.0):
        A_int = state_matrices(ersa.build_model(integrated), v)[0]
        A_given = state_matrices(ersa.build_model(given), v)[0]
        assert np.allclose(A_int, A_given, rtol=1e-10, atol=1e-10 * np.abs(A_int).max())
    v_int = ersa.pk_critical_speed(integrated, v_range=(5.0, 150.0), tol=1e-8).v_crit
    v_given = ersa.pk_critical_speed(given, v_range=(5.0, 150.0), tol=1e-8).v_crit
    assert v_int is not None and 20.0 < v_int < 40.0  # coupled flutter, 26.94 m/s
    assert v_int == pytest.approx(v_given, rel=1e-10)


def test_torsional_mode_with_lateral_components_keeps_its_modal_mass(tmp_path):
    """TS1 moves laterally; the FE program's modal mass of TS1 already holds what moves
    with it, so ersa must not add ∫ m p² (here 71 % more)."""
    x = np.linspace(0.0, L, 41)
    mass = I0 * L / 2
    modes = {"VS1": {"frequency": 0.1}, "TS1": {"modal_mass": mass, "frequency": 0.25,
                                                "damping_ratio": 0.0}}
    columns = {"VS1.h": _sine(1, x), "TS1.alpha": _sine(1, x),
               "TS1.p": 0.7 * B_HALF * _sine(1, x)}
    config = _config(tmp_path, "lateral", columns, modes)
    M = config.structure.generalized_mass(M0, I0)
    assert M[1, 1] == mass and M[0, 1] == 0 and M[1, 0] == 0
    integrated = I0 * L / 2 + M0 * (0.7 * B_HALF) ** 2 * L / 2
    assert integrated / mass - 1 > 0.5  # what integrating would have added
    # still air: the torsional frequency is the given one, with the given mass
    A = state_matrices(ersa.build_model(config, aerodynamics=False), 0.0)[0]
    frequencies = np.sort(np.abs(np.linalg.eigvals(A).imag))[::2] / (2 * math.pi)
    assert frequencies == pytest.approx([0.1, 0.25], rel=1e-12)


def test_mass_normalised_shapes(tmp_path):
    """Shapes scaled to M = 1 kg give the same flutter speed as the integrated span."""
    integrated = _integrated(tmp_path)
    masses = _closed_form_masses()
    x = np.linspace(0.0, L, 41)
    scaled = {}
    for key, values in _columns(x).items():
        scaled[key] = values / math.sqrt(masses[key.split(".")[0]])
    modes = {n: {"frequency": f, "damping_ratio": z} for n, (f, z) in MODES.items()}
    normalised = _config(tmp_path, "unit", scaled, modes, {"mass_normalised": True})
    assert np.allclose(normalised.structure.generalized_mass(M0, I0), np.eye(3), atol=1e-15)
    v_int = ersa.pk_critical_speed(integrated, v_range=(5.0, 150.0), tol=1e-8).v_crit
    v_unit = ersa.pk_critical_speed(normalised, v_range=(5.0, 150.0), tol=1e-8).v_crit
    assert v_int is not None and v_unit == pytest.approx(v_int, rel=1e-9)


def test_exported_conventions_on_a_plate_span(tmp_path):
    """A Theodorsen plate on a span whose modes mix heave and rotation: the file as an FE
    program exports it (heave up, rotation in degrees, lateral upwind; or nose-down too),
    declared in [structure.conventions], is the same bridge; undeclared, the degrees are
    refused and with the signs alone the coupling flips and the flutter speed changes.
    Pure half-sines reproduce the plate section's flutter speed."""
    x = np.linspace(0.0, L, 41)
    native = {"V1.h": _sine(1, x), "V1.alpha": 0.002 * _sine(1, x),
              "T1.alpha": _sine(1, x), "T1.h": -0.8 * _sine(1, x),
              "T1.p": 0.3 * _sine(1, x)}
    exported = {k: v * {"h": -1.0, "alpha": 180 / math.pi, "p": -1.0}[k.split(".")[1]]
                for k, v in native.items()}
    modes = {"V1": {"frequency": 0.1, "damping_ratio": 0.0},
             "T1": {"frequency": 0.22, "damping_ratio": 0.0}}
    plate = {"model": "theodorsen"}

    def config(name, columns, extra=None):
        return _config(tmp_path, name, columns, modes, extra, aero=plate)

    reference = config("native", native)
    declared = config("declared", exported, {"conventions": {
        "h": "up", "alpha": "nose-up", "alpha_unit": "deg", "p": "upwind"}})
    # the same bridge exported nose-down: a whole mode's sign is arbitrary, but not within
    flipped = {k: -v if ".alpha" in k else v for k, v in exported.items()}
    nose_down = config("nose_down", flipped, {"conventions": {
        "h": "up", "alpha": "nose-down", "alpha_unit": "deg", "p": "upwind"}})
    assert np.allclose(nose_down.structure.shapes, reference.structure.shapes, rtol=1e-14,
                       atol=1e-15)
    # undeclared: in degrees the rotation peaks at 57 "rad", which the reader refuses; in
    # radians with the signs alone the coupling flips
    with pytest.raises(ersa.ErsaError, match="peaks at 57.3"):
        config("undeclared_deg", exported)
    signs_only = {k: v * math.pi / 180 if ".alpha" in k else v for k, v in exported.items()}
    undeclared = config("undeclared", signs_only)
    assert np.allclose(declared.structure.shapes, reference.structure.shapes, rtol=1e-14,
                       atol=1e-15)
    v_ref = ersa.pk_critical_speed(reference, v_range=(5.0, 200.0), tol=1e-8).v_crit
    v_decl = ersa.pk_critical_speed(declared, v_range=(5.0, 200.0), tol=1e-8).v_crit
    assert v_ref is not None and v_decl == pytest.approx(v_ref, rel=1e-9)  # 51.91 m/s
    v_undecl = ersa.pk_critical_speed(undeclared, v_range=(5.0, 200.0), tol=1e-8).v_crit
    assert v_undecl is None or abs(v_undecl / v_ref - 1) > 0.01
    # pure half-sines: the span is the section times L/2 (docs/span.md)
    pure = config("pure", {"V1.h": _sine(1, x), "T1.alpha": _sine(1, x)})
    section_data = {"section": {"mass": M0, "inertia": I0, "half_width": B_HALF,
                                "frequency_vertical": 0.1, "frequency_torsional": 0.22},
                    "air": {"density": RHO}, "aero": plate}
    (tmp_path / "section.toml").write_text(toml_dumps(section_data))
    section = ersa.load_config(tmp_path / "section.toml")
    v_span = ersa.pk_critical_speed(pure, v_range=(5.0, 200.0), tol=1e-8).v_crit
    v_section = ersa.pk_critical_speed(section, v_range=(5.0, 200.0), tol=1e-8).v_crit
    assert v_section is not None and v_span == pytest.approx(v_section, rel=1e-8)


def _modal_json(x: np.ndarray) -> dict:
    masses = _closed_form_masses()
    modes = []
    for name, (f, z) in MODES.items():
        entry = {"name": name, "frequency": f, "xi": z, "m": masses[name],
                 "k": (2 * math.pi * f) ** 2 * masses[name]}
        for key, values in _columns(x).items():
            mode, component = key.split(".")
            if mode == name:
                entry[component] = values.tolist()
        modes.append(entry)
    return {"x": x.tolist(), "modes": modes}


def test_modal_json_file_is_the_same_span(tmp_path):
    x = np.linspace(0.0, L, 41)
    (tmp_path / "bridge_modes.json").write_text(json.dumps(_modal_json(x)))
    data = {"section": {"mass": 1.0, "inertia": 1.0, "half_width": B_HALF},
            "structure": {"model": "modal", "span": L, "modal_file": "bridge_modes.json"},
            "air": {"density": RHO},
            "aero": {"model": "quasi-steady", "rotation_lever": 0.0, "static": STATIC}}
    (tmp_path / "json.toml").write_text(toml_dumps(data))
    from_json = ersa.load_config(tmp_path / "json.toml")
    given = _given(tmp_path)
    assert from_json.structure.names == given.structure.names
    assert np.array_equal(from_json.structure.shapes, given.structure.shapes)
    assert np.array_equal(from_json.structure.generalized_mass(1, 1),
                          given.structure.generalized_mass(1, 1))
    A_json = state_matrices(ersa.build_model(from_json), 35.0)[0]
    A_given = state_matrices(ersa.build_model(given), 35.0)[0]
    assert np.allclose(A_json, A_given, rtol=1e-12, atol=0)


def _docs_json() -> str:
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "span.md").read_text()
    return text.split("```json\n", 1)[1].split("```", 1)[0]


def _load_json_span(tmp_path, text: str):
    (tmp_path / "bridge_modes.json").write_text(text)
    data = {"section": {"mass": 17800.0, "inertia": 2.10e6, "half_width": 15.5},
            "structure": {"model": "modal", "span": 1624.0, "modal_file": "bridge_modes.json"},
            "aero": {"model": "theodorsen"}}
    (tmp_path / "span.toml").write_text(toml_dumps(data))
    return ersa.load_config(tmp_path / "span.toml")


def test_worked_modal_json_example_of_the_docs(tmp_path):
    structure = _load_json_span(tmp_path, _docs_json()).structure
    assert structure.names == ("VS1", "TS1")
    ts1 = structure.modes[1]
    assert ts1.frequency == pytest.approx(math.sqrt(2.4267e9 / 1.7052e9) / (2 * math.pi))
    assert round(ts1.frequency, 4) == 0.1899 and ts1.damping_ratio == 0.005
    M = structure.generalized_mass(17800.0, 2.10e6)
    assert M[1, 1] == 1.7052e9 and M[0, 0] == 1.4454e7  # given, not integrated
    assert structure.shapes[2, 2, 1] == 5.0  # p of TS1 at midspan


@pytest.mark.parametrize("change, words", [
    (lambda d: d["modes"][1].update(alpha=[0.0, 1.0, 0.0, 0.0]),
     ("modes[1].alpha", "shape 5")),
    (lambda d: d["modes"][0].update(name="TS1"), ("modes[1].name", "unique")),
    (lambda d: d.update(x=[0.0, 406.0, 400.0, 1218.0, 1624.0]), ("x[2]", "increase")),
    (lambda d: d["modes"][1].update(m=-1.0), ("modes[1].modal_mass", "positive")),
    (lambda d: d["modes"][0].pop("frequency"), ("modes[0].frequency", "missing")),
    (lambda d: d["modes"][0].update(colour="red"), ("modes[0].colour", "unknown key")),
    (lambda d: d.update(x=[0.0, 1624.0]), ("modes[0].h", "shape 2")),
    (lambda d: d.pop("modes"), ("modes", "missing")),
])
def test_bad_modal_json_is_one_line_naming_file_and_key(tmp_path, change, words):
    data = json.loads(_docs_json())
    change(data)
    with pytest.raises(ersa.ErsaError) as info:
        _load_json_span(tmp_path, json.dumps(data))
    text = str(info.value)
    assert "\n" not in text and "bridge_modes.json" in text
    for word in words:
        assert word in text, text


def test_modal_json_that_is_not_json(tmp_path):
    with pytest.raises(ersa.ErsaError) as info:
        _load_json_span(tmp_path, "{not json")
    assert "bridge_modes.json" in str(info.value) and "not a JSON" in str(info.value)


def _modal_sines(doc: dict, b: float, waves: int = 8):
    """Per component (h/b, α, p/b), each mode's amplitudes of sin(nπx/L), n = 1 … waves,
    by least squares on the file's stations (exact for shapes made of sines), (3, n, waves)."""
    x = np.asarray(doc["x"], dtype=float)
    basis = np.sin(np.pi * np.outer(x / x[-1], np.arange(1, waves + 1)))
    amp = np.zeros((3, len(doc["modes"]), waves))
    for j, mode in enumerate(doc["modes"]):
        for c, (key, scale) in enumerate((("h", 1 / b), ("alpha", 1.0), ("p", 1 / b))):
            if key in mode:
                amp[c, j] = np.linalg.lstsq(basis, scale * np.asarray(mode[key]),
                                            rcond=None)[0]
    return amp


def _independent_modal_pk(path_json, rho: float, b: float, c_d: float, c_d_slope: float,
                          v_max: float, v_step: float = 1.0, drop: tuple[str, ...] = ()
                          ) -> tuple[float, str]:
    """Flutter speed [m/s] and mode of a span of sine modes by a modal p-k in plain numpy
    (no ersa): generalised masses as given, strip integrals in closed form
    (∫ sin_m sin_n dx = L/2 δ_mn), Theodorsen's closed form for lift and moment,
    quasi-steady drag (Q_pp = −i (2/π) C_D k, Q_pα = C_D'/π, docs/span.md), the classic
    real p-k form (the damping part of Q divided by ω; equal to ersa's complex form where
    Re p = 0). Each mode is followed from still air speed by speed by the eigenvector of
    largest MAC with its own at the speed before (not the nearest eigenvalue), so close
    pairs cannot merge; the first zero crossing of a mode's damping is refined by brentq
    on that mode continued from the bracket's lower speed."""
    from independent import theodorsen_transfer
    from scipy.optimize import brentq

    doc = json.loads(path_json.read_text())
    keep = [j for j, m in enumerate(doc["modes"]) if m["name"] not in drop]
    doc = {"x": doc["x"], "modes": [doc["modes"][j] for j in keep]}
    modes = doc["modes"]
    n = len(modes)
    span = float(doc["x"][-1])
    amp = _modal_sines(doc, b)
    S = span / 2 * np.einsum("ajw,ciw->acji", amp, amp)  # S[a, c] = ∫ φs_a φs_cᵀ
    mass = np.array([m["modal_mass"] for m in modes], dtype=float)
    omega = 2 * np.pi * np.array([m["frequency"] for m in modes])
    zeta = np.array([m["damping_ratio"] for m in modes])
    plate = theodorsen_transfer()

    def Q3(k):
        q = np.zeros((3, 3), dtype=complex)
        q[:2, :2] = plate(k)
        q[2, 2] = -1j * (2 / np.pi) * c_d * k
        q[2, 1] = c_d_slope / np.pi
        return q

    def eigen(v, w):
        A = np.pi * rho * v**2 * b**2 * np.einsum("ac,acij->ij", Q3(w * b / v), S)
        system = np.block([[np.zeros((n, n)), np.eye(n)],
                           [-(np.diag(mass * omega**2) - A.real) / mass[:, None],
                            -(np.diag(2 * zeta * omega * mass) - A.imag / w) / mass[:, None]]])
        values, vectors = np.linalg.eig(system)
        up = values.imag > 0
        shapes = vectors[:n, up]
        return values[up], shapes / np.linalg.norm(shapes, axis=0)

    def follow(v, p, shape):
        """One mode at v from its root p and shape at the speed before."""
        for i in range(500):
            values, shapes = eigen(v, abs(p.imag))
            mac = np.abs(shape.conj() @ shapes) ** 2
            j = int(np.argmax(mac - 1e-6 * np.abs(values - p)))
            if abs(values[j] - p) < 1e-11 * abs(p):
                return values[j], shapes[:, j]
            # relaxed after 50 steps: the iteration of a heavily damped mode oscillates
            p = values[j] if i < 50 else 0.5 * (p + values[j])
        raise AssertionError("the independent p-k did not converge")

    values, shapes = eigen(1e-3, 1.0)  # still air (no aerodynamic force at 1 mm/s)
    order = np.argsort(values.imag)
    state = [(values[i], shapes[:, i]) for i in order]
    origin = [modes[int(np.argmax(np.abs(shapes[:, i])))]["name"] for i in order]
    v_prev = 1e-3
    for v in np.arange(v_step, v_max + v_step / 2, v_step):
        new = [follow(v, p, shape) for p, shape in state]
        grows = [j for j, (p, _) in enumerate(new) if p.real > 0]
        if grows:
            j = grows[0]
            p0, shape0 = state[j]
            v_crit = brentq(lambda u, p0=p0, shape0=shape0: follow(u, p0, shape0)[0].real,
                            v_prev, v, xtol=1e-9)
            return v_crit, origin[j]  # the still-air mode the branch started from
        state, v_prev = new, v
    raise AssertionError("no flutter below v_max")


def _fe_bridge():
    from pathlib import Path

    return Path(__file__).parents[1] / "examples"


def test_full_bridge_example_against_an_independent_modal_pk():
    """examples/fe_bridge.toml (12 modes as an FE program exports them, with modal masses
    in a JSON file, three close pairs 2 % apart, TS1 moving laterally, LS1 twisting,
    lift/moment in the PoliMi notation and drag on another grid): ersa's p-k equals a
    numpy modal p-k with eigenvector tracking on the plate's closed form; the tables were
    sampled from it, so the difference is their interpolation in V*."""
    root = _fe_bridge()
    config = ersa.load_config(root / "fe_bridge.toml")
    assert config.structure.n_modes == 12
    assert config.structure.generalized_mass(1, 1)[6, 6] == 1056000000  # TS1 as given
    expected, mode = _independent_modal_pk(root / "fe_bridge_modes.json", 1.25, 12.0, 0.6,
                                           0.25, 100.0)
    assert mode == "TS1"  # the torsional branch, coupled with VS1
    pk = ersa.pk_critical_speed(config, v_range=(1.0, 100.0), tol=1e-6)
    assert pk.kind == "flutter" and pk.v_crit == pytest.approx(expected, rel=2e-4)
    assert not [w for w in pk.warnings if "together" in w]  # the pairs never merged
    ss = ersa.critical_speed(ersa.build_model(config), (1.0, 100.0), tol=1e-6)
    assert ss.kind == "flutter" and ss.v_crit == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("partners", [("VA1", "VS3", "VA3"), ("VS3",)])
def test_full_bridge_without_pair_partners_against_the_independent_pk(partners):
    """Removing one mode of each close pair (``--modes``), or only the flutter mode's
    partner VS3, ersa's p-k still equals the independent one."""
    root = _fe_bridge()
    config = ersa.load_config(root / "fe_bridge.toml")
    names = [m for m in config.structure.names if m not in partners]
    config = dataclasses.replace(config, structure=config.structure.select(names))
    expected, _ = _independent_modal_pk(root / "fe_bridge_modes.json", 1.25, 12.0, 0.6,
                                        0.25, 150.0, drop=partners)
    pk = ersa.pk_critical_speed(config, v_range=(1.0, 150.0), tol=1e-6)
    assert pk.v_crit == pytest.approx(expected, rel=2e-4)
