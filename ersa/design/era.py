"""The checks of ERA's scheduled law K(ρ) on the ERA preset's design model
(:mod:`ersa.lmi.model`): what the vertex certificates do not prove.

* closed-loop poles of the blended law K(ρ) = ½[(1 + ρ) K1 + (1 − ρ) K2] on the design
  model frozen at each ρ of a grid over [−1, 1] (python-control), and the range of ρ over
  which one quadratic Lyapunov function proves stability (:func:`certified_range`);
* the linear critical wind speed with aerodynamics, with the arms at γ = 0 (K1) and γ = π
  (K2) (:mod:`ersa.flutter`).

The nonlinear free-vibration boundary over amplitudes is :mod:`ersa.boundary`'s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import control
import numpy as np

from ersa.config import Config
from ersa.controllers import GainScheduled
from ersa.flutter.aeromodel import build_model
from ersa.flutter.statespace import critical_speed, operating_point
from ersa.lmi.model import design_model, era_damper
from ersa.lmi.synthesis import CommonLyapunov
from ersa.models.damper import Damper
from ersa.numerics import blend_gains, find_root


@dataclass(frozen=True, eq=False)
class GainVerification:
    """Blended-law decay over ρ and the linear critical speeds of a gain set."""

    rho: np.ndarray
    decay_rate: np.ndarray         # −max Re λ at each ρ (normalised)
    v_crit_k1: float | None        # arms horizontal (γ = 0), m/s
    v_crit_k2: float | None        # arms at γ = π, m/s
    certified_range: float | None = None  # ρ0: one P proves decay for |ρ| ≥ ρ0

    @property
    def worst_rho(self) -> float:
        return float(self.rho[np.argmin(self.decay_rate)])

    def summary(self) -> dict:
        return {"v_crit_linear": self.v_crit_k1, "v_crit_linear_k2": self.v_crit_k2,
                "min_decay_rate": float(self.decay_rate.min()), "worst_rho": self.worst_rho,
                "decay_rate_at_vertices": [float(self.decay_rate[-1]),
                                           float(self.decay_rate[0])],
                "common_lyapunov_for_abs_rho_above": self.certified_range}


def blended_poles(config: Config, gains: GainScheduled, damper: str | Damper | None = None,
                  rho: np.ndarray | None = None) -> tuple[np.ndarray, list[np.ndarray]]:
    """Closed-loop poles of the blended law on the frozen design model at each ρ.

    Parameters
    ----------
    config : Config
    gains : GainScheduled
        K1 and K2 of Eq. (12).
    damper : str, Damper or None
        The ERA damper: a name of ``config``, a description, or None for the file's only
        ERA.
    rho : array_like, optional
        The ρ grid (41 points over [−1, 1] by default).

    Returns
    -------
    (numpy.ndarray, list of numpy.ndarray)
        ρ and the poles at each.
    """
    rho = np.linspace(-1.0, 1.0, 41) if rho is None else np.asarray(rho, dtype=float)
    poles = []
    for r in rho:
        model = design_model(config, damper, float(r))
        gain = blend_gains(gains.K1, gains.K2, float(r))
        closed = control.ss(model.A + model.B @ gain[None, :], model.B, np.eye(4),
                            np.zeros((4, 1)))
        poles.append(np.asarray(closed.poles()))
    return rho, poles


def verify_gains(config: Config, gains: GainScheduled, damper: str | Damper | None = None,
                 rho: np.ndarray | None = None) -> GainVerification:
    """Check a gain set over ρ and by the linear flutter analysis.

    Parameters
    ----------
    config : Config
    gains : GainScheduled
        K1 and K2 of Eq. (12).
    damper : str, Damper or None
        The ERA damper: a name of ``config``, a description, or None for the file's only
        ERA.
    rho : array_like, optional
        The ρ grid of the pole check (41 points over [−1, 1] by default).

    Returns
    -------
    GainVerification

    Examples
    --------
    >>> import ersa
    >>> from ersa.design.era import verify_gains
    >>> from ersa.lmi import PRESETS
    >>> check = verify_gains(ersa.load_config(ersa.example_path()), PRESETS["paper"], "era")
    >>> round(check.v_crit_k1, 1)
    53.9
    """
    rho, poles = blended_poles(config, gains, damper, rho)
    decay = np.array([-np.max(p.real) for p in poles])
    certified = certified_range(config, gains, damper)
    era = dataclasses.replace(era_damper(config, damper), controller=gains)
    model = build_model(config, era)
    v1 = critical_speed(model, v_range=(1.0, 150.0)).v_crit
    v2 = critical_speed(model, v_range=(1.0, 150.0),
                        state=operating_point(model, math.pi)).v_crit
    return GainVerification(rho, decay, v1, v2, certified)


def closed_loop_matrix(config: Config, gains: GainScheduled, rho: float,
                       damper: str | Damper | None = None) -> np.ndarray:
    """A(ρ) + B(ρ) K(ρ) of the blended law on the frozen design model.

    Parameters
    ----------
    config : Config
    gains : GainScheduled
        K1 and K2 of Eq. (12).
    rho : float
        ρ = cos γ in [−1, 1].
    damper : str, Damper or None
        The ERA damper: a name of ``config``, a description, or None for the file's only
        ERA.
    """
    model = design_model(config, damper, float(rho))
    gain = blend_gains(gains.K1, gains.K2, rho)
    return model.A + model.B @ gain[None, :]


def certified_range(config: Config, gains: GainScheduled, damper: str | Damper | None = None,
                    points: int = 9, tolerance: float = 0.02) -> float | None:
    """The least ρ0 such that, on each side of ρ = 0, one quadratic Lyapunov function proves
    stability of the frozen blended law on a grid of ρ ∈ [ρ0, 1] and of ρ ∈ [−1, −ρ0]
    (bisection); None if not even the vertices are stable. Near ρ = 0 no such function
    need exist (module docstring).

    Parameters
    ----------
    config : Config
    gains : GainScheduled
        K1 and K2 of Eq. (12).
    damper : str, Damper or None
        The ERA damper: a name of ``config``, a description, or None for the file's only
        ERA.
    points : int
        Grid points of ρ on each side.
    tolerance : float
        Width of the final bracket of ρ0.
    """
    lyapunov = None  # the LMIs, built once for every grid of the search

    def provable(rho0: float) -> bool:
        nonlocal lyapunov
        for side in (1.0, -1.0):
            grid = [closed_loop_matrix(config, gains, r, damper)
                    for r in side * np.linspace(rho0, 1.0, points)]
            lyapunov = lyapunov or CommonLyapunov(grid[0].shape[0], points)
            if lyapunov(grid) is None:
                return False
        return True
    if not provable(1.0):
        return None
    if provable(0.0):
        return 0.0
    # ±1 so that the root search narrows onto the switch; hi is the provable side.
    found = find_root(lambda rho0: 1.0 if provable(rho0) else -1.0, 0.0, 1.0,
                      f_lo=-1.0, f_hi=1.0, xtol=tolerance)
    return float(found.hi)
