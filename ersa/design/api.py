"""``ersa design``: one call from a description to a verified controller (docs/design.md).

:func:`design_controller` builds the design models (:mod:`ersa.design.model`), runs the
chosen method (``lmi`` here, ``tune`` in :mod:`ersa.design.tune` when present), computes
the linear critical speed of the result by state space and by p-k. The verification that
follows in ``ersa design`` (:func:`ersa.workflows.design_and_verify`) is a layer above:
design is an analysis, verification checks it.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ersa.config import Config
from ersa.design.model import LinearModel, design_models
from ersa.design.requirements import V_RANGE, DesignSettings, Requirements, requirements
from ersa.errors import ErsaError, InputError
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.flutter.aeromodel import build_model
from ersa.lmi.multimodel import SynthesisInfeasible


@dataclass(frozen=True, eq=False)
class DesignResult:
    """A designed controller with its account (what ``ersa design --json`` prints)."""

    damper: str
    controller: Any
    status: str
    objective: dict
    constraints: tuple[dict, ...]
    critical_speed: dict
    solve_seconds: float
    requirements: Requirements
    settings: DesignSettings
    models: tuple[LinearModel, ...]
    verification: dict = field(default_factory=dict)
    robust: dict | None = None

    def summary(self) -> dict:
        return {"damper": self.damper, "controller": self.controller.to_table(),
                "status": self.status, "objective": self.objective,
                "constraints": list(self.constraints), "critical_speed": self.critical_speed,
                "solve_seconds": self.solve_seconds,
                "requirements": self.requirements.summary(),
                "design_models": [m.label for m in self.models],
                "verification": self.verification, "robust": self.robust}


def linear_critical_speeds(config: Config, damper, *, with_pk: bool = True) -> dict:
    """The least linear critical speed over the damper's operating points, by state space
    (on the RFA) and by p-k (on the derivatives; ``with_pk=False``: None) [m/s]."""
    model = build_model(config, damper)
    ss, pk = [], []
    for _, point in damper.operating_points():
        result = critical_speed(model, v_range=V_RANGE, state=model.initial_state(**point))
        ss.append(result.v_crit)
        if not with_pk:
            continue
        gammas = [v for k, v in point.items() if k.startswith("gamma")]
        pk.append(pk_critical_speed(config, damper, v_range=V_RANGE,
                                    gamma=gammas[0] if gammas else None).v_crit)
    def least(values):
        known = [v for v in values if v is not None]
        return min(known) if known else None
    return {"statespace": least(ss), "pk": least(pk)}


def design_controller(config: Config, damper: Any = None,
                      settings: DesignSettings | None = None,
                      progress: Callable[[str], None] | None = None) -> DesignResult:
    """Design a controller for ``damper`` (unverified: :func:`ersa.workflows.design_and_verify`
    adds the verification that ``settings.verify`` asks for).

    Parameters
    ----------
    config : Config
    damper : str or Damper, optional
        A damper of ``config`` (the file's only one by default).
    settings : DesignSettings, optional
        Method, structure and requirements; the defaults of :class:`DesignSettings`.
    progress : callable, optional
        Receives one line of text per stage.

    Raises
    ------
    ersa.lmi.multimodel.SynthesisInfeasible
        Naming the requirement that failed and the best feasible value.

    Examples
    --------
    >>> import ersa
    >>> from ersa.design import DesignSettings, design_controller
    >>> config = ersa.load_config(ersa.example_path())
    >>> result = design_controller(config, "memd", DesignSettings(verify=False))
    >>> result.status, result.critical_speed["statespace"] > 1.15 * 39.1
    ('optimal', True)
    """
    settings = settings or DesignSettings()
    say = progress or (lambda _text: None)
    damper_obj = config.resolve_damper(damper, default=True)
    if damper_obj is None or not damper_obj.inputs:
        raise ErsaError(f"{config.source}: dampers: a design needs a damper with inputs")
    passive = dataclasses.replace(damper_obj, controller=None)
    v_passive = linear_critical_speeds(config, passive)["statespace"]
    target = settings.target_speed
    if target is None:
        if v_passive is None:
            raise ErsaError(f"{damper_obj.name}: the uncontrolled structure does not flutter "
                            f"below {V_RANGE[1]:g} m/s; give --target-speed")
        target = settings.target_factor * v_passive
    speeds = settings.design_speeds or tuple(f * target for f in settings.speed_fractions)
    if max(speeds) > V_RANGE[1]:  # the default target, from the uncontrolled speed
        raise InputError(f"the design speeds reach {max(speeds):g} m/s, beyond the searched "
                         f"speeds {V_RANGE[0]:g} to {V_RANGE[1]:g} m/s", "target_speed")
    # the native structure of a damper that schedules (ERA): one gain per vertex of ρ
    scheduled = settings.structure == "native" and damper_obj.schedules()
    if scheduled and {p[0] for p in damper_obj.operating_points()} != {1.0, -1.0}:
        raise ErsaError(f"{damper_obj.name}: a scheduled design needs operating points at "
                        "rho = +1 and -1")
    say(f"design models: {len(speeds)} speeds up to {max(speeds):.1f} m/s"
        + (", scheduled over rho = +1, -1" if scheduled else ""))
    models = design_models(config, passive, speeds=list(speeds),
                           measurements=settings.measurements)
    perturbed = []
    if settings.robust:
        perturbed = _perturbed_aero(config, damper_obj, settings, say)
        models += _perturbed_models(config, passive, perturbed, speeds, models)
    req = requirements(settings, damper_obj, config.section)
    start = time.perf_counter()
    if settings.method == "lmi":
        from ersa.design.lmi import lmi_design

        say(f"lmi: {len(models)} models, min damping {req.min_damping:g}, decay "
            f"{req.decay_rate:g} 1/s, |u| <= {', '.join(f'{u:g}' for u in req.max_input)}")
        try:
            result = lmi_design(models, req, scheduled=scheduled)
        except SynthesisInfeasible as exc:
            if exc.requirement == "stability" and damper_obj.schedules() and not scheduled:
                raise SynthesisInfeasible(exc.requirement, exc.requested, exc.feasible,
                                          "one gain for every vertex of rho: try "
                                          "--structure native") from None
            raise
        controller, constraints = result.controller, result.constraints
        status = result.synthesis.status
        objective = _objective(result.synthesis.input_peaks, req)
    else:
        controller, status, objective, constraints = _tune(models, settings, damper_obj, req,
                                                           config.section)
    solve_seconds = time.perf_counter() - start
    designed = dataclasses.replace(damper_obj, controller=controller)
    say("linear critical speed: state space and p-k")
    speeds_found = linear_critical_speeds(config, designed)
    speeds_found.update({"passive": v_passive, "target": target})
    robust = None
    if settings.robust:
        robust = _robust_summary(config, designed, perturbed, settings, speeds_found)
    return DesignResult(damper_obj.name, controller, status, objective, tuple(constraints),
                        speeds_found, solve_seconds, req, settings, tuple(models), {}, robust)


def _perturbed_aero(config: Config, current, settings: DesignSettings,
                    say: Callable[[str], None]) -> list:
    """The perturbed aerodynamics of a robust design, found on the damper's current
    controller (or the uncontrolled damper): worst case, corner, lowest samples."""
    from ersa.robustness import RobustnessSettings, robust_models

    study = RobustnessSettings(scatter=settings.robust_scatter,
                               from_data=settings.robust_from_data,
                               samples=settings.robust_samples, v_range=V_RANGE)
    say(f"robust: {settings.robust_samples} samples, worst case and corner on the "
        f"{'current controller' if current.controller is not None else 'uncontrolled damper'}")
    return robust_models(config, current, study, lowest=settings.robust_models)


def _perturbed_models(config: Config, passive, perturbed, speeds, nominal) -> list:
    """The design models of each perturbed aerodynamics at the design speeds, labelled
    by it, on the nominal models' states and measurements."""
    out = []
    for aero in perturbed:
        for model in design_models(aero.config(config), passive, speeds=list(speeds),
                                   measurements=nominal[0].measurement_names):
            if model.state_names != nominal[0].state_names:
                raise ErsaError(f"{passive.name}: the {aero.label} aerodynamics keep other "
                                f"states ({', '.join(model.state_names)}) than the nominal")
            out.append(dataclasses.replace(model, aero=aero.label))
    return out


def _robust_summary(config: Config, designed, perturbed, settings: DesignSettings,
                    nominal: dict) -> dict:
    """The perturbations used and the design's state-space critical speed on each."""
    from ersa.robustness import DERIVATIVES

    rows = []
    for aero in perturbed:
        v = linear_critical_speeds(aero.config(config), designed, with_pk=False)
        rows.append({"label": aero.label, "v_crit_current": aero.v_crit,
                     "v_crit_design": v["statespace"],
                     "coefficients": {name: aero.coefficients[j].tolist()
                                      for j, name in enumerate(DERIVATIVES)}})
    found = [r["v_crit_design"] for r in rows if r["v_crit_design"] is not None]
    return {"scatter": "from data" if settings.robust_from_data else settings.robust_scatter,
            "samples": settings.robust_samples,
            "v_crit_nominal": nominal["statespace"],
            "v_crit_least_perturbed": min(found) if found else None,
            "perturbations": rows}


def _objective(peaks, req: Requirements) -> dict:
    """What the lmi method minimises: the certified input peak on the initial-state box."""
    import numpy as np

    limits = np.asarray(req.max_input)
    if np.isfinite(limits).any():
        finite = np.isfinite(limits)
        return {"name": "certified peak |u_i| / u_max,i on the box of initial states",
                "value": float(np.max(np.asarray(peaks)[finite] / limits[finite]))}
    return {"name": f"certified peak |u| [{req.input_units[0]}] on the box of initial states",
            "value": float(np.max(peaks))}


def _tune(models, settings: DesignSettings, damper_obj, req: Requirements, section):
    if importlib.util.find_spec("ersa.design.tune") is None:
        raise ErsaError("--method tune needs ersa.design.tune, which this installation does "
                        "not have; use --method lmi")
    from ersa.design.tune import design_tune

    outcome = design_tune(models, settings, damper_obj, section, req)
    return (outcome["controller"], outcome["status"], outcome["objective"],
            outcome["constraints"])
