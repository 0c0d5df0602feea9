"""The ``lmi`` method of ``ersa design``: certified multi-model state feedback.

The synthesis is the LMI engine's :func:`ersa.lmi.synthesize_multimodel`; this module turns
its gains into a controller description and checks every requirement independently at
every design model (:func:`closed_loop_check`: poles by numpy and python-control, the H2
norm by a Lyapunov solve, scipy), and, before any LMI, proves a request impossible where
the PBH test shows a mode the damper cannot move (:func:`unreached_mode`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from ersa.controllers import ScheduledStateFeedback, StateFeedback
from ersa.design.model import LinearModel
from ersa.design.requirements import Requirements
from ersa.errors import SynthesisInfeasible
from ersa.lmi.multimodel import MultiModelResult, synthesize_multimodel

_ACTIVE = 0.02  # a requirement within 2 % of its bound is reported active


@dataclass(frozen=True, eq=False)
class LMIResult:
    """The controller, the synthesis' certificate and the independent checks."""

    controller: StateFeedback | ScheduledStateFeedback
    synthesis: MultiModelResult
    constraints: tuple[dict, ...]

    @property
    def met(self) -> bool:
        return all(c["met"] for c in self.constraints)


def model_gain(controller: StateFeedback | ScheduledStateFeedback, model: LinearModel
               ) -> np.ndarray:
    """The gain on ``model.C_meas``'s measurements at the model's vertex."""
    if isinstance(controller, StateFeedback):
        K = np.array(controller.gain)
    else:
        K = np.array(controller.gain_high if (model.vertex or 1.0) > 0 else controller.gain_low)
    cols = [controller.measurements.index(n) for n in model.measurement_names]
    return K[:, cols]


def _constraint(name: str, model: str, value: float, bound: float, lower: bool) -> dict:
    met = value >= bound * (1 - 1e-6) - 1e-9 if lower else value <= bound * (1 + 1e-6)
    active = abs(value - bound) <= _ACTIVE * max(abs(bound), 1e-9)
    return {"name": name, "model": model, "value": float(value), "bound": float(bound),
            "met": bool(met), "active": bool(active)}


def check_requirements(controller, models: Sequence[LinearModel], req: Requirements,
                       input_peaks: np.ndarray | None = None) -> tuple[dict, ...]:
    """Each requirement at each model, from the closed-loop poles (independent of the
    LMIs) and, for the input, the certified peak on the box of initial states."""
    rows = []
    for model in models:
        check = closed_loop_check(model, model_gain(controller, model))
        rows.append(_constraint("min_damping", model.label, check["min_damping"],
                                req.min_damping, lower=True))
        rows.append(_constraint("decay_rate [1/s]", model.label, check["decay_rate"],
                                req.decay_rate, lower=True))
        if req.h2_max is not None and "h2_alpha" in check:
            rows.append(_constraint("h2 w->alpha", model.label, check["h2_alpha"],
                                    req.h2_max, lower=False))
    if input_peaks is not None:
        for i, (peak, bound) in enumerate(zip(input_peaks, req.max_input, strict=True)):
            if np.isfinite(bound):
                rows.append(_constraint(f"max_input[{i}] [{req.input_units[i]}]",
                                        "all models", float(peak), bound, lower=False))
    return tuple(rows)


def unreached_mode(models: Sequence[LinearModel], req: Requirements,
                   tol: float = 1e-8) -> None:
    """Raise a proven :class:`~ersa.errors.SynthesisInfeasible` when a mode of a design
    model misses the pole region and the damper's inputs do not reach it, or its
    measurements do not see it (the PBH test: w* B_u = 0 for a left eigenvector w, or
    C v = 0 for a right one, in balanced units); no feedback u = K y moves such a pole. The
    damper sits at a node of that mode."""
    from ersa.numerics import balancing

    scaling = balancing(models)
    for model in models:
        A, B, _ = scaling.scaled(model)
        C = model.C_meas * scaling.of(model.state_names)[None, :]
        lam, left, right = _eig(A)
        for k, value in enumerate(lam):
            zeta = -value.real / abs(value) if abs(value) > 0 else 1.0
            if value.real <= -req.decay_rate and zeta >= req.min_damping:
                continue
            w, v = left[:, k], right[:, k]
            reach = np.linalg.norm(w.conj() @ B) / (np.linalg.norm(w) * np.linalg.norm(B))
            seen = np.linalg.norm(C @ v) / (np.linalg.norm(v) * max(np.linalg.norm(C), 1e-300))
            if min(reach, seen) < tol:
                what = "inputs do not reach it" if reach < tol else "measurements do not see it"
                # name what the mode misses: stability, its damping, or (damped enough,
                # a real pole near the axis) the decay rate
                missed = "stability" if value.real >= 0 else (
                    "min_damping" if zeta < req.min_damping else "decay_rate")
                raise SynthesisInfeasible(
                    missed, {"stability": 0.0, "min_damping": req.min_damping,
                             "decay_rate": req.decay_rate}[missed], None,
                    f"the mode at {abs(value.imag) / (2 * math.pi):.4g} Hz (eigenvalue "
                    f"{value.real:+.4g}{value.imag:+.4g}j 1/s) at {model.label}: the damper's "
                    f"{what}, a node of the mode at the damper", proven=True)


