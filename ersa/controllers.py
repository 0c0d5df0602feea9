"""Controller descriptions: the ``controller`` tables of the dampers.

These are data only. Each damper module turns the controller types it accepts into its
control law (a CasADi expression), since what a gain multiplies depends on the device.
"""

from __future__ import annotations

from dataclasses import dataclass

from ersa.config import param, register_controller


@dataclass(frozen=True)
class GainScheduled:
    """Gain-scheduled state feedback of Eq. (12), for ERA.

    The normalised torque of arm i is u_i = ½[(1 + cos γ_i) K1 + (1 − cos γ_i) K2] z_i with
    z_i = (β_c α, β_c τ α̇, γ_i, τ γ̇_i) (docs/theory.md §7), so K1 acts with the arm horizontal
    outward (ρ = cos γ = 1) and K2 with it inward (ρ = −1).
    """

    K1: tuple[float, float, float, float] = param(unit="-", length=4)
    K2: tuple[float, float, float, float] = param(unit="-", length=4)

    def to_table(self) -> dict:
        """The ``[controller]`` TOML table of these gains."""
        return {"type": "gain-scheduled", "K1": list(self.K1), "K2": list(self.K2)}


@dataclass(frozen=True)
class RateFeedback:
    """Rotor acceleration proportional to the deck's rotation rate: γ̈ = gain · α̇ (RMD)."""

    gain: float = param(unit="1/s")

    def to_table(self) -> dict:
        return {"type": "rate", "gain": self.gain}


@dataclass(frozen=True)
class ProportionalDerivative:
    """Position command u = proportional · α + derivative · α̇ (MEMD eccentricity)."""

    proportional: float = param(unit="m/rad")
    derivative: float = param(unit="m s/rad")

    def to_table(self) -> dict:
        return {"type": "pd", "proportional": self.proportional, "derivative": self.derivative}


register_controller("gain-scheduled", GainScheduled)
register_controller("rate", RateFeedback)
register_controller("pd", ProportionalDerivative)


# ------------------------------------------------------------------ general controllers
# Every damper with inputs accepts these (the law is built from the coordinates alone,
# ersa.models.feedback); the device-specific types above stay.
@dataclass(frozen=True)
class StateFeedback:
    """Static feedback u = K y of measured signals, in SI units (docs/design.md).

    Parameters
    ----------
    measurements : tuple of str
        Names of the measured signals: coordinates (``"alpha"``, ``"gamma1"``) and their
        rates (``"alpha_dot"``). Aerodynamic lag states are not measurable.
    gain : tuple of tuple of float
        K, one row per damper input (in the input's SI unit, e.g. N m/m) and one column
        per measurement (per rad, m, rad/s or m/s).

    Examples
    --------
    >>> c = StateFeedback(("alpha", "alpha_dot"), ((1.0e4, 2.0e3),))
    >>> c.to_table()["gain"]
    [[10000.0, 2000.0]]
    """

    measurements: tuple[str, ...] = param(unit="-", check="names")
    gain: tuple[tuple[float, ...], ...] = param(unit="SI", check="matrix")

    def validate(self) -> tuple[str, str] | None:
        """(key, problem) when the gain does not fit the measurements, else None."""
        return _gain_problem("gain", self.gain, self.measurements)

    def to_table(self) -> dict:
        """The ``[controller]`` TOML table."""
        return {"type": "state-feedback", "measurements": list(self.measurements),
                "gain": [list(row) for row in self.gain]}


@dataclass(frozen=True)
class ScheduledStateFeedback:
    """u_i = K_i(ρ_i) y with K(ρ) = ½(1 + ρ) K₊ + ½(1 − ρ) K₋ (Eq. 12's blend).

    ρ_i ∈ [−1, 1] is the scheduling parameter the damper declares for input i
    (``Damper.scheduling``; ERA: ρ_i = cos γ_i of arm i). ``gain_high`` is K₊ (ρ = +1),
    ``gain_low`` K₋ (ρ = −1); units as in :class:`StateFeedback`.

    Examples
    --------
    >>> c = ScheduledStateFeedback(("alpha",), ((2.0,),), ((-1.0,),))
    >>> c.to_table()["type"]
    'scheduled-state-feedback'
    """

    measurements: tuple[str, ...] = param(unit="-", check="names")
    gain_high: tuple[tuple[float, ...], ...] = param(unit="SI", check="matrix")
    gain_low: tuple[tuple[float, ...], ...] = param(unit="SI", check="matrix")

    def validate(self) -> tuple[str, str] | None:
        """(key, problem) when a gain does not fit the measurements, else None."""
        for key in ("gain_high", "gain_low"):
            problem = _gain_problem(key, getattr(self, key), self.measurements)
            if problem:
                return problem
        if len(self.gain_high) != len(self.gain_low):
            return "gain_low", (f"has {len(self.gain_low)} rows, gain_high "
                                f"{len(self.gain_high)}")
        return None

    def to_table(self) -> dict:
        """The ``[controller]`` TOML table."""
        return {"type": "scheduled-state-feedback", "measurements": list(self.measurements),
                "gain_high": [list(row) for row in self.gain_high],
                "gain_low": [list(row) for row in self.gain_low]}


def _gain_problem(key: str, gain: tuple[tuple[float, ...], ...],
                  measurements: tuple[str, ...]) -> tuple[str, str] | None:
    if len(set(measurements)) != len(measurements):
        return "measurements", "names a signal twice"
    widths = {len(row) for row in gain}
    if widths != {len(measurements)}:
        return key, (f"needs one column per measurement ({len(measurements)}), got "
                     f"{' or '.join(str(w) for w in sorted(widths))}")
    return None


GENERAL_CONTROLLERS: tuple[type, ...] = (StateFeedback, ScheduledStateFeedback)
"""Controller types every damper with inputs accepts."""

register_controller("state-feedback", StateFeedback)
register_controller("scheduled-state-feedback", ScheduledStateFeedback)
