"""The documentation's figures (tests/golden.toml): their sources, and where the docs print them.

Every figure of the golden file names its source ([source] tables): the paper, a closed
form, an independent solver, or "pin" (ersa's own output today). This file checks the
figures of the first three kinds against that source: the independent ones with
tests/independent.py (plain numpy and scipy, equations typed from the paper, the classic
flutter determinant), so that ersa == golden (the tests beside each section) and
golden == source (here). It also checks that each figure is printed by the documentation in
its sentence or table cell ([quoted]), so that a changed figure fails there.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import independent
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import ersa
from ersa.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = str(ersa.example_path())
KINDS = ("paper", "closed form", "independent", "pin")
META = ("source", "quoted")

# The paper's own numbers (paper.md), typed here from the paper, not from ersa.paper.
PAPER_V_UNCONTROLLED = 39.1                             # m/s, Section 4
PAPER_TABLE1 = {"alpha0": [0.0035, 0.0175, 0.0349, 0.0873, 0.1745],
                "v_crit": [53.9, 52.6, 50.2, 43.2, 41.8]}   # rad, m/s
PAPER_R = [0.2021, 0.5840]                               # Eq. (25)
PAPER_J = {"era": (5.07e4, 0.18e4, 4039.0, 1.41), "rmd": (7.21e5, 1.89e4, 10980.0, 3.76)}
PAPER_MASS_T = {"era": 144.54, "rmd": 289.1}            # Section 5, generalised masses
PAPER_MOTORS = {"era": 3, "rmd": 16}                     # at gears 80:1 and 40:1
SPAN, DURATION = 1624.0, 300.0                           # m, s (Section 5, Table 2)
MOTOR_TORQUE, MOTOR_RPM = 3.2 * 4547.0, 1491.0           # ABB M3BP 400 LKC [N m, rpm]


def run_json(capsys, *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def leaves(node, path: str = ""):
    """(dotted path, value) of every figure; lists are one figure per key."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from leaves(value, f"{path}.{key}" if path else key)
    else:
        yield path, node


def figures(golden: dict) -> dict:
    return dict(leaves({k: v for k, v in golden.items() if k not in META}))


def sources(golden: dict) -> dict:
    return dict(leaves(golden["source"]))


def count(value) -> int:
    return len(value) if isinstance(value, list) else 1


# ------------------------------------------------------------------ bookkeeping


def test_every_golden_figure_names_its_source(golden):
    figs, srcs = figures(golden), sources(golden)
    assert set(srcs) == set(figs), (
        f"figures without a source: {sorted(set(figs) - set(srcs))}; "
        f"sources of no figure: {sorted(set(srcs) - set(figs))}")
    bad = {p: s for p, s in srcs.items() if not s.startswith(KINDS)}
    assert not bad, f"a source starts with one of {KINDS}: {bad}"
    by_kind = {kind: sum(count(figs[p]) for p, s in srcs.items() if s.startswith(kind))
               for kind in KINDS}
    assert sum(by_kind.values()) == sum(count(v) for v in figs.values())


def _phrase(template: str, own, golden: dict) -> str:
    own = own if isinstance(own, list) else [own]
    figs = figures(golden)

    def fill(match: re.Match) -> str:
        name, index = match.group(1), match.group(2)
        if name.isdigit():
            return str(own[int(name)])
        value = figs[name]
        return str(value[int(index)] if index is not None else value)
    return re.sub(r"\{([\w.]+)(?:\[(\d+)\])?\}", fill, template)


def _normalised(text: str) -> str:
    return " ".join(text.replace("\u2212", "-").split())


def test_the_documentation_quotes_every_golden_figure_in_its_context(golden):
    """Each figure in the sentence or table cell that prints it ([quoted]): a figure that
    changes in the docs, or here, fails, however often its digits occur elsewhere."""
    docs = _normalised("\n".join(p.read_text() for p in
                                 [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]))
    figs, quoted = figures(golden), golden["quoted"]
    assert set(quoted) == set(figs), f"figures no quote names: {sorted(set(figs) - set(quoted))}"
    missing = {}
    for path, template in quoted.items():
        phrase = _normalised(_phrase(template, figs[path], golden))
        own = figs[path] if isinstance(figs[path], list) else [figs[path]]
        assert all(str(v) in phrase for v in own), f"[quoted] {path} does not quote its figure"
        if phrase not in docs:
            missing[path] = phrase
    assert not missing, f"figures the documentation does not print in context: {missing}"


