"""LMI synthesis of the ERA gains, its certificates, infeasibility and verification."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

import ersa
from ersa.cli import main
from ersa.design import verify_gains
from ersa.errors import LMIInfeasible
from ersa.lmi import PRESETS, LMISettings, common_lyapunov, design_gains, design_model
from ersa.paper import TABLE1


def test_design_model_is_the_normalised_tora_model(example):
    """docs/theory.md §7: [1 ερ; ερ 1][α̃''; γ''] = [−α̃ − u/β_c; u] at rest."""
    era = example.dampers["era"]
    n = era.normalisation(example.section)
    for rho in (1.0, 0.3, 0.0, -0.6, -1.0):
        model = design_model(example, "era", rho)
        mass = np.array([[1.0, n.epsilon * rho], [n.epsilon * rho, 1.0]])
        stiffness = np.linalg.solve(mass, [[-1.0], [0.0]]).ravel()
        forcing = np.linalg.solve(mass, [[-1 / n.beta_c], [1.0]]).ravel()
        np.testing.assert_allclose(model.A[[1, 3], 0], stiffness, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(model.B[[1, 3], 0], forcing, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(model.A[[0, 2], [1, 3]], [1.0, 1.0])
        assert np.allclose(model.A[:, 2], 0.0)  # the arms have no restoring moment


@pytest.fixture(scope="module")
def design(example):
    return design_gains(example, "era", LMISettings(decay_rate=0.2, u_max=6.0))


def test_vertex_closed_loops_meet_the_decay_rate(design):
    assert design.status == "optimal"
    decays = []
    for vertex in design.vertices:
        model = design_model(ersa.load_config(ersa.example_path()), "era", vertex.rho)
        closed = model.A + model.B @ vertex.K[None, :]
        decays.append(-np.max(np.linalg.eigvals(closed).real))
        assert decays[-1] >= 0.2 - 1e-6
        # the certificate: (A + BK)ᵀ P + P (A + BK) + 2σ P ⪯ 0 and P ≻ 0
        lyap = closed.T @ vertex.P + vertex.P @ closed + 2 * 0.2 * vertex.P
        assert np.max(np.linalg.eigvalsh(0.5 * (lyap + lyap.T))) <= 1e-6 * np.abs(lyap).max()
        assert np.min(np.linalg.eigvalsh(vertex.P)) > 0
        # torque bound on the unit ball: |K z| <= u_max for |z| <= 1 inside the ellipsoid
        assert np.linalg.norm(vertex.K) <= 6.0 + 1e-6
    # the reported decay rate is the slower vertex's, computed here from the poles
    assert design.decay_rate == pytest.approx(min(decays), rel=1e-9)


def test_design_is_stable_above_the_papers_small_amplitude_speed(example, design, golden,
                                                                 printed):
    figures = golden["lmi"]
    printed(design.controller.K1, figures["K1"], "K1 of the default design")
    printed(design.controller.K2, figures["K2"], "K2 of the default design")
    check = verify_gains(example, design.controller, "era")
    printed(check.v_crit_k1, figures["v_crit_linear"], "its linear critical speed")
    paper = verify_gains(example, PRESETS["paper"], "era")
    printed(paper.v_crit_k1, golden["linear_critical_speed"]["era"], "the paper's gains'")
    # the paper: 53.9 m/s with K1 (Table 1's small-amplitude limit); measured 53.85
    assert paper.v_crit_k1 == pytest.approx(TABLE1["v_crit"][0], rel=0.005)
    assert check.v_crit_k1 > paper.v_crit_k1 + 1.0  # measured: 55.5 against 53.85 m/s
    # the honest part: around rho = 0 the frozen blended law is barely damped
    printed(check.decay_rate[np.argmin(np.abs(check.rho))], figures["least_decay"],
            "decay of the blended law at rho = 0")
    printed(check.certified_range, figures["certified_range"], "rho0")


def test_infeasible_request_is_reported_with_a_remedy(example):
    with pytest.raises(LMIInfeasible) as info:
        design_gains(example, "era", LMISettings(decay_rate=5.0, u_max=0.1))
    text = str(info.value)
    assert "infeasible at rho = +1" in text and "torque" in text
    assert "u_max" in text and "--umax" not in text and "\n" not in text
    assert "u_max" in info.value.parameter
    assert isinstance(info.value, ersa.ErsaError)


def test_lmi_reproduces_the_lyapunov_equation():
    """A textbook LMI: the least-trace P with AᵀP + PA ⪯ −M solves AᵀP + PA = −M."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(4, 4)) - 4 * np.eye(4)
    assert np.max(np.linalg.eigvals(A).real) < 0
    M = np.diag([1.0, 2.0, 0.5, 3.0])
    P = common_lyapunov([A], margin=M)
    np.testing.assert_allclose(P, solve_continuous_lyapunov(A.T, -M), rtol=1e-5, atol=1e-6)
    assert common_lyapunov([np.array([[0.1, 0.0], [0.0, -1.0]])]) is None  # unstable


def test_aeroelastic_augmentation_designs_with_the_wind(example):
    augmented = design_gains(example, "era", LMISettings(decay_rate=0.01), design_speed=45.0)
    assert augmented.design_speed == 45.0 and augmented.vertices[0].K.size == 8
    assert np.allclose(augmented.vertices[0].K[4:], 0.0)  # Eq. (12) feeds back z only
    assert verify_gains(example, augmented.controller, "era").v_crit_k1 > 53.9


