"""Workflows: analyses followed by their verification, as the commands run them.

A workflow sits above verification in the package's layers (README, "Package layout"): the
design of :mod:`ersa.design` is an analysis, and :mod:`ersa.verification` checks it, so the
call that does both lives here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from ersa.config import Config
from ersa.design.api import DesignResult, design_controller
from ersa.design.requirements import DesignSettings
from ersa.errors import ErsaError
from ersa.verification import verify_against_current

__all__ = ["design_and_verify", "scenario_limits"]


def design_and_verify(config: Config, damper: Any = None,
                      settings: DesignSettings | None = None,
                      progress: Callable[[str], None] | None = None) -> DesignResult:
    """Design a controller (:func:`ersa.design.design_controller`) and, when
    ``settings.verify``, verify it against the damper's current controller (or the
    uncontrolled damper): what ``ersa design`` does.

    Parameters
    ----------
    config : Config
    damper : str or Damper, optional
        A damper of ``config`` (the file's only one by default).
    settings : DesignSettings, optional
        Method, structure, requirements and the verification scenario (``alpha0``, ``tu``,
        ``duration``).
    progress : callable, optional
        Receives one line of text per stage.

    Returns
    -------
    DesignResult
        With ``verification`` filled in (:func:`ersa.verification.verify_against_current`),
        or empty when ``settings.verify`` is False; where the verification fails, the
        design all the same, with ``verification = {"failed": reason, "flags": [...]}``.
    """
    settings = settings or DesignSettings()
    current = config.resolve_damper(damper, default=True)
    if settings.method == "auto" and settings.structure != "eq12" and current is not None \
            and current.schedules():
        # a boundary that depends on the amplitude (ERA): the linear design, then the
        # nonlinear stage on the boundary and J9 (docs/design.md)
        settings = dataclasses.replace(settings, method="boundary")
    result = design_controller(config, damper, settings, progress)
    if not settings.verify:
        return result
    designed = dataclasses.replace(current, controller=result.controller)
    try:
        verification = verify_against_current(
            config, current, designed, alpha0=settings.alpha0,
            turbulence_intensity=settings.tu, duration=settings.duration,
            limits=scenario_limits(result),
            j9_at_most_current=settings.objective == "min-energy", progress=progress)
    except Exception as exc:  # noqa: BLE001 - interrupts are BaseException and pass
        # the design is computed: a verification that cannot finish is reported with it,
        # flagged, and does not discard it
        what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if not isinstance(exc, ErsaError):
            what = f"internal error, {type(exc).__name__}: {what}"
        verification = {"failed": what, "flags": [f"verification failed: {what}"]}
    return dataclasses.replace(result, verification=verification)


def scenario_limits(result: DesignResult) -> dict[str, float | None]:
    """The bounds of a design's verification scenario by signal: each input's limit, the
    stroke bound on the damper coordinates its design models keep, the drift bound on the
    free ones (the RMD rotor angle); None where no bound is stated."""
    import math

    settings, req = result.settings, result.requirements
    names = result.models[0].state_names if result.models else ()
    limits: dict[str, float | None] = {
        name: (u if math.isfinite(u) else None)
        for name, u in zip(result.models[0].input_names if result.models else (),
                           req.max_input, strict=False)}
    coordinates = {n for n in names if f"{n}_dot" in names} | {
        n[:-4] for n in names if n.endswith("_dot")}
    for c in sorted(coordinates - {"h", "alpha"}):
        limits[c] = settings.max_stroke if c in names else settings.max_drift
    return limits
