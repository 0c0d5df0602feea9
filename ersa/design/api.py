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
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ersa.config import Config
from ersa.design.model import LinearModel, design_models
from ersa.design.requirements import V_RANGE, DesignSettings, Requirements, requirements
from ersa.errors import ErsaError, InputError, SynthesisInfeasible
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.flutter.aeromodel import build_model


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
    boundary: dict | None = None

    def summary(self) -> dict:
        return {"damper": self.damper, "controller": self.controller.to_table(),
                "status": self.status, "objective": self.objective,
                "constraints": list(self.constraints), "critical_speed": self.critical_speed,
                "solve_seconds": self.solve_seconds,
                "requirements": self.requirements.summary(),
                "design_models": [m.label for m in self.models],
                "verification": self.verification, "robust": self.robust,
                "boundary": self.boundary}


def linear_critical_speeds(config: Config, damper, *, with_pk: bool = True) -> dict:
    """The least linear critical speed over the damper's operating points, by state space
    (on the RFA) and by p-k (on the derivatives; ``with_pk=False``: None) [m/s], and the
    least static divergence speed by state space (``"divergence"``, None if none below
    the searched range's end)."""
    model = build_model(config, damper)
    ss, pk, div = [], [], []
    for _, point in damper.operating_points():
        result = critical_speed(model, v_range=V_RANGE, state=model.initial_state(**point))
        ss.append(result.v_crit)
        div.append(result.v_divergence)
        if not with_pk:
            continue
        gammas = [v for k, v in point.items() if k.startswith("gamma")]
        pk.append(pk_critical_speed(config, damper, v_range=V_RANGE,
                                    gamma=gammas[0] if gammas else None).v_crit)
    def least(values):
        known = [v for v in values if v is not None]
        return min(known) if known else None
    return {"statespace": least(ss), "pk": least(pk), "divergence": least(div)}


DIVERGENCE_FACTOR = 0.95
"""Share of the static divergence speed the default target stays below (docs/design.md)."""


def acts_on_divergence(config: Config, damper) -> bool:
    """Whether the damper's inputs can hold a static rotation of the deck: a steady state
    ẋ = A x + B u = 0 of the open loop without air, every coordinate of the damper at
    rest, with a deck coordinate not zero (α or h on a section, a modal coordinate on a span
    model: a moving mass whose weight is shifted, as MEMD's). A reaction-type
    damper (ERA's arms, RMD's rotor, a tuned mass on a spring pushed by a force between
    deck and mass) cannot: a steady torque spins its free coordinate up, so it cannot raise
    the static divergence speed, only damp the oscillating modes around it."""
    from scipy.linalg import null_space

    from ersa.models.linear import open_loop

    model = build_model(config, dataclasses.replace(damper, controller=None),
                        aerodynamics=False)
    point = damper.operating_points()[0][1]
    A, B, _, _ = open_loop(model, 0.0, model.initial_state(**point))
    N = null_space(np.hstack([A, B]))
    if not N.size:
        return False
    # the deck's coordinates: h and α on a section, the modal coordinates on a span model
    deck = [model.index(c) for c in model.coordinate_names if c not in damper.coordinates]
    return bool(np.max(np.abs(N[deck]) / np.max(np.abs(N), axis=0)) > 1e-9)


