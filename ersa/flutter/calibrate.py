"""Calibration: solve for one section parameter from a known critical speed.

This is how the example's torsional frequency was obtained (docs/theory.md §11): with the
other data fixed, f_α is the value at which the bare deck with the Eq. (25) RFA
flutters at the published 39.1 m/s.
"""

from __future__ import annotations

import dataclasses
import math

from ersa.config import Config
from ersa.errors import ErsaError, InputError
from ersa.flutter.aeromodel import build_model
from ersa.flutter.statespace import MAX_SWEEP_POINTS, critical_speed
from ersa.numerics import find_root

CALIBRATABLE = ("frequency_torsional", "frequency_vertical", "inertia", "mass", "half_width",
                "damping_ratio_vertical", "damping_ratio_torsional", "static_unbalance")
"""Section parameters :func:`calibrate` can solve for."""


def calibrate(config: Config, parameter: str, target_speed: float, damper=None,
              bracket: tuple[float, float] | None = None, tol: float = 1e-6
              ) -> tuple[float, Config]:
    """The value of ``parameter`` at which the linear critical speed is ``target_speed``.

    Parameters
    ----------
    config : Config
    parameter : str
        One of :data:`CALIBRATABLE` (a field of ``[section]``), or ``"density"`` (air).
    target_speed : float
        Known critical wind speed [m/s].
    damper : optional
        As for :func:`ersa.build_model`; the bare deck by default.
    bracket : (float, float), optional
        Search interval of the parameter; by default 0.5–2 × its current value.

    Returns
    -------
    value, calibrated config

    Examples
    --------
    >>> import ersa
    >>> from ersa.flutter import calibrate
    >>> value, _ = calibrate(ersa.load_config(ersa.example_path()), "frequency_torsional", 39.1)
    >>> round(value, 4)
    0.1898
    """
    if parameter != "density" and parameter not in CALIBRATABLE:
        raise InputError(f"cannot calibrate {parameter!r}; choose one of "
                         f"{', '.join(CALIBRATABLE + ('density',))}", "parameter")
    if not (target_speed >= 1.0 and math.isfinite(target_speed)):  # the sweep's step is 1 m/s
        raise InputError(f"the critical speed must be positive, finite and at least 1 m/s, "
                         f"got {target_speed:g} m/s", "target_speed")
    if 3.0 * target_speed > MAX_SWEEP_POINTS:  # the search sweeps to 3 v in 1 m/s steps
        raise InputError(f"a critical speed of {target_speed:g} m/s is beyond the search's "
                         f"limit of {MAX_SWEEP_POINTS / 3:g} m/s", "target_speed")
    current = config.air.density if parameter == "density" else \
        getattr(config.section, parameter)

    def with_value(value: float) -> Config:
        if parameter == "density":
            return dataclasses.replace(config, air=dataclasses.replace(config.air,
                                                                       density=value))
        return dataclasses.replace(config, section=dataclasses.replace(config.section,
                                                                       **{parameter: value}))

    v_hi = 3.0 * target_speed

    def mismatch(value: float) -> float:
        result = critical_speed(build_model(with_value(value), damper),
                                v_range=(0.05 * target_speed, v_hi),
                                v_step=min(1.0, 0.1 * (v_hi - 0.05 * target_speed)), tol=1e-6)
        if result.v_crit is not None:
            return result.v_crit - target_speed
        low = result.unstable_at_lowest_speed  # below the range, or stable all through it
        return (0.05 * target_speed if low else v_hi) - target_speed

    if bracket is None:
        scale = current if current != 0 else 1.0
        bracket = (0.5 * scale, 2.0 * scale)
    lo, hi = bracket
    f_lo, f_hi = mismatch(lo), mismatch(hi)
    if f_lo * f_hi > 0:
        raise ErsaError(f"the critical speed does not pass {target_speed:g} m/s for "
                        f"{parameter} between {lo:g} and {hi:g}; give another bracket")
    found = find_root(mismatch, lo, hi, f_lo=f_lo, f_hi=f_hi, xtol=tol * abs(current or 1.0))
    if found.root is None:
        raise ErsaError(f"the critical speed is not defined for {parameter} between "
                        f"{lo:g} and {hi:g}; give another bracket")
    value = found.root
    return float(value), with_value(float(value))
