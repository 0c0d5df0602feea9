"""The control-design model of ERA: the normalised TORA-like model of docs/theory.md §7.

It is derived from the CasADi model, not retyped: the uncontrolled ERA model (no air) is
linearised in α about the arms at γ1 = γ2 = γ0, reduced to synchronised arms (γ1 = γ2,
M1 = M2, h at rest) and put into the normalised state z = (β_c α, β_c τ α̇, γ, τ γ̇),
time s = t/τ and torque u = M J / (k_α J_c). Since the arms carry no restoring moment
(gravity is compensated), γ enters only through ρ = cos γ0, the scheduling parameter:
z' = A(ρ) z + B(ρ) u. Optionally the RFA aeroelastic model at a design wind speed is
kept as well (h, ḣ and the lag states), so that the design sees the wind. That reduction
to synchronised arms is exact without air; with air the heave pushes the two arms in
opposite directions (−m_c e_c ḧ cos γ in Eqs. 10–11), and the least-squares projection
drops that antisymmetric arm motion, which Eq. (12) does not feed back anyway.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ersa.config import Config
from ersa.dampers.era import ERA, ERANormalisation
from ersa.errors import ErsaError
from ersa.flutter.aeromodel import build_model
from ersa.models.linear import open_loop

Z_NAMES = ("beta_alpha", "beta_tau_alpha_dot", "gamma", "tau_gamma_dot")


@dataclass(frozen=True, eq=False)
class DesignModel:
    """z' = A z + B u at one value of ρ (normalised time and torque).

    Attributes
    ----------
    A, B : numpy.ndarray
        (n, n) and (n, 1); the first four states are z, any further ones (with a design
        wind speed) are h/b, τ ḣ/b and the lag states.
    rho : float
    normalisation : ERANormalisation
    state_names : tuple of str
    """

    A: np.ndarray
    B: np.ndarray
    rho: float
    normalisation: ERANormalisation
    state_names: tuple[str, ...]
    design_speed: float | None = None

    @property
    def n_states(self) -> int:
        return self.A.shape[0]


def era_damper(config: Config, damper: str | ERA | None = None) -> ERA:
    """The ERA damper of ``config`` (by name, or the only ERA of the file)."""
    if isinstance(damper, ERA):
        return damper
    if damper is None:
        eras = [d for d in config.dampers.values() if isinstance(d, ERA)]
        if len(eras) != 1:
            raise ErsaError(f"{config.source}: dampers: name the ERA damper to design for")
        return eras[0]
    found = config.damper(damper)
    if not isinstance(found, ERA):
        raise ErsaError(f"{config.source}: dampers.{damper}: the LMI design is for ERA "
                        f"(type = \"era\"), not {type(found).__name__}")
    return found


def design_model(config: Config, damper: str | ERA | None = None, rho: float = 1.0,
                 design_speed: float | None = None) -> DesignModel:
    """The normalised design model at scheduling parameter ρ = cos γ ∈ [−1, 1].

    Parameters
    ----------
    config : Config
    damper : str, Damper or None
        The ERA damper: a name of ``config``, a description, or None for the file's only
        ERA.
    rho : float
        ρ = cos γ of both arms, in [−1, 1].
    design_speed : float, optional
        Mean wind speed [m/s] whose aeroelastic terms augment the model; none by default.

    Returns
    -------
    DesignModel

    Examples
    --------
    >>> import ersa
    >>> from ersa.lmi import design_model
    >>> m = design_model(ersa.load_config(ersa.example_path()), "era", rho=0.0)
    >>> round(float(m.B[1, 0]), 4)  # the motors' reaction torque, -1/beta_c
    -0.0255
    """
    if not -1.0 <= rho <= 1.0:
        raise ErsaError(f"rho = cos(gamma) must lie in [-1, 1], got {rho:g}")
    if config.structure is not None:
        raise ErsaError(f"{config.source}: structure: the LMI design model is the section's "
                        "(docs/design.md); design on the section, then check the gains on the "
                        "span model (ersa flutter, ersa verify)")
    era = dataclasses.replace(era_damper(config, damper), controller=None)
    aero = design_speed is not None
    model = build_model(config, era, aerodynamics=aero)
    gamma0 = math.acos(rho)
    x0 = model.initial_state(gamma1=gamma0, gamma2=gamma0)
    A_full, B_full, _, _ = open_loop(model, design_speed or 0.0, x0)

    # reduced coordinates (α, γ, α̇, γ̇, [h, ḣ, lags]) → full state, arms synchronised
    names = ["alpha", "gamma", "alpha_dot", "gamma_dot"] + (
        ["h", "h_dot"] + [n for n in model.state_names if n.startswith("ae")] if aero else [])
    T = np.zeros((model.n_states, len(names)))
    for j, name in enumerate(names):
        targets = {"gamma": ("gamma1", "gamma2"), "gamma_dot": ("gamma1_dot", "gamma2_dot")}
        for target in targets.get(name, (name,)):
            T[model.index(target), j] = 1.0
    back = np.linalg.pinv(T)  # least squares: exact without air, where h stays at rest
    A_r = back @ A_full @ T
    B_r = back @ B_full @ np.ones((2, 1))

    n = era.normalisation(config.section)
    b = config.section.half_width
    # z = (β α, β τ α̇, γ, τ γ̇) [, h/b, τ ḣ/b, lags], time s = t/τ, torque M = scale · u
    scale_rows = {"alpha": n.beta_c, "alpha_dot": n.beta_c * n.tau, "gamma": 1.0,
                  "gamma_dot": n.tau, "h": 1 / b, "h_dot": n.tau / b}
    order = ["alpha", "alpha_dot", "gamma", "gamma_dot"] + names[4:]
    S = np.zeros((len(order), len(names)))
    for i, name in enumerate(order):
        S[i, names.index(name)] = scale_rows.get(name, 1.0)
    A = n.tau * S @ A_r @ np.linalg.inv(S)
    B = n.tau * S @ B_r * n.torque_scale
    state_names = Z_NAMES + tuple(order[4:])
    return DesignModel(A, B, float(rho), n, state_names, design_speed)