def default_target(config: Config, passive, settings: DesignSettings,
                   uncontrolled: dict | None = None) -> tuple[float, str]:
    """The target speed [m/s] of a design and the bound that set it.

    ``settings.target_speed`` when given; else the lower of ``settings.target_factor`` ×
    the uncontrolled critical speed and :data:`DIVERGENCE_FACTOR` × the static divergence
    speed, the latter unless the damper can act on divergence
    (:func:`acts_on_divergence`).

    Returns
    -------
    (float, str)
        The target and, in words, which bound was used.
    """
    if settings.target_speed is not None:
        return settings.target_speed, "given"
    uncontrolled = uncontrolled or linear_critical_speeds(config, passive)
    v_crit, v_div = uncontrolled["statespace"], uncontrolled["divergence"]
    if v_crit is None:
        raise ErsaError(f"{passive.name}: the uncontrolled structure does not flutter "
                        f"below {V_RANGE[1]:g} m/s; give --target-speed")
    bounds = [(settings.target_factor * v_crit,
               f"{settings.target_factor:g} x the uncontrolled critical speed {v_crit:.2f} m/s")]
    if v_div is not None and not acts_on_divergence(config, passive):
        bounds.append((DIVERGENCE_FACTOR * v_div,
                       f"{DIVERGENCE_FACTOR:g} x the static divergence speed {v_div:.2f} m/s, "
                       f"which {passive.name} cannot raise (no steady input holds a rotation)"))
    return min(bounds)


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
    ersa.design.SynthesisInfeasible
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
    if settings.method == "boundary":
        return _boundary_design(config, damper, settings, progress)
    say = progress or (lambda _text: None)
    damper_obj = config.resolve_damper(damper, default=True)
    if damper_obj is None or not damper_obj.inputs:
        raise ErsaError(f"{config.source}: dampers: a design needs a damper with inputs")
    passive = dataclasses.replace(damper_obj, controller=None)
    if settings.structure == "auto":  # the structure that works: ERA schedules over ρ
        settings = dataclasses.replace(
            settings, structure="native" if damper_obj.schedules() else "state-feedback")
    uncontrolled = linear_critical_speeds(config, passive)
    v_passive = uncontrolled["statespace"]
    target, bound = default_target(config, passive, settings, uncontrolled)
    say(f"target {target:.1f} m/s: {bound}")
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
    # the ERA preset (eq12) poses its vertex LMIs on ERA's own normalised model
    models = [] if settings.structure == "eq12" else design_models(
        config, passive, speeds=list(speeds), measurements=settings.measurements)
    perturbed = []
    if settings.robust:
        perturbed = _perturbed_aero(config, damper_obj, settings, say)
        models += _perturbed_models(config, passive, perturbed, speeds, models)
    req = requirements(settings, damper_obj, config.section)
    relax_note = ""  # the default decay, relaxed where a PBH certificate proves it unmet
    start = time.perf_counter()
    if settings.structure == "eq12":
        controller, status, objective, constraints = _eq12(config, damper_obj, settings,
                                                          req, say)
    elif settings.method in ("lmi", "auto"):
        from ersa.design.lmi import unreached_mode

        say(f"lmi: {len(models)} models, min damping {req.min_damping:g}, decay "
            f"{req.decay_rate:g} 1/s, |u| <= {', '.join(f'{u:g}' for u in req.max_input)}")
        try:
            unreached_mode(models, req)  # a PBH certificate: no feedback can meet the request
        except SynthesisInfeasible as exc:
            req, relax_note = _relaxed_for_unreached(models, req, settings, exc)
            say(f"lmi: {relax_note}")
        try:
            result, req_lmi = _lmi_stage(models, req, scheduled, settings, damper_obj,
                                         speeds, uncontrolled["divergence"], config,
                                         passive, say)
        except SynthesisInfeasible as exc:
            if settings.method != "auto" or exc.proven or req.h2_max is not None \
                    or settings.robust:  # the tuner bounds no H2 norm
                raise
            # no certificate is not a proof: a common Lyapunov matrix over every design
            # model and an invariant ellipsoid around the box are sufficient conditions
            # only. auto tunes on the same requirements, the input limit included (the
            # free response from the box, and the scenario's expected peak)
            controller, status, objective, constraints = _auto_tune(
                models, settings, damper_obj, req, config, say, exc)
        else:
            controller, constraints = result.controller, result.constraints
            status = result.synthesis.status
            objective = _objective(result.synthesis.input_peaks, req_lmi)
            if settings.method == "auto" and req_lmi.corners != req.corners and \
                    req.h2_max is None and not settings.robust:
                # certified only on a smaller box: a gain may hold the damper's limit on
                # the whole box, which the ellipsoid cannot show; tune for one
                tuned = _auto_tune(models, settings, damper_obj, req, config, say, None)
                if tuned is not None:
                    controller, status, objective, constraints = tuned
                    status += (f"; the lmi design certifies the input limit only on "
                               f"{_box(req_lmi)}")
                else:
                    req = req_lmi
            else:
                req = req_lmi
    else:
        controller, status, objective, constraints = _tune(models, settings, damper_obj, req,
                                                           config, say)
    solve_seconds = time.perf_counter() - start
    if relax_note:
        status = f"{status}; {relax_note}"
    designed = dataclasses.replace(damper_obj, controller=controller)
    say("linear critical speed: state space and p-k")
    speeds_found = linear_critical_speeds(config, designed)
    speeds_found.update({"passive": v_passive, "target": target, "target_bound": bound,
                         "passive_divergence": uncontrolled["divergence"]})
    robust = None
    if settings.robust:
        robust = _robust_summary(config, designed, perturbed, settings, speeds_found)
    return DesignResult(damper_obj.name, controller, status, objective, tuple(constraints),
                        speeds_found, solve_seconds, req, settings, tuple(models), {}, robust)


