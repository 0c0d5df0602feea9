"""Design settings and requirements in engineering units (docs/design.md).

:class:`DesignSettings` is the one source of the defaults of :func:`ersa.design.design_controller`
and of ``ersa design``; :func:`requirements` turns it into the per-model
:class:`Requirements` for a damper (its input limits in the input's SI unit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ersa.config import Section
from ersa.errors import InputError

METHODS = ("auto", "lmi", "tune", "boundary")
STARTS = ("auto", "current", "linear")
STRUCTURES = ("auto", "state-feedback", "native", "eq12")
OBJECTIVES = ("max-speed", "min-energy", "min-input")
REQUIREMENT_DEFAULTS = {"max-speed": (0.02, 0.02), "min-input": (0.02, 0.02),
                        "min-energy": (0.001, 0.001)}
"""(ζ_min, σ_min [1/s]) of each objective when not given: min-energy's target speed is its
requirement (the loop stable there, with a 0.1 % margin), since any margin costs energy."""
TABLE1_AMPLITUDES = (0.0035, 0.0175, 0.0349, 0.0873, 0.1745)  # rad, the boundary's α0

V_RANGE = (1.0, 150.0)
"""Searched wind speeds of a design's critical-speed checks [m/s]: the target speed and
the design speeds must lie in it."""
MAX_DESIGN_SPEEDS = 16
"""Most design speeds (each is a model, two with a scheduled structure, of the LMIs or
the NLP)."""
LIMITS = {"decay_rate": 1e3, "max_input": 1e12, "h2_max": 1e6, "initial_state": 10.0}
"""Largest values of the requirements (1/s; the input's SI unit; the H2 norm; m or rad):
beyond them the LMIs' data overflow, and no bridge damper meets or needs them."""


@dataclass(frozen=True)
class DesignSettings:
    """What to design and against which requirements.

    Parameters
    ----------
    method : {"auto", "lmi", "tune", "boundary"}, optional
        Certified multi-model LMIs, the multi-start tuning (:mod:`ersa.design.tune`), or
        the nonlinear stage on the free-vibration boundary and J9
        (:func:`ersa.design.nonlinear.boundary_stage`). By default ``tune`` for the
        objectives only it has (max-speed, min-energy), else ``"auto"``: ``lmi`` for
        :func:`~ersa.design.design_controller`; in ``ersa design``
        (:func:`ersa.workflows.design_and_verify`) for a damper whose boundary depends on
        the amplitude (one that schedules, ERA) the linear design and then ``boundary``.
    start : {"auto", "current", "linear"}
        Start of the ``boundary`` stage: the damper's current controller, the linear
        design (``lmi``, the damper's own structure), or (``auto``) the better of the two
        on the stage's objective (the linear design alone when there is no controller).
    energy_budget : float
        ``boundary``: J9 may be at most this multiple of the start's.
    evaluations : int, optional
        ``boundary``: most objective evaluations of the search (the stage's default).
    structure : {"auto", "state-feedback", "native", "eq12"}
        One gain for every model, or the damper's own structure (for a damper that
        schedules, e.g. ERA: one gain per vertex of ρ, blended as in Eq. 12); ``"auto"``
        (the default) is ``"native"`` for a damper that schedules, else one gain;
        ``"eq12"`` is the ERA preset: K1, K2 of Eq. (12) by the vertex LMIs of
        :func:`ersa.lmi.design_gains` (what ``ersa design-lmi`` ran).
    measurements : tuple of str, optional
        Measured signals; by default every coordinate and rate that feeds back.
    target_speed : float, optional
        The highest design wind speed [m/s]; by default the lower of ``target_factor`` ×
        the linear critical speed of the uncontrolled structure and 0.95 × its static
        divergence speed, unless the damper can act on divergence
        (:func:`ersa.design.api.default_target`).
    design_speeds : tuple of float, optional
        Design wind speeds [m/s]; by default ``speed_fractions`` × the target speed.
    min_damping : float, optional
        ζ_min, least damping ratio of every closed-loop pole at every design model; by
        default the objective's (:data:`REQUIREMENT_DEFAULTS`: 0.02, and 0.001 for
        ``min-energy``, whose target speed is the requirement: every margin costs energy).
    decay_rate : float, optional
        σ [1/s], least decay rate −Re λ of every pole (holds the free arm angles); by
        default the objective's, as ``min_damping``.
    max_input : float, optional
        Bound of |u_i| in the input's SI unit; by default the damper's own limits.
    initial_state : tuple of (str, float)
        Half-widths of the box of initial states (rad, m, ...) on which the input bound
        holds; α0 = 0.0349 rad (2°) by default.
    h2_max : float, optional
        Bound of the H2 norm from the wind fluctuation [m/s] to α [rad] (white wind).
    tu : float
        Turbulence intensity of the verification scenario.
    alpha0 : tuple of float
        Amplitudes [rad] of the verification's free-vibration boundary.
    duration : float
        Length of the verification runs [s].
    verify : bool
        Run :func:`ersa.verification.verify_design` on the design and on the damper's
        current controller.
    robust : bool
        Also design against perturbed aerodynamics (docs/design.md, "Robust design"): the
        worst case, the sensitivity corner and the lowest samples of
        :func:`ersa.robustness.robust_models` on the damper's current controller.
    robust_scatter : float
        Relative standard deviation of the flutter derivatives of that study.
    robust_from_data : bool
        Take the scatter from the repeated rows of the derivative file instead.
    robust_samples : int
        Monte Carlo samples of that study.
    robust_models : int
        How many of the lowest samples to add (besides the worst case and the corner).
    objective : {"max-speed", "min-energy", "min-input"}, optional
        What the design optimises under the requirements (docs/design.md, "Objectives"):
        the damping and decay margin (a higher critical speed), the H2 proxy of J9 (the
        control energy of the verification scenario, at ``tu`` and the scenario's speed),
        or the input. None: ``min-input`` (the lmi method minimises its certified input
        peak; max-speed and min-energy need ``method="tune"``).
    max_stroke : float, optional
        Bound of the expected peak (3.5 σ, H2 at the scenario) of each damper coordinate
        the design models keep (MEMD's mass position [m], ERA's arm angles [rad]).
    max_drift : float, optional
        Bound of the expected drift (3.5 × the RMS of its excursion over ``duration``) of
        each free damper coordinate (the RMD rotor angle [rad]).
    starts : int
        Seeded random starts of the tuner (besides zero gain, the current controller and
        the LMI design).
    seed : int
        Seed of those starts.
    lmi_start : bool
        Also start the tuner from the LMI design (where feasible): one SDP, which on a
        problem the LMI cannot solve may take longer than the tuning itself.
    box_bound : bool
        ``tune``: hold the peak of each input in the free response from the box of initial
        states within the damper's own limit (with ``max_input`` it is always held; else
        it is reported with the largest box within the limit). ``auto`` sets it where the
        LMIs certify the damper's limit only on a smaller box, or none.
    relax_decay : bool, optional
        ``tune`` (and ``auto``'s tuning): where no start meets the decay rate, cap it at
        each design model by half the open loop's slowest stable decay there
        (:func:`ersa.design.tune.relaxed_decay`: a pole the damper barely reaches, such as
        an aerodynamic lag's), and say so in the status. By default True when
        ``decay_rate`` is not given (a default cannot be wrong silently), else False.
    gain_weight : float
        ``eq12`` only: weight of the gain-size penalty of the vertex LMIs (0: feasibility).
    """

    method: str | None = None
    start: str = "auto"
    energy_budget: float = 0.9
    evaluations: int | None = None
    structure: str = "auto"
    measurements: tuple[str, ...] | None = None
    target_speed: float | None = None
    target_factor: float = 1.25
    design_speeds: tuple[float, ...] | None = None
    speed_fractions: tuple[float, ...] = (0.5, 0.75, 1.0)
    min_damping: float | None = None
    decay_rate: float | None = None
    max_input: float | None = None
    initial_state: tuple[tuple[str, float], ...] = (("alpha", 0.0349),)
    h2_max: float | None = None
    tu: float = 0.05
    alpha0: tuple[float, ...] = TABLE1_AMPLITUDES
    duration: float = 300.0
    verify: bool = True
    robust: bool = False
    robust_scatter: float = 0.1
    robust_from_data: bool = False
    robust_samples: int = 100
    robust_models: int = 3
    gain_weight: float = 0.0
    objective: str | None = None
    max_stroke: float | None = None
    max_drift: float | None = None
    starts: int = 8
    seed: int = 0
    lmi_start: bool = True
    box_bound: bool = False
    relax_decay: bool | None = None

    def __post_init__(self) -> None:
        if self.relax_decay is None:  # before the default fills decay_rate in
            object.__setattr__(self, "relax_decay", self.decay_rate is None)
        if self.method is None:
            object.__setattr__(self, "method", "tune" if self.objective in (
                "max-speed", "min-energy") else "auto")
        damping, decay = REQUIREMENT_DEFAULTS[self.objective or "min-input"] \
            if (self.objective or "min-input") in REQUIREMENT_DEFAULTS else (0.02, 0.02)
        if self.min_damping is None:
            object.__setattr__(self, "min_damping", damping)
        if self.decay_rate is None:
            object.__setattr__(self, "decay_rate", decay)
        if self.method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.objective is not None and self.objective not in OBJECTIVES:
            raise InputError(f"objective must be one of {', '.join(OBJECTIVES)}, got "
                             f"{self.objective!r}", "objective")
        if self.method in ("lmi", "auto") and self.objective not in (None, "min-input"):
            raise InputError(f"the lmi method minimises its certified input peak "
                             f"(min-input); objective {self.objective} needs method tune",
                             "objective")
        if self.starts < 0:
            raise InputError(f"starts must not be negative, got {self.starts}", "starts")
        if self.start not in STARTS:
            raise InputError(f"start must be one of {', '.join(STARTS)}, got {self.start!r}")
        if not (self.energy_budget > 0 and math.isfinite(self.energy_budget)):
            raise InputError(f"energy_budget must be positive, got {self.energy_budget:g}")
        if self.evaluations is not None and self.evaluations < 1:
            raise InputError(f"evaluations must be at least 1, got {self.evaluations}")
        if self.structure not in STRUCTURES:
            raise InputError(f"structure must be one of {', '.join(STRUCTURES)}, "
                             f"got {self.structure!r}")
        if not 0.0 <= self.min_damping < 1.0:
            raise InputError(f"the minimum damping ratio must lie in [0, 1), got "
                             f"{self.min_damping:g}", "min_damping")
        for name in ("decay_rate", "tu"):
            value = getattr(self, name)
            if not (value >= 0 and math.isfinite(value)):
                raise InputError(f"{name} must be finite and not negative, got {value:g}", name)
        for name in ("target_speed", "max_input", "h2_max", "max_stroke", "max_drift"):
            value = getattr(self, name)
            if value is not None and not (value > 0 and math.isfinite(value)):
                raise InputError(f"{name} must be positive, got {value:g}", name)
        for name, top in LIMITS.items():
            values = [v for _, v in self.initial_state] if name == "initial_state" \
                else [getattr(self, name)]
            if any(v is not None and v > top for v in values):
                raise InputError(f"{name} must be at most {top:g}, got "
                                 f"{max(v for v in values if v is not None):g}", name)
        lo, hi = V_RANGE
        if self.target_speed is not None and not lo < self.target_speed <= hi:
            raise InputError(f"the target speed {self.target_speed:g} m/s lies outside the "
                             f"searched speeds {lo:g} to {hi:g} m/s", "target_speed")
        if self.design_speeds is not None:
            if not all(lo <= v <= hi for v in self.design_speeds):
                raise InputError(f"design speeds must lie in the searched speeds {lo:g} to "
                                 f"{hi:g} m/s, got {list(self.design_speeds)}", "design_speeds")
            if not 1 <= len(self.design_speeds) <= MAX_DESIGN_SPEEDS:
                raise InputError(f"{len(self.design_speeds)} design speeds; the limit is "
                                 f"{MAX_DESIGN_SPEEDS}", "design_speeds")
        if not self.initial_state or any(not (v > 0 and math.isfinite(v))
                                         for _, v in self.initial_state):
            raise InputError("the box of initial states needs positive half-widths",
                             "initial_state")
        if not (self.robust_scatter >= 0 and math.isfinite(self.robust_scatter)):
            raise InputError(f"robust_scatter must be finite and not negative, got "
                             f"{self.robust_scatter:g}", "robust_scatter")
        if self.robust_samples < 1 or self.robust_models < 0:
            raise InputError(f"robust_samples must be at least 1 and robust_models not "
                             f"negative, got {self.robust_samples} and {self.robust_models}",
                             ("robust_samples", "robust_models"))
        from ersa.robustness import MAX_SAMPLES

        if self.robust_samples > MAX_SAMPLES:
            raise InputError(f"robust_samples must be at most {MAX_SAMPLES}, got "
                             f"{self.robust_samples}", "robust_samples")
        if self.robust_models > MAX_DESIGN_SPEEDS:  # each adds a model per design speed
            raise InputError(f"robust_models must be at most {MAX_DESIGN_SPEEDS}, got "
                             f"{self.robust_models}", "robust_models")


@dataclass(frozen=True)
class Requirements:
    """Per-model requirements of a design, in the damper input's SI units."""

    decay_rate: float                      # 1/s
    min_damping: float                     # -
    max_input: tuple[float, ...]           # |u_i| bound [SI]; inf: none stated
    input_units: tuple[str, ...]
    corners: tuple[dict[str, float], ...]  # of the box of initial states
    h2_max: float | None = None

    def summary(self) -> dict:
        return {"decay_rate": self.decay_rate, "min_damping": self.min_damping,
                "max_input": list(self.max_input), "input_units": list(self.input_units),
                "initial_state_box": [dict(c) for c in self.corners], "h2_max": self.h2_max}


def box_corners(half_widths: tuple[tuple[str, float], ...]) -> tuple[dict[str, float], ...]:
    """Corners of the box |x_j| ≤ w_j up to sign (x0 and −x0 give the same ellipsoid).

    Examples
    --------
    >>> box_corners((("alpha", 0.03), ("h", 0.1)))
    ({'alpha': 0.03, 'h': 0.1}, {'alpha': 0.03, 'h': -0.1})
    """
    corners: list[dict[str, float]] = [{}]
    for k, (name, width) in enumerate(half_widths):
        signs = (1.0,) if k == 0 else (1.0, -1.0)
        corners = [{**c, name: s * width} for c in corners for s in signs]
    return tuple(corners)


def requirements(settings: DesignSettings, damper, section: Section) -> Requirements:
    """The requirements of ``settings`` for ``damper`` (its input limits by default)."""
    if settings.max_input is not None:
        limits = (settings.max_input,) * len(damper.inputs)
    else:
        limits = tuple(math.inf if v is None else float(v)
                       for v in damper.input_limits(section))
    units = tuple(damper.input_units) or ("-",) * len(damper.inputs)
    return Requirements(settings.decay_rate, settings.min_damping, limits, units,
                        box_corners(settings.initial_state), settings.h2_max)