def test_cli_design_lmi_writes_a_controller_the_other_commands_accept(tmp_path, capsys, golden,
                                                                       printed):
    example = str(ersa.example_path())
    out = tmp_path / "gains.toml"
    assert main(["design-lmi", example, "--damper", "era", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"K1", "K2", "status", "decay_rate", "solve_seconds"} <= set(data)
    assert data["status"] == "optimal" and len(data["K1"]) == 4
    boundary = data["verification"]["boundary"]  # reported beside the paper's gains
    assert len(boundary["design"]) == len(boundary["paper_gains"]) == 5
    printed(boundary["paper_gains"], golden["table1"]["v_crit"], "Table 1, paper's gains")
    printed(boundary["design"], golden["lmi"]["boundary"], "Table 1, default design")
    controller = ersa.load_controller(out)
    assert controller.K1 == pytest.approx(data["K1"])
    assert main(["flutter", example, "--damper", "era", "--controller", str(out),
                 "--json"]) == 0
    flutter = json.loads(capsys.readouterr().out)
    assert flutter["v_crit"] == pytest.approx(data["verification"]["v_crit_linear"], abs=0.02)
    assert main(["design-lmi", example, "--damper", "era", "--decay", "5", "--umax",
                 "0.1"]) == 2
    assert "infeasible" in capsys.readouterr().err
    assert main(["design-lmi", example, "--damper", "rmd"]) == 2


def test_tune_gains_is_a_deprecated_preset_of_the_nonlinear_stage(example, monkeypatch):
    """ersa.tune_gains (the grid of LMI designs scored by the boundary, removed) is the ERA
    preset of the one nonlinear stage: J9 at most the current controller's, its amplitudes
    and scenario passed through."""
    import ersa.design.nonlinear as nonlinear
    from ersa.scenarios import Scenario

    seen = {}
    monkeypatch.setattr(nonlinear, "nonlinear_stage",
                        lambda config, damper, settings, **kw: seen.update(
                            damper=damper, settings=settings) or "stage")
    with pytest.warns(DeprecationWarning, match="nonlinear_stage"):
        out = ersa.tune_gains(example, "era", alpha0=(0.0035,), decay_rates=(0.1,),
                              energy_scenario=Scenario(turbulence_intensity=0.2))
    assert out == "stage" and seen["damper"] == "era"
    assert seen["settings"].alpha0 == (0.0035,) and seen["settings"].energy_budget == 1.0
    assert seen["settings"].scenario.turbulence_intensity == 0.2


def test_largest_decay_rate_is_the_edge_of_feasibility(example):
    """The search on one parametrised LMI against fresh problems on each side of its edge,
    each solved by ersa's one SDP rule (Clarabel, retried when it stops with an error: near
    this edge it once stopped on a feasible problem, and the edge then moved with the
    model's last bit)."""
    from ersa.lmi.multimodel import solve_sdp
    from ersa.lmi.synthesis import _problem, largest_decay_rate
    from ersa.numerics import solved

    model = design_model(example, "era", 1.0, 35.0)  # the heave mode caps the decay rate
    best = largest_decay_rate(model, 2.0, tol=1e-3)
    assert 0.0 < best < 2.0
    for rate, feasible in ((best - 2e-3, True), (best + 2e-3, False)):
        problem, _, _ = _problem(model, LMISettings(decay_rate=rate), ("decay",))
        assert solved(solve_sdp(problem)) is feasible


class _InaccurateProblem:
    """A cvxpy-like problem whose solve ends as newer cvxpy/Clarabel builds may: warning
    "Solution may be inaccurate" with the status optimal_inaccurate."""

    status = None

    def solve(self, **options):
        import warnings

        warnings.warn("Solution may be inaccurate. Try another solver, adjusting the solver "
                      "settings, or solve with verbose=True for more information.",
                      UserWarning, stacklevel=2)
        self.status = "optimal_inaccurate"


def test_an_inaccurate_solve_is_no_solution_and_warns_nothing():
    import warnings

    from ersa.numerics import solve_convex, solved, status_text

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status = solve_convex(_InaccurateProblem())
    assert status == "optimal_inaccurate" and caught == []
    assert not solved(status) and solved("optimal")
    assert "stopped short of its accuracy" in status_text(status)


def test_lmi_synthesis_refuses_an_inaccurate_certificate(example, monkeypatch):
    import ersa.lmi.synthesis as synthesis

    monkeypatch.setattr(synthesis, "solve_convex", lambda problem: "optimal_inaccurate")
    with pytest.raises(synthesis.LMIInfeasible, match="stopped short of its accuracy"):
        design_gains(example, "era")


def test_multimodel_design_refuses_an_inaccurate_certificate(example, monkeypatch):
    from ersa.design import DesignSettings, design_models, lmi_design, requirements
    from ersa.lmi import multimodel

    rmd = example.damper("rmd")
    models = design_models(example, "rmd", speeds=[30.0])
    req = requirements(DesignSettings(), rmd, example.section)
    monkeypatch.setattr(multimodel._Problem, "solve",
                        staticmethod(lambda problem: "optimal_inaccurate"))
    with pytest.raises(multimodel.SynthesisInfeasible, match="stopped short of its accuracy"):
        lmi_design(models, req, scheduled=False)