def _relaxed_for_unreached(models, req: Requirements, settings: DesignSettings,
                           proof: SynthesisInfeasible) -> tuple[Requirements, str]:
    """The requirements where the PBH test proved the default decay rate unreachable: a
    stable mode that the damper's inputs do not reach (or its measurements do not see)
    keeps its own decay under any feedback. With ``settings.relax_decay`` (no decay rate
    asked), the decay becomes the least over the design models of
    :func:`ersa.design.tune.relaxed_decay` (half the open loop's slowest stable decay),
    if the test then passes; else ``proof`` is raised (the damping, or stability, is what
    cannot be met, or the decay was asked)."""
    from ersa.design.lmi import unreached_mode
    from ersa.design.tune import relaxed_decay

    if not settings.relax_decay:
        raise proof
    decay = min(relaxed_decay(m.A, req.decay_rate) for m in models)
    if decay >= req.decay_rate:
        raise proof
    relaxed = dataclasses.replace(req, decay_rate=decay)
    try:
        unreached_mode(models, relaxed)
    except SynthesisInfeasible:
        raise proof from None
    return relaxed, (f"the default decay rate {req.decay_rate:g} 1/s cannot be met ("
                     f"{proof.detail}); relaxed to {decay:.3g} 1/s, half the open loop's "
                     "slowest stable decay")


def _lmi_stage(models, req: Requirements, scheduled: bool, settings: DesignSettings,
               damper_obj, speeds, v_divergence: float | None, config: Config, passive,
               say: Callable[[str], None]):
    """The LMI design, and the refusal in the words of the physics that limits it.

    When the damper's own input limit (no ``max_input`` asked) cannot be certified on the
    box of initial states, the design is certified on the largest box it allows instead:
    the LMIs are linear, so the least certified peak scales with the box. That smaller box
    is reported (progress line, ``requirements``); an asked ``max_input`` is never relaxed.
    """
    from ersa.design.lmi import lmi_design

    try:
        return lmi_design(models, req, scheduled=scheduled), req
    except SynthesisInfeasible as exc:
        first = exc
    limits = [u for u in req.max_input if math.isfinite(u)]
    if first.requirement == "max_input" and settings.max_input is None and \
            first.feasible and limits and not first.proven:
        factor, least, current = 1.0, first.feasible, req
        for _ in range(4):  # the least peak scales with the box, up to the solver's margins
            scale = 0.98 * max(limits) / least
            smaller = dataclasses.replace(req, corners=tuple(
                {k: v * factor * scale for k, v in c.items()} for c in req.corners))
            say(f"the input limit of {damper_obj.name} "
                f"({', '.join(f'{u:g}' for u in limits)} {req.input_units[0]}) is not "
                f"certified on {_box(current)} (least certified peak {least:.4g}): "
                f"trying {_box(smaller)}")
            factor, current = factor * scale, smaller
            try:
                return lmi_design(models, smaller, scheduled=scheduled), smaller
            except SynthesisInfeasible as exc:
                if exc.requirement != "max_input" or not exc.feasible:
                    break
                least = exc.feasible
    hint = first.detail
    if first.requirement == "stability" and damper_obj.schedules() and not scheduled:
        hint = "one gain for every vertex of rho: try --structure native"
    if v_divergence is not None and max(speeds) > DIVERGENCE_FACTOR * v_divergence * \
            (1 + 1e-9) and not acts_on_divergence(config, passive):
        hint += (f"; the target {max(speeds):.1f} m/s lies beyond {DIVERGENCE_FACTOR:g} x "
                 f"the static divergence speed {v_divergence:.2f} m/s, which "
                 f"{damper_obj.name} cannot raise")
    if first.requirement == "max_input":
        hint += (f"; the input limit of {damper_obj.name} "
                 f"({', '.join(f'{u:g}' for u in req.max_input)} {req.input_units[0]}) "
                 "is what limits this design")
    raise SynthesisInfeasible(first.requirement, first.requested, first.feasible, hint,
                              first.proven) from None