def test_the_context_check_fails_on_a_changed_figure(golden):
    """The check above is not vacuous: 17 / 18 / 17 with one digit moved is not printed."""
    docs = _normalised((ROOT / "docs" / "cli.md").read_text())
    template = golden["quoted"]["table2.j10_rmd_over_era"]
    assert _normalised(_phrase(template, ["17", "18", "17"], golden)) in docs
    assert _normalised(_phrase(template, ["17", "19", "17"], golden)) not in docs


# ------------------------------------------------------------------ independent solver

@pytest.fixture(scope="module")
def independent_speeds() -> dict:
    """(v [m/s], f [Hz]) of the flutter determinant per damper, on Eq. (25)."""
    return independent.example_flutter_speeds()


@pytest.mark.parametrize("damper", list(independent.GUESSES))
def test_critical_speeds_of_the_independent_flutter_determinant(damper, independent_speeds,
                                                                 golden, printed):
    v, f = independent_speeds[damper]
    printed(v, golden["linear_critical_speed"][damper], f"determinant v_crit of {damper}")
    printed(v, golden["pk_critical_speed"][damper], f"determinant p-k v_crit of {damper}")
    assert 0.1 < f < 0.2  # a coupled flutter between f_h = 0.1 and f_alpha = 0.19 Hz


def test_the_paper_quotes_the_independent_critical_speeds(independent_speeds):
    """The paper's own figures at the paper's precision (0.1 m/s, one printed digit):
    uncontrolled 39.1 (Section 4), ERA 53.9 (Table 1 at the smallest amplitude). RMD and
    MEMD meet J1 = 27.2 % (49.7 m/s) within 0.3 m/s: the paper's J1 is a Table 2 figure
    from its own simulations, and docs/theory.md §10 records the 0.6 %."""
    assert round(independent_speeds["none"][0], 1) == PAPER_V_UNCONTROLLED
    assert round(independent_speeds["era"][0], 1) == PAPER_TABLE1["v_crit"][0]
    for damper in ("rmd", "memd"):
        assert independent_speeds[damper][0] == pytest.approx(1.272 * PAPER_V_UNCONTROLLED,
                                                              abs=0.3)


def test_j1_of_the_independent_critical_speeds(independent_speeds, golden, printed):
    v_uc = independent_speeds["none"][0]
    for damper in ("rmd", "memd"):
        printed(100 * (independent_speeds[damper][0] / v_uc - 1),
                golden["table2"]["j1"][damper], f"J1 of {damper} [%]")


def test_pk_on_the_derivative_table_by_the_independent_determinant(golden, printed):
    data = independent.example()
    v, _ = independent.flutter_speed(data, independent.table_transfer(), guess=(39.0, 1.0))
    printed(v, golden["pk_on_derivatives"]["none"], "determinant on the CSV's spline")


def test_calibration_by_the_independent_determinant(golden, printed):
    data = independent.example()
    f = independent.calibrate_torsional_frequency(
        data, independent.rfa_transfer(data["aero"]), PAPER_V_UNCONTROLLED)
    printed(f, golden["calibrate"]["frequency_torsional"], "f_alpha for 39.1 m/s")


def test_lmi_design_figures_of_its_printed_gains(golden, printed):
    """Given the design's gains (a pin): its critical speed by the flutter determinant,
    the least decay of the frozen blended law at ρ = 0 and the certified range ρ0, both on
    the normalised model typed from docs/theory.md §7 (tests/independent.py)."""
    lmi = golden["lmi"]
    K1, K2 = ([float(x) for x in lmi[k]] for k in ("K1", "K2"))
    data = independent.example()
    v, _ = independent.flutter_speed(data, independent.rfa_transfer(data["aero"]), "era",
                                     (55.0, 0.8), gains=(K1, K2))
    printed(v, lmi["v_crit_linear"], "determinant v_crit of the LMI design")
    def decay(rho: float) -> float:
        return -np.linalg.eigvals(independent.normalised_closed_loop(data, K1, K2, rho)).real.max()
    # the least decay over ρ lies at ρ = −0.009, next to ρ = 0 where u barely acts
    least = minimize_scalar(decay, bounds=(-1.0, 1.0), method="bounded",
                            options={"xatol": 1e-9})
    assert abs(least.x) < 0.01 and least.fun <= min(decay(r) for r in np.linspace(-1, 1, 201))
    printed(least.fun, lmi["least_decay"], "least decay")
    printed(decay(0.0), lmi["least_decay"], "decay at rho = 0")
    # ρ0: one Lyapunov function per side on 9 points of [ρ0, 1] and of [−1, −ρ0]. ersa
    # prints the provable end of a bisection bracket 0.02 wide, so the figure must be
    # provable and 0.02 below it not (the switch lies at 0.267 with these gains)
    rho0 = float(lmi["certified_range"])

    def provable(start: float) -> bool:
        return all(independent.common_lyapunov_exists(
            [independent.normalised_closed_loop(data, K1, K2, r)
             for r in side * np.linspace(start, 1.0, 9)]) for side in (1.0, -1.0))
    assert provable(rho0) and not provable(rho0 - 0.02)


