"""ersa design with its defaults on a bridge that is not in the repository (issue 20).

m 14.5 t/m, I 1.1e6 kg m²/m, B 26 m, f 0.14 / 0.33 Hz, ζ 0.5 %, Theodorsen's plate; ERA
145 kg/m per arm at e = 11 m, RMD, MEMD and the example's active mass damper loaded through
[plugins]. The flutter and divergence speeds are computed here, independently of ersa,
from Theodorsen's flutter determinant (scipy.special's Hankel functions), and the designs'
closed loops are checked here by numpy's eigenvalues and by ``ersa flutter --controller``.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from independent import first_flutter_crossing
from scipy.special import hankel2

import ersa
from ersa.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE = EXAMPLES / "other_bridge.toml"  # the worked example of docs/design.md
with EXAMPLE.open("rb") as _file:  # the numbers the determinant below is written on
    _DATA = tomllib.load(_file)
RHO_AIR = _DATA["air"]["density"]
SECTION = _DATA["section"]
DAMPERS = _DATA["dampers"]


@pytest.fixture(scope="module")
def bridge() -> Path:
    return EXAMPLE


def theodorsen(k: float) -> complex:
    """C(k) = H1(k) / (H1(k) + i H0(k)), Hankel functions of the second kind."""
    h1, h0 = hankel2(1, k), hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def flutter_speed(heave_mass: float) -> float:
    """Flutter speed [m/s] of the plate on springs (pitch axis at mid-chord) from the
    flutter determinant, with viscous structural damping: the quartic in ω at each k."""
    s = SECTION
    b, m, inertia = s["half_width"], heave_mass, s["inertia"]
    w_h, w_a = 2 * math.pi * s["frequency_vertical"], 2 * math.pi * s["frequency_torsional"]
    c_h, c_a = 2 * m * s["damping_ratio_vertical"] * w_h, \
        2 * inertia * s["damping_ratio_torsional"] * w_a
    q = math.pi * RHO_AIR * b**2

    def roots(k: float) -> np.ndarray:
        C = theodorsen(k)
        # polynomial coefficients in ω (highest first) of the four entries
        a = [-m + q * (-1 + 2j * C / k), 1j * c_h, m * w_h**2]
        bb = [q * b * (1j / k + 2 * C / k**2 + 1j * C / k), 0, 0]
        c = [-q * b * 1j * C / k, 0, 0]
        d = [-inertia - q * b**2 * (1 / 8 - 0.5j / k + C / k**2 + 0.5j * C / k),
             1j * c_a, inertia * w_a**2]
        det = np.polysub(np.polymul(a, d), np.polymul(bb, c))
        r = np.roots(det)
        return r[r.real > 0]

    return first_flutter_crossing(roots, b)


def divergence_speed() -> float:
    """U_D² = k_α / (π ρ b²): the plate's quasi-steady moment slope about mid-chord."""
    k_alpha = SECTION["inertia"] * (2 * math.pi * SECTION["frequency_torsional"]) ** 2
    return math.sqrt(k_alpha / (math.pi * RHO_AIR * SECTION["half_width"] ** 2))


def test_the_independent_determinant_reproduces_the_issue_figures():
    """The issue's bare flutter 70.7 m/s and divergence 84.4 m/s, from the determinant."""
    assert flutter_speed(SECTION["mass"]) == pytest.approx(70.7, abs=0.1)
    assert divergence_speed() == pytest.approx(84.4, abs=0.1)


@pytest.mark.parametrize("damper", ["era", "rmd", "amd"])
def test_default_target_is_the_divergence_bound_for_reaction_dampers(bridge, damper):
    """min(1.25 v_bare, 0.95 v_div) for dampers that hold no static rotation (ERA's arms,
    RMD's rotor, a spring-mounted mass pushed against the deck), and the bound is named."""
    from ersa.design import DesignSettings
    from ersa.design.api import acts_on_divergence, default_target

    config = ersa.load_config(bridge)
    passive = config.damper(damper)
    expected = min(1.25 * flutter_speed(SECTION["mass"]), 0.95 * divergence_speed())
    target, bound = default_target(config, passive, DesignSettings())
    assert not acts_on_divergence(config, passive)
    assert target == pytest.approx(expected, rel=0.005)
    assert "static divergence" in bound