def _box(req: Requirements) -> str:
    """The box of initial states in words, e.g. ``|alpha| <= 0.0349``."""
    return ", ".join(f"|{k}| <= {abs(v):.4g}" for k, v in req.corners[0].items())


def _boundary_design(config: Config, damper: Any, settings: DesignSettings,
                     progress: Callable[[str], None] | None) -> DesignResult:
    """``--method boundary``: the nonlinear stage (:func:`ersa.design.nonlinear.boundary_stage`)
    from ``settings.start``: the current controller, the linear design (``lmi`` in the
    damper's own structure: one gain per vertex of ρ for a damper that schedules), or
    (``"auto"``) the better of the two; the linear design alone without a controller."""
    from ersa.design.nonlinear import boundary_stage, stage_settings

    say = progress or (lambda _text: None)
    damper_obj = config.resolve_damper(damper, default=True)
    if damper_obj is None or not damper_obj.inputs:
        raise ErsaError(f"{config.source}: dampers: a design needs a damper with inputs")
    if settings.start == "current" and damper_obj.controller is None:
        raise ErsaError(f"{config.source}: dampers.{damper_obj.name}: --start current needs "
                        "a controller of the damper")
    candidates: dict[str, Any] = {}
    if damper_obj.controller is not None and settings.start != "linear":
        candidates["current controller"] = damper_obj.controller
    linear = None
    if settings.start != "current":
        structure = "native" if damper_obj.schedules() else settings.structure
        say(f"linear design (lmi, structure {structure}) as a start of the boundary stage")
        try:
            linear = design_controller(config, damper_obj, dataclasses.replace(
                settings, method="lmi", structure=structure, verify=False), progress)
        except ErsaError as exc:  # SynthesisInfeasible too
            if not candidates:
                raise
            say(f"no linear design ({exc}); the stage starts from the current controller")
        else:
            candidates["linear design"] = linear.controller
    try:
        _, result, account = boundary_stage(config, damper_obj, candidates,
                                            stage_settings(settings), say)
    except ErsaError as exc:
        if linear is None or len(candidates) > 1 or settings.start != "auto":
            raise
        # nothing to compare with and the stage cannot run: the linear design stands
        say(f"boundary stage not run ({exc}); the result is the linear design")
        return dataclasses.replace(linear, status=f"{linear.status}; boundary stage not "
                                                  f"run: {exc}")
    designed = dataclasses.replace(damper_obj, controller=result.controller)
    speeds = linear_critical_speeds(config, designed)
    speeds.update({"passive": linear_critical_speeds(
        config, dataclasses.replace(damper_obj, controller=None), with_pk=False)["statespace"],
        "target": linear.critical_speed["target"] if linear is not None else None,
        "target_bound": (linear.critical_speed["target_bound"] + " (of the linear start)"
                         if linear is not None else "none: the stage maximises the boundary")})
    return DesignResult(damper_obj.name, result.controller, account["status"],
                        account["objective"], account["constraints"], speeds, result.seconds,
                        requirements(settings, damper_obj, config.section), settings,
                        linear.models if linear is not None else (), {}, None,
                        account["table"])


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