def _eig(A: np.ndarray):
    """Eigenvalues with left and right eigenvectors (w* A = λ w*)."""
    from scipy.linalg import eig

    lam, left, right = eig(A, left=True, right=True)
    return lam, left, right


def lmi_design(models: Sequence[LinearModel], req: Requirements, *, scheduled: bool
               ) -> LMIResult:
    """Synthesise and check (raises :class:`~ersa.design.SynthesisInfeasible`).

    Examples
    --------
    >>> import ersa
    >>> from ersa.design import design_models, lmi_design, requirements, DesignSettings
    >>> config = ersa.load_config(ersa.example_path())
    >>> rmd = config.damper("rmd")
    >>> req = requirements(DesignSettings(max_input=5e4), rmd, config.section)
    >>> result = lmi_design(design_models(config, "rmd", speeds=[25.0, 45.0]), req,
    ...                     scheduled=False)
    >>> result.met, result.controller.measurements
    (True, ('h', 'alpha', 'h_dot', 'alpha_dot'))
    """
    synthesis = synthesize_multimodel(
        models, decay_rate=req.decay_rate, min_damping=req.min_damping,
        max_input=req.max_input, initial_states=req.corners, scheduled=scheduled,
        h2_max=req.h2_max)
    measurements = synthesis.measurement_names

    def rows(K: np.ndarray) -> tuple[tuple[float, ...], ...]:
        return tuple(tuple(float(k) for k in row) for row in K)
    if scheduled:
        controller = ScheduledStateFeedback(measurements, rows(synthesis.gains[1.0]),
                                            rows(synthesis.gains[-1.0]))
    else:
        controller = StateFeedback(measurements, rows(synthesis.gains[None]))
    constraints = check_requirements(controller, models, req, synthesis.input_peaks)
    failed = [c for c in constraints if not c["met"]]
    if failed:  # a certificate the independent check contradicts is no certificate
        c = failed[0]
        raise SynthesisInfeasible(c["name"], c["bound"], None,
                                  f"the solver's gain gives {c['value']:.4g} at {c['model']} "
                                  "when checked by the eigenvalues; relax a requirement")
    return LMIResult(controller, synthesis, constraints)


def closed_loop_check(model: Any, K: np.ndarray) -> dict:
    """Independent figures of u = K y on one design model: poles (numpy and
    python-control), the least damping ratio and decay rate, and the H2 norm w → α by a
    Lyapunov solve (scipy)."""
    import control

    A_cl = model.A + model.B_u @ K @ model.C_meas
    poles = np.linalg.eigvals(A_cl)
    sys = control.ss(A_cl, model.B_w, np.eye(model.n_states), 0)
    poles_control = np.asarray(sys.poles())
    magnitude = np.abs(poles)
    zeta = np.where(magnitude > 0, -poles.real / np.maximum(magnitude, 1e-300), 1.0)
    out = {"poles": poles, "poles_control": poles_control,
           "min_damping": float(zeta.min()), "decay_rate": float(-poles.real.max())}
    if np.all(poles.real < 0):
        P = solve_continuous_lyapunov(A_cl, -model.B_w @ model.B_w.T)
        a = model.state_names.index("alpha")
        out["h2_alpha"] = float(math.sqrt(max(P[a, a], 0.0)))
    return out
