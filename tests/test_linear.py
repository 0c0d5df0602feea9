"""The one linearisation (ersa.models.linear) against central differences of the model's
own functions, for the section and the spans with every damper; and the rule that no
other module differentiates a model to linearise it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from reference_solvers import central_jacobian

import ersa
from ersa.models.linear import closed_loop, control_gain, forced, jacobians, open_loop

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
CASES = [(file, damper) for file in ("great_belt_erection.toml", "great_belt_span.toml")
         for damper in (None, "era", "rmd", "memd")] + [
    ("multimode_span.toml", None), ("multimode_span.toml", "rmd"),
    ("multimode_span.toml", "memd"), ("active_mass_damper.toml", "amd")]
SPEED = 33.0  # m/s: below flutter, with the aerodynamic terms well away from zero


def _config(file: str):
    return ersa.load_config(EXAMPLES / file)


def _point(model) -> np.ndarray:
    """A generic state, not the equilibrium: the nonlinear terms (arm angles, products of
    rates) take part, so a Jacobian taken at the wrong point or by the wrong input fails."""
    rng = np.random.default_rng(7)
    x = 0.02 * rng.standard_normal(model.n_states)
    for name in model.coordinate_names:
        if name.startswith("gamma"):
            x[model.index(name)] = 0.7
    return x


def _close(exact: np.ndarray, reference: np.ndarray) -> None:
    scale = max(float(np.max(np.abs(reference), initial=0.0)), 1.0)
    np.testing.assert_allclose(exact, reference, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize(("file", "damper"), CASES)
def test_jacobians_equal_central_differences(file, damper):
    config = _config(file)
    model = ersa.build_model(config, damper)
    x0, w0 = _point(model), 0.1 * np.ones(model.n_wind)
    nu, nf = len(model.input_names), model.rhs_forced.size1_in(1)
    u0, f0 = 0.3 * np.ones(nu), 1e3 * np.ones(nf)

    def value(function, *args):
        return np.asarray(function(*args), dtype=float).ravel()

    A, B_w, _ = (np.array(m) for m in jacobians(model, "closed")(x0, w0, SPEED))
    _close(A, central_jacobian(lambda x: value(model.rhs, x, w0, SPEED), x0))
    _close(B_w, central_jacobian(lambda w: value(model.rhs, x0, w, SPEED), w0))

    A, B_u, B_w, _ = (np.array(m) for m in jacobians(model, "open")(x0, u0, w0, SPEED))
    _close(A, central_jacobian(lambda x: value(model.rhs_open, x, u0, w0, SPEED), x0))
    _close(B_w, central_jacobian(lambda w: value(model.rhs_open, x0, u0, w, SPEED), w0))
    if nu:
        _close(B_u, central_jacobian(lambda u: value(model.rhs_open, x0, u, w0, SPEED), u0))
        K = np.array(jacobians(model, "control")(x0)[0])
        _close(K, central_jacobian(lambda x: value(model.control, x), x0))

    A, B_f, _ = (np.array(m) for m in jacobians(model, "forced")(x0, f0, w0, SPEED))
    _close(A, central_jacobian(lambda x: value(model.rhs_forced, x, f0, w0, SPEED), x0))
    _close(B_f, central_jacobian(lambda f: value(model.rhs_forced, x0, f, w0, SPEED), f0))

    wdot = np.zeros(model.n_wind)
    C, D_w, _ = (np.array(m) for m in jacobians(model, "outputs")(x0, w0, wdot, SPEED))
    _close(C, central_jacobian(lambda x: value(model.outputs, x, w0, wdot, SPEED), x0))
    _close(D_w, central_jacobian(lambda w: value(model.outputs, x0, w, wdot, SPEED), w0))


@pytest.mark.parametrize("damper", ["era", "rmd", "memd"])
def test_closed_loop_is_open_loop_with_the_law(example, damper):
    """The chain rule at an equilibrium: ∂f_cl/∂x = ∂f/∂x + ∂f/∂u ∂law/∂x, from three
    separately derived functions of the model (rhs, rhs_open, control)."""
    model = ersa.build_model(example, damper)
    x0 = model.initial_state()
    A_cl, B_cl, f_cl = closed_loop(model, SPEED, x0)
    A, B_u, B_w, f = open_loop(model, SPEED, x0, np.asarray(model.control(x0)).ravel())
    K = control_gain(model, x0)
    np.testing.assert_allclose(A_cl, A + B_u @ K, rtol=1e-12, atol=1e-12 * np.abs(A).max())
    np.testing.assert_allclose(B_cl, B_w, rtol=1e-12, atol=0)
    assert np.abs(f_cl).max() == 0 and np.abs(f).max() == 0  # at rest: an equilibrium


def test_forced_mass_block_is_the_inverse_mass_matrix(example):
    """∂(ḣ_dot, α̇_dot)/∂(F_h, M_α) of the bare deck without air is M⁻¹ = diag(1/m, 1/I)."""
    model = ersa.build_model(example, None, aerodynamics=False)
    rows = [model.index("h_dot"), model.index("alpha_dot")]
    B_f = forced(model, 0.0)[1][rows]
    np.testing.assert_allclose(B_f, np.diag([1 / example.section.mass,
                                             1 / example.section.inertia]), rtol=1e-12)


def test_unknown_kind_is_refused(example):
    with pytest.raises(ValueError, match="kinds are closed, open"):
        jacobians(ersa.build_model(example, None), "hessian")


ALLOWED = {
    # the module that linearises a model
    "ersa/models/linear.py",
    # the equations themselves, derived from the energies
    "ersa/models/lagrange.py", "ersa/models/aero.py",
    # not a model: the gains of a law with symbolic parameters (the tuning's structure)
    "ersa/design/tune.py",
    # not a model: the aerodynamic loop with symbolic RFA coefficients θ on top of the
    # structure's linearisation taken from ersa.models.linear
    "ersa/robustness.py",
    # not a model: the outputs (inputs, signals, rates) as functions of the coordinates and
    # their time derivatives, so that a rate includes the air forces of the motion; the
    # motion's own matrices come from ersa.models.linear
    "ersa/buffeting.py",
}


def test_one_linearisation():
    """No other module takes CasADi Jacobians (docs/python.md: one linearisation)."""
    found = {str(p.relative_to(ROOT)) for p in (ROOT / "ersa").rglob("*.py")
             if re.search(r"\bca\.jacobian\(", p.read_text())}
    assert found <= ALLOWED, sorted(found - ALLOWED)
