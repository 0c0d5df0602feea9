"""Description of a damper's drive train: the ``[dampers.NAME.actuator]`` table.

Every limit is optional and in the SI unit of the damper's inputs (N m/m for a torque
per unit length, N/m for a force, m for an eccentricity): saturation ``max_input``, rate
limit ``max_rate`` [unit/s], end stops ``max_stroke`` on the damper's own coordinates
[m or rad], transport ``delay`` [s], first-order lag ``time_constant`` [s], digital
control ``sample_time`` [s] with zero-order hold, and the standard deviations of the
measurement noise ``[dampers.NAME.actuator.sensor_noise]`` (by state name, seeded by
``seed``). How each one is simulated and linearised is documented in docs/actuators.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ersa.errors import ConfigError

__all__ = ["Actuator", "read_actuator", "steps_of"]

MAX_DELAY_STEPS = 2000
"""Longest delay line of a simulation, in steps of dt: the line is that many states per
input of the step function (40 s at the default dt = 0.02 s)."""

_LIMITS = ("max_input", "max_rate")
_TIMES = ("max_stroke", "delay", "time_constant", "sample_time")


@dataclass(frozen=True)
class Actuator:
    """The drive train between a controller and its damper.

    Parameters
    ----------
    max_input : tuple of float, optional
        Saturation |u_i| ≤ max_input[i] of each input, in the input's unit.
    max_rate : tuple of float, optional
        Rate limit |u̇_i| ≤ max_rate[i] [input unit / s].
    max_stroke : float, optional
        End stops at ± max_stroke on the damper's own coordinates [m or rad].
    delay : float, optional
        Pure transport delay of the control signal [s].
    time_constant : float, optional
        First-order lag T of the applied input, u̇ = (u_cmd − u) / T [s].
    sample_time : float, optional
        Period of the digital controller, with zero-order hold [s].
    sensor_noise : tuple of (str, float)
        Standard deviation of the noise added to each measured state, by state name.
    seed : int
        Seed of the noise generator (the same seed gives the same noise).
    source : str
        File of the description, named in errors.
    key : str
        Dotted key of the table, e.g. ``dampers.era.actuator``.

    Examples
    --------
    >>> from ersa.actuator import Actuator
    >>> Actuator(max_input=(4000.0, 4000.0), delay=0.04).delay
    0.04
    """

    max_input: tuple[float, ...] | None = None
    max_rate: tuple[float, ...] | None = None
    max_stroke: float | None = None
    delay: float | None = None
    time_constant: float | None = None
    sample_time: float | None = None
    sensor_noise: tuple[tuple[str, float], ...] = ()
    seed: int = 0
    source: str = "<actuator>"
    key: str = "actuator"

    def __post_init__(self) -> None:
        for name in _LIMITS:
            values = getattr(self, name)
            if values is not None:
                for value in values:
                    self._check(name, value)
        for name in _TIMES:
            value = getattr(self, name)
            if value is not None:
                self._check(name, value)
        for name, std in self.sensor_noise:
            if not (math.isfinite(std) and std >= 0):
                raise self.error(f"sensor_noise.{name}", f"must be finite and not negative, "
                                                         f"got {std}")

    def _check(self, name: str, value: float) -> None:
        if not (math.isfinite(value) and value > 0):
            raise self.error(name, f"must be positive and finite, got {value}")

    def error(self, name: str, problem: str) -> ConfigError:
        """A :class:`ConfigError` naming ``name`` inside this table."""
        return ConfigError(self.source, f"{self.key}.{name}", problem)

    def delay_steps(self, dt: float) -> int:
        """The delay as a whole number of steps of ``dt`` (0 without a delay)."""
        if self.delay is None:
            return 0
        steps = steps_of(self.delay, dt, self.error("delay", ""))
        if steps > MAX_DELAY_STEPS:  # checked before the delay line is built
            raise self.error("delay", f"{self.delay:g} s is {steps} steps of dt = {dt:g} s; "
                                      f"the limit is {MAX_DELAY_STEPS} steps")
        return steps

    def sample_steps(self, dt: float) -> int:
        """The sample time as a whole number of steps of ``dt`` (1 without sampling)."""
        if self.sample_time is None:
            return 1
        return steps_of(self.sample_time, dt, self.error("sample_time", ""))

    def bound(self, name: str, n_inputs: int) -> tuple[float, ...] | None:
        """``max_input`` or ``max_rate`` with one value per input (None: unlimited)."""
        values = getattr(self, name)
        if values is None or len(values) == n_inputs:
            return values
        if len(values) == 1:
            return values * n_inputs
        raise self.error(name, f"give one value or {n_inputs} (one per input), got "
                               f"{len(values)}")

    def summary(self) -> dict[str, Any]:
        """The description as plain data (for reports)."""
        return {"max_input": None if self.max_input is None else list(self.max_input),
                "max_rate": None if self.max_rate is None else list(self.max_rate),
                "max_stroke": self.max_stroke, "delay": self.delay,
                "time_constant": self.time_constant, "sample_time": self.sample_time,
                "sensor_noise": dict(self.sensor_noise), "seed": self.seed}


def steps_of(duration: float, dt: float, error: ConfigError) -> int:
    """``duration`` / ``dt`` as a whole number ≥ 1, or ``error`` (its key kept) naming the
    step."""
    ratio = duration / dt
    if not math.isfinite(ratio) or ratio > 1e15:
        raise ConfigError(error.source, error.key, f"{duration:g} s is {ratio:.3g} steps of "
                                                   f"dt = {dt:g} s: far too many")
    steps = int(round(ratio))
    if steps < 1 or abs(ratio - steps) > 1e-9 * max(1.0, ratio):
        raise ConfigError(error.source, error.key,
                          f"{duration:g} s is not a whole number of simulation steps "
                          f"dt = {dt:g} s ({ratio:.6g} steps); choose dt dividing it")
    return steps


def read_actuator(reader: Any, n_inputs: int, coordinates: tuple[str, ...] = ()) -> Actuator:
    """Build an :class:`Actuator` from a ``[dampers.NAME.actuator]`` table.

    Parameters
    ----------
    reader : ersa.config.TableReader
        The table.
    n_inputs : int
        Number of the damper's inputs (length of a list ``max_input`` or ``max_rate``).
    coordinates : tuple of str
        The damper's own coordinates, which ``max_stroke`` limits.
    """
    values: dict[str, Any] = {}
    for name in _LIMITS:
        if reader.has(name):
            raw = reader.raw(name)
            if isinstance(raw, list):
                array = reader.array(name, (None,), check="positive")
                if array.size not in (1, n_inputs):
                    raise reader.error(name, f"give one value or {n_inputs} (one per input), "
                                             f"got {array.size}")
                values[name] = tuple(float(x) for x in array)
            else:
                values[name] = (reader.number(name, "positive"),)
    for name in _TIMES:
        values[name] = reader.number(name, "positive", None)
    if values["max_stroke"] is not None and not coordinates:
        raise reader.error("max_stroke", "this damper has no coordinate of its own to stop; "
                                         "limit its input with max_input")
    noise_reader = reader.table("sensor_noise", optional=True)
    noise: list[tuple[str, float]] = []
    if noise_reader is not None:
        for name in list(noise_reader.data):
            noise.append((name, noise_reader.number(name, "nonnegative")))
        noise_reader.finish()
    seed = reader.raw("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise reader.error("seed", f"must be a whole number ≥ 0, got {seed!r}")
    reader.finish()
    return Actuator(**values, sensor_noise=tuple(noise), seed=seed, source=reader.source,
                    key=reader.path)