def test_default_target_of_a_damper_that_holds_a_rotation_is_the_flutter_bound(bridge):
    """MEMD's moved mass shifts its weight and holds a static rotation: no divergence bound;
    1.25 × the uncontrolled critical speed (the MEMD's mass adds to the heave mass)."""
    from ersa.design import DesignSettings
    from ersa.design.api import acts_on_divergence, default_target

    config = ersa.load_config(bridge)
    memd = config.damper("memd")
    assert acts_on_divergence(config, memd)
    target, bound = default_target(config, memd, DesignSettings())
    expected = 1.25 * flutter_speed(SECTION["mass"] + DAMPERS["memd"]["mass"])
    assert target == pytest.approx(expected, rel=0.005)
    assert "critical speed" in bound and "divergence" not in bound


def _closed_loop_abscissa(models, controller) -> float:
    """Largest real part of eig(A + B_u K C) over the design models (numpy, here)."""
    worst = -math.inf
    for model in models:
        K = np.array(controller.gain if hasattr(controller, "gain") else
                     (controller.gain_high if (model.vertex or 1.0) > 0 else controller.gain_low))
        cols = [controller.measurements.index(n) for n in model.measurement_names]
        A_cl = model.A + model.B_u @ K[:, cols] @ model.C_meas
        worst = max(worst, float(np.max(np.linalg.eigvals(A_cl).real)))
    return worst


@pytest.mark.parametrize("damper, target", [
    ("era", None),
    *(pytest.param(d, t, marks=pytest.mark.slow)
      for d, t in (("rmd", None), ("memd", None), ("amd", None), ("era", 1.15 * 70.67)))])
def test_defaults_design_a_stable_loop_on_the_issue_bridge(bridge, tmp_path, capsys, damper,
                                                           target):
    out = tmp_path / "controller.toml"
    args = ["design", str(bridge), "--damper", damper, "--no-verify", "--json", "--out",
            str(out)] + ([] if target is None else ["--target-speed", f"{target:g}"])
    assert main(args) == 0, capsys.readouterr().err
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert "cvxpy" not in captured.err and "inaccurate" not in captured.err.lower()
    speeds = data["critical_speed"]
    if target is None:  # the bound used is said, in the progress lines and in --json
        assert speeds["target_bound"] in captured.err
    from ersa.design import design_models

    # the controller file, read back, stabilises every design model (eigenvalues by numpy)
    config = ersa.load_config(bridge)
    controller = ersa.load_controller(out)
    models = design_models(config, damper, speeds=[0.5 * speeds["target"],
                                                   0.75 * speeds["target"], speeds["target"]])
    assert len(models) == (6 if damper == "era" else 3)
    assert _closed_loop_abscissa(models, controller) < 0
    # and the flutter analysis of the command line finds no instability below the target
    gammas = ["0", str(math.pi)] if damper == "era" else [None]
    for gamma in gammas:
        flutter = ["flutter", str(bridge), "--damper", damper, "--controller", str(out),
                   "--v-range", "1", "150", "--json"] + ([] if gamma is None else
                                                         ["--gamma", gamma])
        assert main(flutter) == 0
        v_crit = json.loads(capsys.readouterr().out)["v_crit"]
        assert v_crit is None or v_crit >= speeds["target"], (damper, gamma, v_crit)


def test_a_mode_the_damper_cannot_reach_is_proven_infeasible(bridge):
    """A mass damper at the deck's centre (lever arm 0) pushes heave only; in still air the
    torsion (no static unbalance) is uncoupled from heave, so its 0.5 % damping cannot be
    raised to 2 % by any feedback: a PBH certificate, reported as a node of the mode."""
    import dataclasses

    from ersa.design import DesignSettings, design_models, requirements
    from ersa.design.lmi import unreached_mode
    from ersa.errors import SynthesisInfeasible

    config = ersa.load_config(bridge)
    central = dataclasses.replace(config.damper("amd"), lever_arm=0.0, controller=None)
    models = design_models(config, central, speeds=[None])
    req = requirements(DesignSettings(min_damping=0.02), central, config.section)
    with pytest.raises(SynthesisInfeasible) as info:
        unreached_mode(models, req)
    assert info.value.proven and "node of the mode" in str(info.value)
    assert f"{SECTION['frequency_torsional']:.2f}" in str(info.value)  # the torsion, 0.33 Hz
    assert str(info.value).startswith("design infeasible")
    # with the lever arm of the example the same request is not refused by the certificate
    models = design_models(config, "amd", speeds=[None])
    unreached_mode(models, requirements(DesignSettings(min_damping=0.02),
                                        config.damper("amd"), config.section))