def test_pk_sensitivities_by_the_independent_determinant(golden, printed):
    """∂v_crit/∂ε of the bare deck when one Scanlan derivative is scaled by (1 + ε), by
    central differences of the flutter determinant on Eq. (25), the function the CSV
    was sampled from (ersa's p-k interpolates the 15 samples; the two agree to the
    printed 0.1 m/s)."""
    data = independent.example()
    exact = independent.rfa_transfer(data["aero"])
    element = {"hh": (0, 0), "ha": (0, 1), "ah": (1, 0), "aa": (1, 1)}

    def scaled(name: str, factor: float):
        (m, n), part = element[independent.SCANLAN[name][0]], independent.SCANLAN[name][1]

        def Q(k: float) -> np.ndarray:
            q = exact(k).copy()
            re, im = q[m, n].real, q[m, n].imag
            q[m, n] = re * factor + 1j * im if part == "re" else re + 1j * im * factor
            return q
        return Q
    step = 1e-3
    for name, text in golden["robustness"]["none_pk_sensitivities"].items():
        v = [independent.flutter_speed(data, scaled(name, 1 + sign * step), guess=(39.0, 1.0))[0]
             for sign in (1, -1)]
        printed((v[0] - v[1]) / (2 * step), text, f"dv/d{name}* [m/s]")


def bracketed_by_time_integration(speeds, gains=None, margin: float = 0.25) -> None:
    """Each boundary speed of Table 1's amplitudes lies between a free vibration that
    decays ``margin`` [m/s] below it and one that grows ``margin`` above it: the RK4 of
    tests/independent.py (Eqs. 8–12 with the RFA's lag states; 150 s at dt = 0.04 s, the
    ten runs side by side). Growth is the largest |α| of the last quarter of the run over
    that of the second quarter (past the start's transient between the modes)."""
    data = independent.example()
    amplitudes = np.repeat(PAPER_TABLE1["alpha0"], 2)
    trial = np.array([v + s for v in speeds for s in (-margin, margin)])
    t, alpha = independent.era_free_vibration(data, trial, amplitudes, duration=150.0,
                                              dt=0.04, gains=gains)
    quarter = t.size // 4
    late, early = (np.abs(alpha[:, -quarter:]).max(1),
                   np.abs(alpha[:, quarter:2 * quarter]).max(1))
    growth = np.where(np.isinf(early), np.inf, late / early)  # inf: it overflowed early
    decays, grows = growth[0::2], growth[1::2]
    assert np.all(decays < 1) and np.all(grows > 1), (
        f"at {trial.tolist()} m/s the independent RK4 gives growth {growth.round(3).tolist()}")


def test_table1_is_bracketed_by_an_independent_time_integration(golden):
    """Table 1 with the paper's K1, K2 to ±0.25 m/s (its 0.01 digits are the midpoints of
    ersa's 0.1 m/s bisection brackets: a pin)."""
    bracketed_by_time_integration([float(v) for v in golden["table1"]["v_crit"]])


@pytest.mark.slow
def test_lmi_boundary_is_bracketed_by_an_independent_time_integration(golden):
    """The LMI design's boundary at Table 1's amplitudes, with its printed gains."""
    lmi = golden["lmi"]
    bracketed_by_time_integration([float(v) for v in lmi["boundary"]],
                                  gains=([float(x) for x in lmi["K1"]],
                                         [float(x) for x in lmi["K2"]]))


# ------------------------------------------------------------------ paper and closed forms


