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


# ------------------------------------------------------------------ model predictive control
TERMINAL_COSTS = ("none", "lyapunov")
"""NMPC's terminal costs: none (the deck's energy at the horizon's end) or the linear law's
Lyapunov cost-to-go (:func:`ersa.sim.nmpc.terminal_matrix`)."""

@dataclass(frozen=True)
class ModelPredictive:
    """Nonlinear model predictive control (NMPC) of any damper with inputs (docs/design.md).

    Every ``sample_time`` the inputs that minimise
    ``deck_energy · E_deck(t + horizon) + control_power · ∫|W_c| dt`` (both J/m, divided by
    E_deck(t)) over the next ``horizon`` are found on ersa's own model from the measured
    state (single shooting, IPOPT, :mod:`ersa.sim.nmpc`); the first interval's inputs are
    applied and held. With ``terminal_cost = "lyapunov"`` the deck's term is instead its
    energy's time integral to infinity, ``∫_t^{t+T} E_deck dt + ½ x_N' P x_N`` [J s/m], the
    tail priced by the linear law's closed loop (A' P + P A = −Q_deck), and
    ``control_power`` is then in seconds.

    Parameters
    ----------
    horizon : float
        Prediction horizon [s], a whole number (>= 2) of ``sample_time``.
    sample_time : float
        Period of the controller and length of the horizon's intervals [s].
    deck_energy, control_power : float
        Weights of the deck's energy at the horizon's end and of the control energy J9
        [-] (TOML: ``weights = { deck_energy = 1.0, control_power = 1e-4 }``).
    substeps : int
        RK4 steps of the prediction per interval (the step must resolve the arms:
        0.25 s / 10 = 0.025 s is converged on the example, docs/design.md).
    max_iterations : int
        IPOPT's iteration budget per sample (a cold first sample gets five times it).
    max_input : tuple of float, optional
        Bound of |u_i| [input unit]; with an actuator ``max_input`` too, the tighter of
        the two per input is the hard constraint; without either, the damper's stated
        limit (:meth:`ersa.Damper.input_limits`).
    fallback : controller description, optional
        The damper's linear law, applied (within the limits) when the solver fails at a
        sample; None: zero input.
    terminal_cost : {"none", "lyapunov"}
        What prices the deck beyond the horizon: nothing (its energy at the horizon's end)
        or the Lyapunov cost-to-go of the linear law's linearised closed loop at the
        speed (:func:`ersa.sim.nmpc.terminal_matrix`).
    """

    horizon: float = param(unit="s", check="positive")
    sample_time: float = param(unit="s", check="positive")
    deck_energy: float = param(unit="-", check="nonnegative", default=1.0)
    control_power: float = param(unit="-", check="nonnegative", default=0.0)
    substeps: int = 10
    max_iterations: int = 15
    max_input: tuple[float, ...] | None = None
    fallback: object = None
    terminal_cost: str = "none"

    @property
    def n_intervals(self) -> int:
        return int(round(self.horizon / self.sample_time))

    def validate(self) -> tuple[str, str] | None:
        """(key, problem) when the settings do not fit together, else None."""
        ratio = self.horizon / self.sample_time
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 2:
            return "horizon", (f"{self.horizon:g} s must be a whole number (>= 2) of the "
                               f"sample time {self.sample_time:g} s")
        if round(ratio) > 400:
            return "horizon", f"{round(ratio)} intervals; the limit is 400"
        if not self.deck_energy > 0:
            return "weights.deck_energy", "must be positive"
        for key in ("substeps", "max_iterations"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1000:
                return key, f"must be a whole number from 1 to 1000, got {value!r}"
        if self.max_input is not None and not all(x > 0 for x in self.max_input):
            return "max_input", "must be positive"
        if self.terminal_cost not in TERMINAL_COSTS:
            return "terminal_cost", (f"must be one of {', '.join(TERMINAL_COSTS)}, got "
                                     f"{self.terminal_cost!r}")
        return None

    @classmethod
    def from_table(cls, reader, plugins) -> ModelPredictive:
        """Read the ``controller`` table (``weights`` and ``fallback`` are sub-tables)."""
        from ersa.config import read_controller

        reader.known |= {"type", "horizon", "sample_time", "weights", "substeps",
                         "max_iterations", "max_input", "fallback", "terminal_cost"}
        weights = reader.table("weights", optional=True)
        values = {"horizon": reader.number("horizon", "positive"),
                  "sample_time": reader.number("sample_time", "positive")}
        if weights is not None:
            weights.known |= {"deck_energy", "control_power"}
            values["deck_energy"] = weights.number("deck_energy", "nonnegative", 1.0)
            values["control_power"] = weights.number("control_power", "nonnegative", 0.0)
            weights.finish()
        for key, default in (("substeps", 10), ("max_iterations", 15)):
            value = reader.raw(key, default)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise reader.error(key, f"must be a whole number >= 1, got {value!r}")
            values[key] = value
        values["terminal_cost"] = reader.string("terminal_cost", TERMINAL_COSTS, "none")
        if reader.has("max_input"):
            values["max_input"] = tuple(float(x) for x in reader.array("max_input", (None,),
                                                                        check="positive"))
        fallback = reader.table("fallback", optional=True)
        if fallback is not None:
            values["fallback"] = read_controller(fallback, plugins)
            if isinstance(values["fallback"], ModelPredictive):
                raise fallback.error("type", "the fallback must be a feedback law, not nmpc")
        return cls(**values)

    def to_table(self) -> dict:
        """The ``[controller]`` TOML table."""
        table = {"type": "nmpc", "horizon": self.horizon, "sample_time": self.sample_time,
                 "weights": {"deck_energy": self.deck_energy,
                             "control_power": self.control_power},
                 "substeps": self.substeps, "max_iterations": self.max_iterations,
                 "terminal_cost": self.terminal_cost}
        if self.max_input is not None:
            table["max_input"] = list(self.max_input)
        if self.fallback is not None:
            table["fallback"] = self.fallback.to_table()
        return table


register_controller("nmpc", ModelPredictive)