def test_an_inaccurate_solution_is_never_a_solution():
    """The one feasibility rule of both LMI paths."""
    from ersa.lmi import FEASIBLE
    from ersa.numerics import solved

    assert FEASIBLE == ("optimal",)
    assert not solved("optimal_inaccurate") and solved("optimal")


def test_design_lmi_is_the_eq12_preset_of_ersa_design(capfd):
    """Pins the alias: design-lmi's gains are those of ersa design --structure eq12 with the
    requirements converted (σ/τ, u_max · k_α J_c/J, r/β_c), and it says it is deprecated."""
    example = str(ersa.example_path())
    assert main(["design-lmi", example, "--damper", "era", "--no-boundary", "--json"]) == 0
    out, err = capfd.readouterr()
    old = json.loads(out)
    assert "deprecated" in err and "--structure eq12" in err
    command = err[err.index("`ersa design ") + 1:].split("`")[0].split()[1:]
    assert main(command + ["--no-verify", "--json"]) == 0
    new = json.loads(capfd.readouterr()[0])
    assert new["controller"]["K1"] == pytest.approx(old["K1"], rel=1e-4)
    assert new["controller"]["K2"] == pytest.approx(old["K2"], rel=1e-4)


def test_the_worked_example_of_docs_design(tmp_path, capsys):
    """docs/design.md's worked example: ``ersa design examples/other_bridge.toml --damper
    amd --target-speed 81.3 --method lmi`` (certified). Checked here, not by the certificate:
    numpy's poles of every design model meet the 2 % damping and 0.02 1/s decay; the free
    response from the box α(0) = ±α0 the design certifies, marched here by the exact
    exponential, keeps |F| within the 5 kN/m limit (the certificate bounds that peak from
    above); and
    ``ersa flutter --controller`` finds the static divergence speed of the closed form
    U_D = sqrt(k_α / (π ρ b²)) = 84.4 m/s, which a damper pushing against the deck cannot
    raise, above the target."""
    from scipy import linalg

    from ersa.design import design_models

    out = tmp_path / "amd.toml"
    assert main(["design", str(EXAMPLE), "--damper", "amd", "--target-speed", "81.3",
                 "--method", "lmi", "--no-verify", "--json", "--out", str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    # 5 kN/m is not certified on the whole default box |α| <= 0.0349 rad (u = K x0 alone
    # exceeds it there): the design says which smaller box it certifies, and holds there
    alpha0 = data["requirements"]["initial_state_box"][0]["alpha"]
    assert 0 < alpha0 <= 0.0349
    config = ersa.load_config(EXAMPLE)
    controller = ersa.load_controller(out)
    K = np.array(controller.gain)
    limit = DAMPERS["amd"]["force_limit"]
    for model in design_models(config, "amd", speeds=[40.65, 60.975, 81.3]):
        Kx = K[:, [controller.measurements.index(n) for n in model.measurement_names]] \
            @ model.C_meas
        A_cl = model.A + model.B_u @ Kx
        lam = np.linalg.eigvals(A_cl)
        assert np.max(lam.real) <= -0.02 * (1 - 1e-6)
        assert np.min(-lam.real / np.abs(lam)) >= 0.02 * (1 - 1e-6)
        step, peak = linalg.expm(A_cl * 0.01), 0.0
        for sign in (1.0, -1.0):
            x = np.zeros(model.A.shape[0])
            x[model.state_names.index("alpha")] = sign * alpha0
            for _ in range(int(8 / -np.max(lam.real) / 0.01)):
                peak, x = max(peak, float(np.abs(Kx @ x).max())), step @ x
        assert peak <= limit, (model.label, peak)
    assert main(["flutter", str(EXAMPLE), "--damper", "amd", "--controller", str(out),
                 "--v-range", "1", "150", "--json"]) == 0
    v_crit = json.loads(capsys.readouterr().out)["v_crit"]
    assert v_crit == pytest.approx(divergence_speed(), rel=2e-3)
    assert v_crit >= 81.3