def test_table1_and_the_fit_against_the_paper(golden):
    assert golden["table1"]["alpha0"] == PAPER_TABLE1["alpha0"]
    assert [float(x) for x in golden["fit"]["great_belt_lags"]] == PAPER_R
    # the 2-decimal boundary is a pin; the paper's Table 1 is met within 0.4 m/s (0.9 %):
    # the paper raised v "gradually" to a limit cycle, ersa bisects an RK4 run's growth
    np.testing.assert_allclose([float(x) for x in golden["table1"]["v_crit"]],
                               PAPER_TABLE1["v_crit"], atol=0.4)


def test_fit_figures(capsys, golden, printed):
    """Theodorsen's plate: the fitted RFA's error measured independently, against C(k)
    from scipy.special's Hankel functions on the fit's 40 points (v_red 2-20, log-spaced),
    per element max_k |Q̂ − Q| / max_k |Q| (docs/cli.md); the example's derivatives are
    in tests/test_rfa.py."""
    fit = run_json(capsys, "fit-rfa", "--theodorsen")
    printed(100 * fit["max_rel_error"], golden["fit"]["theodorsen_max_rel_error_percent"],
            "fit error of Theodorsen's plate [%] (ersa)")
    rfa = independent.rfa_transfer({**fit, "R": fit["lags"]})
    plate = independent.theodorsen_transfer()
    k = np.pi / np.geomspace(20.0, 2.0, 40)
    error = np.array([rfa(x) - plate(x) for x in k])
    scale = np.array([plate(x) for x in k])
    worst = (np.abs(error).max(axis=0) / np.abs(scale).max(axis=0)).max()
    printed(100 * worst, golden["fit"]["theodorsen_max_rel_error_percent"],
            "fit error of Theodorsen's plate [%] (independent)")


def device(capsys, damper: str, *extra: str) -> dict:
    j9, j10, j11, j12 = (f"{x:g}" for x in PAPER_J[damper])
    return run_json(capsys, "design-device", EXAMPLE, "--damper", damper, "--span",
                    f"{SPAN:g}", "--j9", j9, "--j10", j10, "--j11", j11, "--j12", j12, *extra)


def closed_form_device(damper: str, mass_per_length: float, gear: float | None) -> dict:
    """Section 5 of the paper: a half-sine torsional mode over L, so a generalised
    quantity is the per-length value × L/2; mean power J9 / T × L/2, peak power J10 × L/2;
    the gear the largest the motor's top speed allows at J12; motors to carry J11 × L/2."""
    j9, j10, j11, j12 = PAPER_J[damper]
    half = SPAN / 2
    gear = gear or math.floor(MOTOR_RPM * 2 * math.pi / 60 / j12)
    return {"mass_t": mass_per_length * half / 1e3, "mean_power_MW": j9 / DURATION * half / 1e6,
            "peak_power_MW": j10 * half / 1e6, "gear": gear,
            "motors": math.ceil(j11 * half / (gear * MOTOR_TORQUE))}


def test_preliminary_design_figures(capsys, golden, printed):
    data = independent.example()["dampers"]
    # the ERA has two arms of m_c each: the paper's 144.54 t is one arm's 178 kg/m × L/2
    mass = {"era": data["era"]["mass"], "rmd": data["rmd"]["mass"]}
    for damper, gear in (("era", 80), ("rmd", 40)):
        want = golden["device"][f"{damper}_paper"]
        expected = closed_form_device(damper, mass[damper], gear)
        got = device(capsys, damper, "--gear", str(gear))
        for key in ("mass_t", "mean_power_MW", "peak_power_MW"):
            printed(expected[key], want[key], f"{damper} {key} (closed form)")
        printed(got["mass_kg"] / 1e3, want["mass_t"], f"{damper} generalised mass [t]")
        printed(got["mean_power_W"] / 1e6, want["mean_power_MW"], f"{damper} mean power [MW]")
        printed(got["peak_power_W"] / 1e6, want["peak_power_MW"], f"{damper} peak power [MW]")
        assert float(want["mass_t"]) == PAPER_MASS_T[damper]
        assert want["motors"] == expected["motors"] == PAPER_MOTORS[damper]
        assert got["motors_per_actuator"] == want["motors"]
    default = golden["device"]["default_gear"]
    for damper in ("era", "rmd"):
        expected = closed_form_device(damper, mass[damper], None)
        want = (default[f"{damper}_gear"], default[f"{damper}_motors"])
        assert (expected["gear"], expected["motors"]) == want
        got = device(capsys, damper)
        assert (got["gear"], got["motors_per_actuator"]) == want
