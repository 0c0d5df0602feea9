"""Preliminary design of a damper in the bridge (Section 5, docs/theory.md §12).

The deck's torsional mode is taken as a half sine over the span L, so a generalised
quantity is the per-length value times L/2 (∫₀ᴸ sin²(πx/L) dx = L/2): masses, torques,
energies and powers alike. From a scenario's (or given) criteria it gives the lumped
damper mass, the mean power E_c / T · L/2 and the peak power max|W_c| · L/2, and sizes the
motors of a rotating device: the gear ratio that the motor's top speed allows at the
peak rate J12, and the number of motors that then delivers the generalised peak torque
J11 · L/2 of one actuator.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ersa.config import Config
from ersa.errors import ErsaError, InputError
from ersa.models.damper import Damper


@dataclass(frozen=True)
class Motor:
    """An electric motor: peak torque [N m] and top speed [rpm] (default ABB M3BP 400 LKC)."""

    torque: float = 3.2 * 4547.0
    speed_rpm: float = 1491.0

    def __post_init__(self) -> None:
        for name, value in (("motor_torque", self.torque), ("motor_speed", self.speed_rpm)):
            if not (value > 0 and math.isfinite(value)):
                raise InputError(f"the motor's {name.split('_')[1]} must be positive and "
                                 f"finite, got {value:g}", name)

    @property
    def speed(self) -> float:
        """Top speed [rad/s]."""
        return self.speed_rpm * 2 * math.pi / 60


def generalised(per_length: float, span: float) -> float:
    """A per-length quantity of the half-sine mode over ``span`` [m]: value · L/2."""
    return per_length * span / 2


@dataclass(frozen=True, eq=False)
class DeviceDesign:
    """The preliminary design of one damper."""

    damper: str
    span: float
    mass: float                     # lumped mass of one actuator [kg]
    mean_power: float               # [W]
    peak_power: float               # [W]
    criteria: dict[str, float]      # the J9–J12 used, per length
    duration: float
    torque: float | None = None     # generalised peak torque of one actuator [N m]
    rate: float | None = None       # peak rate [rad/s]
    gear: float | None = None
    motors: int | None = None       # per actuator
    motor_speed_rpm: float | None = None  # needed at the peak rate
    motor: Motor | None = None
    source: str = "scenario"
    notes: list[str] = field(default_factory=list)
    span_model: bool = False        # J9 [J], J10 [W] are the deck's totals (docs/span.md)

    def summary(self) -> dict:
        return {"damper": self.damper, "span": self.span, "mass_kg": self.mass,
                "mean_power_W": self.mean_power, "peak_power_W": self.peak_power,
                "torque_Nm": self.torque, "rate_rad_s": self.rate, "gear": self.gear,
                "motors_per_actuator": self.motors, "motor_speed_rpm": self.motor_speed_rpm,
                "criteria": self.criteria, "duration": self.duration, "source": self.source,
                "span_model": self.span_model, "notes": self.notes}

    def report(self) -> str:
        per = "" if self.span_model else "/m"
        lines = [f"{self.damper} over a span of {self.span:g} m "
                 f"({'span model' if self.span_model else 'half-sine torsional mode'}):",
                 f"  lumped damper mass      {self.mass / 1e3:10.2f} t",
                 f"  mean power              {self.mean_power / 1e6:10.3f} MW "
                 f"(J9 = {self.criteria['J9']:.4g} J{per} in {self.duration:g} s)",
                 f"  peak power              {self.peak_power / 1e6:10.3f} MW "
                 f"(J10 = {self.criteria['J10']:.4g} W{per})"]
        if self.torque is not None:
            lines += [f"  peak torque             {self.torque / 1e6:10.3f} MN m per actuator",
                      f"  gear {self.gear:g}:1, {self.motors} motor(s) per actuator, "
                      f"{self.motor_speed_rpm:.0f} rpm at the peak rate "
                      f"({self.rate:.3g} rad/s)"]
        return "\n".join(lines + [f"  note: {n}" for n in self.notes])


def actuator_length(config: Config, damper: Damper) -> float:
    """A span model's deck length [m] that one actuator's per-length values are
    multiplied by (docs/span.md): ℓ of a device at a station, or ∫ ψ² dx of a damper
    distributed with the shape ψ (max |ψ| = 1), which is L/2 for a half sine over the
    span, Section 5's rule."""
    from ersa.flutter.aeromodel import build_model
    from ersa.models.modal import _distributed_points
    from ersa.structure import Placement

    info = build_model(config, damper, aerodynamics=False).modal
    placement = info.placement or Placement()
    if not placement.distributed:
        return placement.length
    _, weights = _distributed_points(config.structure, placement)
    return float(np.sum(weights * np.asarray(info.shape) ** 2))


def _check_finite(span: float, **totals: float) -> None:
    """Derived totals must be numbers: a span of 1e308 m overflows them."""
    for what, value in totals.items():
        if not math.isfinite(value):
            raise InputError(f"the {what.replace('_', ' ')} of the design is not finite "
                             f"over a span of {span:g} m", "span")


