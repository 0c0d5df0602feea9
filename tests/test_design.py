"""Controller design for any damper: general controllers, design models, LMI synthesis."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.linalg import expm

import ersa
from ersa.controllers import StateFeedback
from ersa.design import (
    DesignSettings,
    SynthesisInfeasible,
    design_controller,
    design_models,
    lmi_design,
    model_gain,
    requirements,
)
from ersa.flutter import critical_speed


@pytest.fixture(scope="module")
def example():
    return ersa.load_config(ersa.example_path())


def _rhs_difference(m1, m2, seed=0, trials=20):
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(trials):
        x = rng.normal(size=m1.n_states)
        w, v = rng.normal(), 60 * rng.random()
        a, b = np.array(m1.rhs(x, w, v)), np.array(m2.rhs(x, w, v))
        worst = max(worst, float(np.max(np.abs(a - b)) / np.max(np.abs(a))))
    return worst


def test_scheduled_state_feedback_reproduces_eq12_exactly(example):
    era = example.damper("era")
    si = era.scheduled_form(era.controller, example.section)
    assert _rhs_difference(ersa.build_model(example, "era"),
                           ersa.build_model(example, "era", controller=si)) < 1e-12
    # and through TOML: the table loads back into the same law
    loaded = ersa.config.read_controller(ersa.config.TableReader(si.to_table(), "<t>"))
    assert loaded == si


def test_state_feedback_of_the_rate_and_pd_laws(example):
    rmd, memd = example.damper("rmd"), example.damper("memd")
    rate = StateFeedback(("alpha_dot",), ((rmd.controller.gain * rmd.rotor_inertia,),))
    assert _rhs_difference(ersa.build_model(example, "rmd"),
                           ersa.build_model(example, "rmd", controller=rate)) < 1e-12
    c = memd.controller
    pd = StateFeedback(("alpha", "alpha_dot"), ((c.proportional, c.derivative),))
    assert _rhs_difference(ersa.build_model(example, "memd"),
                           ersa.build_model(example, "memd", controller=pd)) < 1e-12


@pytest.mark.parametrize("table, key, problem", [
    ({"measurements": ["alpha", "ae1"], "gain": [[1.0, 2.0]]}, "measurements",
     "aerodynamic lag state"),
    ({"measurements": ["alpha_ddot"], "gain": [[1.0]]}, "measurements", "accelerations"),
    ({"measurements": ["alpha", "beta"], "gain": [[1.0, 2.0]]}, "measurements",
     "unknown measurement 'beta'"),
    ({"measurements": ["alpha"], "gain": [[1.0, 2.0]]}, "gain", "one column per measurement"),
    ({"measurements": ["alpha"], "gain": [[1.0], [2.0]]}, "gain", "one row per damper input"),
])
def test_bad_state_feedback_is_a_config_error(example_data, write_config, table, key, problem):
    example_data["dampers"]["rmd"]["controller"] = {"type": "state-feedback", **table}
    with pytest.raises(ersa.ConfigError, match=f"dampers.rmd.controller.{key}: .*{problem}"):
        ersa.load_config(write_config(example_data))


def test_scheduled_feedback_needs_a_scheduling_damper(example_data, write_config):
    example_data["dampers"]["rmd"]["controller"] = {
        "type": "scheduled-state-feedback", "measurements": ["alpha"],
        "gain_high": [[1.0]], "gain_low": [[2.0]]}
    with pytest.raises(ersa.ConfigError, match="declares no scheduling parameter"):
        ersa.load_config(write_config(example_data))


def test_design_models_are_the_jacobians_of_the_model(example):
    models = design_models(example, "era", speeds=[None, 45.0])
    assert [(m.vertex, m.speed) for m in models] == [(1.0, None), (1.0, 45.0), (-1.0, None),
                                                      (-1.0, 45.0)]
    # the closed loop of the paper's gains, as u = K C x on the design model, has the
    # eigenvalues of the linearised closed-loop model (ersa.flutter) at each vertex
    from ersa.flutter.statespace import operating_point, state_matrices
    era = example.damper("era")
    si = era.scheduled_form(era.controller, example.section)
    closed = ersa.build_model(example, "era")
    for m, gamma in ((models[1], 0.0), (models[3], np.pi)):
        K = np.array(si.gain_high if m.vertex > 0 else si.gain_low)
        cols = [m.measurement_names.index(n) for n in si.measurements]
        A_cl = m.A + m.B_u @ K @ m.C_meas[cols, :]
        A_ref = state_matrices(closed, 45.0, operating_point(closed, gamma))[0]
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A_cl)),
                                   np.sort_complex(np.linalg.eigvals(A_ref)), atol=1e-9)


def test_free_rotor_angle_is_removed_unless_measured(example):
    free = design_models(example, "rmd", speeds=[40.0])[0]
    assert "gamma" not in free.state_names and "gamma_dot" not in free.state_names
    measured = design_models(example, "rmd", speeds=[40.0],
                             measurements=["alpha_dot", "gamma_dot"])[0]
    assert "gamma_dot" in measured.state_names and "gamma" not in measured.state_names


# --------------------------------------------------------------------------- lmi designs
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
AMD_TOML = EXAMPLES / "active_mass_damper.toml"


def _independent_checks(result, settings):
    """Every requirement at every design model, recomputed here: poles by numpy and
    python-control, the input bound by simulating the linear closed loop from the corners
    of the initial-state box (the certificate bounds the input on an invariant ellipsoid
    containing them, so no trajectory from them may exceed it)."""
    req = result.requirements
    for model in result.models:
        K = model_gain(result.controller, model)
        A_cl = model.A + model.B_u @ K @ model.C_meas
        poles = np.linalg.eigvals(A_cl)
        poles_ct = np.asarray(control.ss(A_cl, model.B_w, np.eye(model.n_states), 0).poles())
        np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(poles_ct),
                                   atol=1e-8)
        assert poles.real.max() <= -settings.decay_rate * (1 - 1e-6), model.label
        zeta = -poles.real / np.abs(poles)
        assert zeta.min() >= settings.min_damping * (1 - 1e-6), model.label
        step = expm(A_cl * 0.1)
        for corner in req.corners:
            x = np.array([corner.get(n, 0.0) for n in model.state_names])
            peak = np.zeros(len(req.max_input))
            for _ in range(3000):  # 300 s
                peak = np.maximum(peak, np.abs(K @ model.C_meas @ x))
                x = step @ x
            assert np.all(peak <= np.asarray(req.max_input) * (1 + 1e-6)), model.label


@pytest.mark.parametrize("damper, structure, max_input", [
    ("era", "native", None), ("rmd", "state-feedback", 5.0e4),
    ("memd", "state-feedback", None)])
def test_lmi_design_meets_its_requirements_at_every_model(example, damper, structure,
                                                          max_input):
    settings = DesignSettings(structure=structure, max_input=max_input, verify=False)
    result = design_controller(example, damper, settings)
    assert result.status == "optimal"
    _independent_checks(result, settings)
    assert all(c["met"] for c in result.constraints)


def test_active_mass_damper_example_loads_through_plugins_and_is_designed():
    config = ersa.load_config(AMD_TOML)
    amd = config.damper("amd")
    assert type(amd).__name__ == "ActiveMassDamper" and amd.input_units == ("N/m",)
    settings = DesignSettings(verify=False)
    result = design_controller(config, "amd", settings)
    _independent_checks(result, settings)
    passive = result.critical_speed["passive"]
    assert result.critical_speed["statespace"] >= 1.15 * passive


def test_h2_bound_holds_by_an_independent_norm(example):
    # an impossible bound names the least certified one, and that one is then met: the
    # H2 norm w -> alpha by python-control at every design model stays below it
    speeds = (30.0, 45.0)
    with pytest.raises(SynthesisInfeasible, match="h2_max") as info:
        design_controller(example, "memd", DesignSettings(h2_max=1e-9, design_speeds=speeds,
                                                          verify=False))
    bound = 1.05 * info.value.feasible
    result = design_controller(example, "memd", DesignSettings(h2_max=bound, design_speeds=speeds,
                                                               verify=False))
    norms = [control.norm(_closed(m, result.controller), 2) for m in result.models]
    assert max(norms) <= bound
    free = design_controller(example, "memd", DesignSettings(design_speeds=speeds, verify=False))
    assert max(norms) < max(control.norm(_closed(m, free.controller), 2)
                            for m in free.models)  # the requirement did something


def _closed(model, controller):
    K = model_gain(controller, model)
    A_cl = model.A + model.B_u @ K @ model.C_meas
    C = np.zeros((1, model.n_states))
    C[0, model.state_names.index("alpha")] = 1.0
    return control.ss(A_cl, model.B_w, C, 0)


@pytest.mark.parametrize("ask", [{"decay_rate": 5.0}, {"min_damping": 0.95}])
def test_infeasible_request_names_the_requirement_and_a_feasible_value(example, ask):
    models = design_models(example, "memd", speeds=[25.0, 45.0])
    memd = example.damper("memd")
    unbounded = {"max_input": (np.inf,)}  # no input bound: the pole region alone fails
    req = dataclasses.replace(requirements(DesignSettings(**ask), memd, example.section),
                              **unbounded)
    with pytest.raises(SynthesisInfeasible) as info:
        lmi_design(models, req, scheduled=False)
    named, best = info.value.requirement, info.value.feasible
    assert named in ask and best is not None and best < ask[named]
    # the value it names is feasible indeed (a little inside: at the boundary itself the
    # solver may not converge)
    ok = dataclasses.replace(requirements(DesignSettings(**{**ask, named: 0.95 * best}), memd,
                                          example.section), **unbounded)
    assert lmi_design(models, ok, scheduled=False).met


def test_input_bound_too_small_reports_the_least_feasible_bound(example):
    models = design_models(example, "memd", speeds=[45.0])
    memd = example.damper("memd")
    tight = requirements(DesignSettings(max_input=0.01), memd, example.section)
    with pytest.raises(SynthesisInfeasible, match="max_input") as info:
        lmi_design(models, tight, scheduled=False)
    least = info.value.feasible
    loose = requirements(DesignSettings(max_input=1.01 * least), memd, example.section)
    assert lmi_design(models, loose, scheduled=False).met


# ------------------------------------------------------ another bridge, not the example
OTHER_BRIDGE = {
    "section": {"mass": 15000.0, "inertia": 2.0e6, "half_width": 15.0,
                "frequency_vertical": 0.16, "frequency_torsional": 0.28},
    "aero": {"model": "theodorsen",
             "static": {"drag": 0.5, "lift": 0.05, "lift_slope": 5.0, "moment": 0.02,
                        "moment_slope": 1.3}},
    "plugins": {"amd": str(EXAMPLES / "active_mass_damper.py")},
    "dampers": {
        "era": {"type": "era", "mass": 200.0, "arm_length": 2.0, "eccentricity": 14.0},
        "rmd": {"type": "rmd", "mass": 320.0, "radius": 3.0},
        "memd": {"type": "memd", "mass": 420.0},
        "amd": {"type": "amd:ActiveMassDamper", "mass": 320.0, "lever_arm": 11.0,
                "frequency": 0.28, "damping_ratio": 0.05, "force_limit": 6000.0},
    },
}


@pytest.fixture(scope="module")
def other_bridge(tmp_path_factory):
    from ersa.io import toml_dumps

    path = tmp_path_factory.mktemp("bridge") / "other_bridge.toml"
    path.write_text(toml_dumps(OTHER_BRIDGE))
    return ersa.load_config(path)


@pytest.mark.parametrize("damper, structure, max_input", [
    ("era", "native", None), ("rmd", "state-feedback", 6.0e4),
    ("memd", "state-feedback", None), ("amd", "state-feedback", None)])
def test_lmi_design_raises_the_critical_speed_on_another_bridge(other_bridge, damper,
                                                                structure, max_input):
    """What the LMIs certify, checked here by other means: at every design model (frozen at
    its speed and vertex) the closed-loop poles lie in the required region, and the free
    response from the box of initial states keeps |u_i| within its bound; the critical
    speed is raised (by the flutter analysis). Nothing is certified in buffeting, so the
    scenario is only asked not to diverge (its input peak is not bounded by the design)."""
    # requirements stated for this bridge: input bounds on |alpha0| <= 0.02 rad
    result = design_controller(other_bridge, damper, DesignSettings(
        structure=structure, max_input=max_input, initial_state=(("alpha", 0.02),),
        verify=False))
    assert all(c["met"] for c in result.constraints)
    req, controller = result.requirements, result.controller
    certified = [next((c["value"] for c in result.constraints
                       if c["name"].startswith(f"max_input[{i}]")), np.inf)
                 for i in range(len(req.max_input))]
    for model in result.models:
        scheduled = not isinstance(controller, StateFeedback)
        K = np.array(controller.gain if not scheduled else
                     controller.gain_high if model.vertex > 0 else controller.gain_low)
        K = K[:, [controller.measurements.index(n) for n in model.measurement_names]]
        A_cl = model.A + model.B_u @ K @ model.C_meas
        poles = np.linalg.eigvals(A_cl)
        assert -poles.real.max() >= req.decay_rate - 1e-6, model.label
        assert np.min(-poles.real / np.abs(poles)) >= req.min_damping - 1e-6, model.label
        # free response u(t) = K C V e^(Λt) V⁻¹ x0 from each corner (modal), over 10 time
        # constants of the slowest pole (20 000 points: > 100 per period of the fastest)
        lam, V = np.linalg.eig(A_cl)
        t = np.linspace(0.0, 10.0 / -lam.real.max(), 20_000)
        for corner in req.corners:
            x0 = np.array([corner.get(n, 0.0) for n in model.state_names])
            u = (np.exp(np.outer(t, lam)) * np.linalg.solve(V, x0)) @ (K @ model.C_meas @ V).T
            peak = np.abs(u.real).max(axis=0)
            assert np.all(peak <= np.asarray(req.max_input) * (1 + 1e-6)), (model.label, peak)
            # and within the peak the certificate states on its ellipsoid
            for i, bound in enumerate(certified):
                assert peak[i] <= bound * (1 + 1e-6), (model.label, i, peak[i], bound)
    dmp = other_bridge.damper(damper)
    passive = ersa.build_model(other_bridge, dmp, controller=None)
    designed = ersa.build_model(other_bridge, dmp, controller=result.controller)
    for _, point in dmp.operating_points():  # every vertex, by the flutter analysis itself
        v0 = critical_speed(passive, v_range=(1.0, 200.0),
                            state=passive.initial_state(**point)).v_crit
        v1 = critical_speed(designed, v_range=(1.0, 200.0),
                            state=designed.initial_state(**point)).v_crit
        assert v1 is None or v1 >= 1.15 * v0, (damper, point, v0, v1)
    assert result.critical_speed["pk"] >= 1.15 * result.critical_speed["passive"]
    assert result.critical_speed["statespace"] >= 1.15 * result.critical_speed["passive"]
    # and a Tu = 20 % buffeting scenario (300 s at 35 m/s) does not diverge
    from ersa.scenarios import Scenario, run_scenario

    run = run_scenario(other_bridge, dataclasses.replace(dmp, controller=result.controller),
                       Scenario(turbulence_intensity=0.2))
    assert not run.diverged


# --------------------------------------------------------------------------- ersa design
def test_cli_design_json_and_a_controller_file_every_command_accepts(tmp_path, capsys):
    import json

    from ersa.cli import main

    out = tmp_path / "memd.toml"
    assert main(["design", str(ersa.example_path()), "--damper", "memd", "--no-verify",
                 "--min-damping", "0.03", "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"controller", "status", "objective", "constraints", "critical_speed",
            "solve_seconds"} <= set(data)
    assert data["controller"]["type"] == "state-feedback"
    assert {"name", "value", "bound", "active"} <= set(data["constraints"][0])
    assert [c["bound"] for c in data["constraints"] if c["name"] == "min_damping"][0] == 0.03
    loaded = ersa.load_controller(out)
    assert loaded == StateFeedback(tuple(data["controller"]["measurements"]),
                                   tuple(map(tuple, data["controller"]["gain"])))
    assert main(["flutter", str(ersa.example_path()), "--damper", "memd", "--controller",
                 str(out), "--v-range", "1", "150", "--json"]) == 0
    flutter = json.loads(capsys.readouterr().out)
    assert flutter["v_crit"] == pytest.approx(data["critical_speed"]["statespace"], rel=1e-3)


def test_cli_design_infeasible_exits_2_naming_the_requirement(capsys):
    from ersa.cli import main

    assert main(["design", str(ersa.example_path()), "--damper", "memd", "--no-verify",
                 "--max-input", "0.01"]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress lines
    # an LMI that finds no solution proves nothing about other controllers: no certificate
    assert last.startswith("ersa: error: LMI design found no certificate that max_input") \
        and "best certified value" in last and "input limit" in last


def test_cli_design_tune_without_the_tune_module_is_a_clear_error(capsys, monkeypatch):
    import importlib.util

    from ersa.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ersa.design.tune" else real(name, *a))
    assert main(["design", str(ersa.example_path()), "--damper", "memd", "--no-verify",
                 "--method", "tune"]) == 2
    assert "ersa.design.tune" in capsys.readouterr().err


def test_design_verification_is_judged_against_the_current_controller(example):
    from ersa.workflows import design_and_verify

    result = design_and_verify(example, "rmd", DesignSettings(
        max_input=5e4, alpha0=(0.0349,), duration=60.0, tu=0.05))
    ver = result.verification
    assert ver["against"] == "current controller"
    assert ver["design"]["v_crit_statespace"] == pytest.approx(
        result.critical_speed["statespace"], rel=1e-6)
    assert ver["linear_not_worse"] == (ver["design"]["v_crit_statespace"]
                                       >= ver["current"]["v_crit_statespace"])