def _eq12(config: Config, damper_obj, settings: DesignSettings, req: Requirements,
          say: Callable[[str], None]):
    """The ERA preset: K1, K2 of Eq. (12) by the vertex LMIs of :func:`ersa.lmi.design_gains`
    on ERA's normalised model, the requirements converted to its units (σ τ, |M| / the
    torque scale, the ball radius β_c α0 in z). Without ``design_speeds`` the model has no
    air, as in the paper; with one, its aeroelastic terms at that speed."""
    from ersa.dampers.era import ERA
    from ersa.lmi import LMISettings, design_gains

    if not isinstance(damper_obj, ERA) or settings.method not in ("lmi", "auto") \
            or settings.robust:
        raise ErsaError(f"{damper_obj.name}: --structure eq12 is the ERA preset (Eq. 12's K1, "
                        "K2 by vertex LMIs): an ERA damper, --method lmi and no --robust")
    n = damper_obj.normalisation(config.section)
    limit = min(req.max_input)
    alpha0 = max(abs(c.get("alpha", 0.0)) for c in req.corners)
    lmi = LMISettings(decay_rate=req.decay_rate * n.tau,
                      u_max=(limit / n.torque_scale) if math.isfinite(limit) else 1e6,
                      radius=n.beta_c * alpha0, gain_weight=settings.gain_weight)
    speed = settings.design_speeds[0] if settings.design_speeds else None
    say(f"eq12: vertex LMIs of K1, K2 (normalised decay {lmi.decay_rate:g}, |u| <= "
        f"{lmi.u_max:g}, radius {lmi.radius:g})"
        + ("" if speed is None else f", wind at {speed:g} m/s"))
    design = design_gains(config, damper_obj, lmi, speed)
    rows = tuple({"name": "decay_rate [1/s]", "model": f"vertex rho = {v.rho:+g}",
                  "value": v.decay_rate / n.tau, "bound": req.decay_rate,
                  "met": v.decay_rate / n.tau >= req.decay_rate * (1 - 1e-6),
                  "active": False} for v in design.vertices)
    objective = {"name": "least vertex decay rate [1/s]", "value": design.decay_rate / n.tau,
                 "lmi": design.summary()}
    return design.controller, design.status, objective, rows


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


def _auto_tune(models, settings: DesignSettings, damper_obj, req: Requirements, config,
               say: Callable[[str], None], lmi_error: SynthesisInfeasible | None):
    """``auto`` after the LMIs found no certificate (``lmi_error``): the tuner on the same
    requirements (objective min-input), the input limit held on the whole box of initial
    states, else on the largest box it allows; its status says it is tuned, not
    certified; where it finds no gain either, both reasons. With ``lmi_error`` None (the
    LMIs certified the damper's limit on a smaller box only): the tuned design with the
    limit held on the whole box, or None."""
    from ersa.design.tune import NoGainFound

    tuning = dataclasses.replace(settings, method="tune", objective="min-input",
                                 lmi_start=False, box_bound=True)
    if lmi_error is None:  # the lmi design holds on a smaller box: only a better one counts
        say("auto: tuning for a gain within the input limit on the whole box "
            f"{_box(req)}")
        try:
            controller, status, objective, constraints = _tune(models, tuning, damper_obj,
                                                               req, config, say)
        except NoGainFound as exc:
            say(f"auto: {str(exc).splitlines()[0][:160]}; the lmi design stands")
            return None
        return controller, status, objective, constraints
    first = str(lmi_error).splitlines()[0]
    say(f"auto: {first[:160]}; tuning on the same requirements instead")
    try:  # the input limit on the whole box first, then on the largest box it allows
        try:
            controller, status, objective, constraints = _tune(models, tuning, damper_obj,
                                                               req, config, say)
        except NoGainFound as exc:
            say(f"auto: {str(exc).splitlines()[0][:160]}; tuning with the box's peak "
                "reported, not bounded")
            controller, status, objective, constraints = _tune(
                models, dataclasses.replace(tuning, box_bound=False), damper_obj, req,
                config, say)
    except NoGainFound as exc:  # the LMIs' refusal stands, with the tuner's beside it
        e = lmi_error
        raise SynthesisInfeasible(e.requirement, e.requested, e.feasible,
                                  f"{e.detail}; tune found no gain either ("
                                  f"{str(exc).splitlines()[0][:200]})", e.proven) from None
    return controller, f"{status}; no LMI certificate: {first}", objective, constraints


def _tune(models, settings: DesignSettings, damper_obj, req: Requirements, config, say):
    if importlib.util.find_spec("ersa.design.tune") is None:
        raise ErsaError("--method tune needs ersa.design.tune, which this installation does "
                        "not have; use --method lmi")
    from ersa.design.tune import design_tune

    outcome = design_tune(models, settings, damper_obj, config.section, req, config, say)
    return (outcome["controller"], outcome["status"], outcome["objective"],
            outcome["constraints"])