def preliminary_design(config: Config, damper: str | Damper | None,
                       span: float | None = None, *,
                       motor: Motor | None = None, gear: float | None = None,
                       turbulence_intensity: float = 0.2, duration: float = 300.0,
                       given: dict[str, float] | None = None,
                       progress: Callable[[str], None] | None = None) -> DeviceDesign:
    """Generalised mass, mean and peak power and motors of ``damper`` over ``span``.

    The criteria J9–J12 come from ``given`` where present, the rest from a 300 s scenario
    at 35 m/s and ``turbulence_intensity``.

    Parameters
    ----------
    config : Config
    damper : str, Damper or None
        A damper of ``config`` by name or a description; None for the file's only damper.
    span : float or None
        Span L [m] of the half-sine torsional mode of a section model. A span model
        (``[structure]``) takes none: its scenario's powers are the whole deck's, and a
        device's mass and torque are its per-length values times
        :func:`actuator_length` (docs/span.md).
    motor : Motor, optional
        The motor (default ABB M3BP 400 LKC).
    gear : float, optional
        Gear ratio; by default the largest that the motor's top speed allows.
    turbulence_intensity : float
        Tu [-] of the scenario that gives the criteria not in ``given``.
    duration : float
        Length of that scenario [s].
    given : dict, optional
        Criteria J9 [J/m], J10 [W/m], J11, J12 to use instead of a scenario's (J9 [J]
        and J10 [W] on a span model, whose criteria are the deck's totals).
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    DeviceDesign

    Examples
    --------
    >>> import ersa
    >>> from ersa.device import preliminary_design
    >>> config = ersa.load_config(ersa.example_path())
    >>> d = preliminary_design(config, "era", 1624, gear=80,
    ...                        given={"J9": 5.07e4, "J10": 0.18e4, "J11": 4039, "J12": 1.41})
    >>> round(d.mass / 1e3, 2), round(d.mean_power / 1e6, 2), d.motors
    (144.54, 0.14, 3)
    """
    modal = config.structure is not None
    if modal and span is not None:
        raise InputError(f"{config.source}: a span model gives its own span "
                         f"({config.structure.span:g} m): leave out --span", "span")
    if not modal and span is None:
        raise InputError("a section model needs the span of its half-sine mode (--span)",
                         "span")
    if modal:
        span = config.structure.span
    if not (span > 0 and math.isfinite(span)):
        raise InputError(f"the span must be positive, got {span:g}", "span")
    if not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"the duration must be positive, got {duration:g}", "duration")
    if gear is not None and not (gear > 0 and math.isfinite(gear)):
        raise InputError(f"the gear ratio must be positive, got {gear:g}", "gear")
    for key, value in (given or {}).items():
        if not math.isfinite(value) or value < 0 or (key == "J12" and value == 0):
            raise InputError(f"{key} must be finite and positive, got {value:g}", key.lower())
    damper_obj = config.resolve_damper(damper, default=True)
    if damper_obj is None:
        raise ErsaError(f"{config.source}: dampers: name the damper to design")
    criteria = dict(given or {})
    source = "given"
    if any(k not in criteria for k in ("J9", "J10", "J11", "J12")):
        from ersa.scenarios import Scenario, run_scenario

        if progress:
            progress(f"scenario: {damper_obj.name}, Tu = {100 * turbulence_intensity:g} %, "
                     f"{duration:g} s")
        result = run_scenario(config, damper_obj, Scenario(
            turbulence_intensity=turbulence_intensity, duration=duration))
        for key in ("J9", "J10", "J11", "J12"):
            criteria.setdefault(key, result.criteria[key])
        source = "scenario" if not given else "given and scenario"
    per_length = getattr(damper_obj, "mass", damper_obj.total_mass)
    if modal:  # the scenario's powers are the deck's totals; one actuator is ℓ long
        length = actuator_length(config, damper_obj)
        mass, mean_power, peak_power = (per_length * length, criteria["J9"] / duration,
                                        criteria["J10"])
    else:  # Section 5: the half-sine's generalised values, per-length × L/2
        length = span / 2
        mass, mean_power, peak_power = (generalised(per_length, span),
                                        generalised(criteria["J9"] / duration, span),
                                        generalised(criteria["J10"], span))
    design = dict(damper=damper_obj.name, span=span, mass=mass, mean_power=mean_power,
                  peak_power=peak_power, criteria=criteria, duration=duration, source=source,
                  span_model=modal)
    _check_finite(span, mass=mass, mean_power=design["mean_power"],
                  peak_power=design["peak_power"])
    rotating = bool(getattr(damper_obj, "coordinates", ()))
    if not rotating:
        return DeviceDesign(**design, notes=["no rotating actuator: motors not sized"])
    motor = motor or Motor()
    torque = criteria["J11"] * length
    rate = criteria["J12"]
    if gear is None:
        ratio = motor.speed / rate if rate > 0 else 1.0
        if not math.isfinite(ratio):
            raise InputError(f"a peak rate J12 of {rate:g} rad/s is too small to size a gear",
                             "j12")
        gear = float(max(1, math.floor(ratio)))
    notes = []
    needed_rpm = rate * gear * 60 / (2 * math.pi)
    if needed_rpm > motor.speed_rpm * (1 + 1e-9):
        notes.append(f"gear {gear:g}:1 needs {needed_rpm:.0f} rpm, above the motor's "
                     f"{motor.speed_rpm:g} rpm")
    share = torque / (motor.torque * gear)
    _check_finite(span, torque=torque, motor_speed=needed_rpm, motors=share)
    motors = math.ceil(share - 1e-9)
    return DeviceDesign(**design, torque=torque, rate=rate, gear=gear, motors=motors,
                        motor_speed_rpm=needed_rpm, motor=motor, notes=notes)
