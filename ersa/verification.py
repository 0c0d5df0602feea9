"""Closed-loop verification of a damper and its controller.

One call gathers what a design must show: the linear critical speed by two independent
methods (state space on the RFA and p-k on the derivatives, which must agree), the
nonlinear free-vibration boundary over amplitudes, and the performance criteria of a
buffeting scenario. Where the description is the paper's worked example, each figure is
checked against the published value with a stated tolerance.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from ersa.boundary import AMPLITUDES, BoundarySettings, flutter_boundary
from ersa.config import Config, DerivativeAero
from ersa.controllers import ModelPredictive
from ersa.dampers.era import ERA
from ersa.errors import ErsaError, InputError
from ersa.flutter import FlutterResult, critical_speed, pk_critical_speed
from ersa.flutter.aeromodel import build_model
from ersa.flutter.pk import compare_with_pk
from ersa.margins import MarginSettings, compute_margins
from ersa.models.damper import Damper
from ersa.paper import PAPER_GAINS, TABLE1, V_CRIT_ERA_K1, V_CRIT_UNCONTROLLED
from ersa.robustness import RobustnessRequirements, robustness
from ersa.scenarios import Scenario, paper_reference, run_scenario
from ersa.sim.integrators import MAX_WIND_SPEED


@dataclass(frozen=True)
class Check:
    """One verified figure against its expectation."""

    name: str
    value: float | None
    expected: float
    tolerance: float          # relative
    source: str

    @property
    def passed(self) -> bool:
        return self.value is not None and abs(self.value - self.expected) <= \
            self.tolerance * abs(self.expected)

    def summary(self) -> dict:
        return {"name": self.name, "value": self.value, "expected": self.expected,
                "tolerance": self.tolerance, "source": self.source, "passed": self.passed}


@dataclass(frozen=True)
class Minimum(Check):
    """A figure that must reach a stated requirement: passed when value ≥ expected
    (``tolerance`` is unused, 0)."""

    @property
    def passed(self) -> bool:
        return self.value is not None and self.value >= self.expected


@dataclass(frozen=True)
class Maximum(Check):
    """A figure that must not exceed a stated requirement: passed when value ≤ expected
    (``tolerance`` is unused, 0)."""

    @property
    def passed(self) -> bool:
        return self.value is not None and self.value <= self.expected


@dataclass(frozen=True)
class MarginRequirements:
    """Stated requirements on the drive train and the margins (docs/actuators.md); None
    states none. The margins are computed when a requirement is stated or the damper has
    an actuator.

    Parameters
    ----------
    min_delay_margin : float, optional
        The delay margin must be at least this [s].
    max_gain_margin_low : float, optional
        The loop must stay stable down to this factor on the controller [-] (e.g. 0.5).
    min_gain_margin_high : float, optional
        ... and up to this one [-] (e.g. 2.0, 6 dB).
    min_boundary_speed : float, optional
        The time-domain boundary (with the actuator's saturation, rate limit, end stops)
        must lie at or above this speed at every amplitude [m/s].
    v : float, optional
        Speed of the margins [m/s] (:class:`ersa.margins.MarginSettings`'s default).
    """

    min_delay_margin: float | None = None
    max_gain_margin_low: float | None = None
    min_gain_margin_high: float | None = None
    min_boundary_speed: float | None = None
    v: float | None = None

    def __post_init__(self) -> None:
        # a requirement that any loop meets, or none can, is a mistake: refused, not judged
        for name, value in (("min_delay_margin", self.min_delay_margin),
                            ("min_boundary_speed", self.min_boundary_speed),
                            ("margin_v", self.v)):
            if value is not None and not (value > 0 and math.isfinite(value)):
                raise InputError(f"{name} must be positive and finite, got {value}", name)
        if self.v is not None and self.v > MAX_WIND_SPEED:
            raise InputError(f"the speed of the margins must be at most {MAX_WIND_SPEED:g} "
                             f"m/s, got {self.v:g}", "margin_v")
        low, high = self.max_gain_margin_low, self.min_gain_margin_high
        for name, value in (("max_gain_margin_low", low), ("min_gain_margin_high", high)):
            if value is not None and not math.isfinite(value):
                raise InputError(f"{name} must be finite, got {value}", name)
        if low is not None and not 0 <= low <= 1:
            raise InputError(f"the low gain factor must lie in [0, 1] (the controller as "
                             f"designed is the factor 1), got {low:g}", "max_gain_margin_low")
        if high is not None and not high >= 1:
            raise InputError(f"the high gain factor must be at least 1 (the controller as "
                             f"designed), got {high:g}", "min_gain_margin_high")

    @property
    def stated(self) -> bool:
        return any(getattr(self, f) is not None for f in
                   ("min_delay_margin", "max_gain_margin_low", "min_gain_margin_high",
                    "min_boundary_speed"))


@dataclass(frozen=True, eq=False)
class Verification:
    """The figures of a closed-loop verification and its checks."""

    damper: str
    v_crit_statespace: float | None
    v_crit_pk: float | None
    alpha0: tuple[float, ...]
    v_crit_boundary: tuple[float | None, ...]
    criteria: dict[str, float]
    turbulence_intensity: float
    checks: tuple[Check, ...] = field(default_factory=tuple)
    warnings: tuple[str, ...] = ()
    robustness: dict | None = None
    margins: dict | None = None
    """:meth:`ersa.margins.Margins.summary` (without its curve) when computed."""
    actuator: dict | None = None
    peaks: dict = field(default_factory=dict)
    """Peak |value| of each damper input and coordinate in the controlled scenario run."""

    @property
    def passed(self) -> bool:
        return all(check.passed for check in self.checks)

    def summary(self) -> dict:
        return {"damper": self.damper, "v_crit_statespace": self.v_crit_statespace,
                "v_crit_pk": self.v_crit_pk, "alpha0": list(self.alpha0),
                "v_crit_boundary": list(self.v_crit_boundary),
                "turbulence_intensity": self.turbulence_intensity, "criteria": self.criteria,
                "checks": [c.summary() for c in self.checks], "passed": self.passed,
                "warnings": list(self.warnings),
                "robustness": self.robustness, "margins": self.margins,
                "actuator": self.actuator, "peaks": self.peaks}

    def markdown(self) -> str:
        def show(value):
            return "–" if value is None else f"{value:.4g}"
        lines = [f"# Closed-loop verification: {self.damper}", "",
                 f"- linear critical speed: {show(self.v_crit_statespace)} m/s (state space),"
                 f" {show(self.v_crit_pk)} m/s (p-k)",
                 "- nonlinear boundary" + (" (through the actuator)" if self.actuator
                                           else "") + ": " + ", ".join(
                     f"{show(v)} m/s at α0 = {a:g}" for a, v in
                     zip(self.alpha0, self.v_crit_boundary, strict=True)),
                 f"- scenario, Tu = {100 * self.turbulence_intensity:g} %: " + ", ".join(
                     f"{k} = {show(v)}" for k, v in self.criteria.items())]
        lines += [f"- warning: {w}" for w in self.warnings]
        if self.robustness:
            q = self.robustness["quantiles"]
            lines.append("- uncertain derivatives: v_crit quantiles " + ", ".join(
                f"{k} % {show(v)}" for k, v in q.items()) + " m/s, worst case "
                f"{show(self.robustness['worst_case']['v_crit'])} m/s")
        if self.margins is not None:
            m = self.margins
            lines.append(f"- margins at v = {show(m['v'])} m/s: delay {show(m['delay_margin'])}"
                         f" s, gain {show(m['gain_margin_low'])} to "
                         f"{show(m['gain_margin_high'])}; linear v_crit through the actuator "
                         f"{show(m['v_crit'])} m/s")
        lines.append("")
        if self.checks:
            lines += ["| check | ersa | expected | tolerance | source | result |",
                      "|---|---|---|---|---|---|"]
            lines += [f"| {c.name} | {show(c.value)} | {c.expected:.4g} | "
                      f"{_tolerance(c)} | "
                      f"{c.source} | "
                      f"{'pass' if c.passed else 'FAIL'} |" for c in self.checks]
        return "\n".join(lines) + "\n"


def _tolerance(check: Check) -> str:
    if isinstance(check, Minimum):
        return "at least"
    if isinstance(check, Maximum):
        return "at most"
    return f"{100 * check.tolerance:g} %"


def verify_design(config: Config, damper: str | Damper | None, *,
                  alpha0: Sequence[float] = AMPLITUDES, turbulence_intensity: float = 0.05,
                  duration: float = 300.0, robust: RobustnessRequirements | None = None,
                  requirements: MarginRequirements = MarginRequirements(),
                  progress: Callable[[str], None] | None = None) -> Verification:
    """Verify ``damper`` (a name of ``config`` or a damper with its controller).

    Parameters
    ----------
    config : Config
    damper : str or Damper
        The damper to verify, with its controller.
    alpha0 : sequence of float
        Amplitudes [rad] of the nonlinear boundary.
    turbulence_intensity : float
        Tu [-] of the buffeting scenario.
    duration : float
        Length [s] of the free vibrations and of the scenario.
    robust : RobustnessRequirements, optional
        Also run a robustness study (:func:`ersa.robustness.robustness`) and check its
        quantile against the requirements.
    requirements : MarginRequirements
        Stated requirements on the margins through the actuator and on the boundary.
    progress : callable, optional
        Called with one line per stage.

    Returns
    -------
    Verification
        Checked against the paper only where ``config.paper_example`` is set.

    Examples
    --------
    >>> import ersa
    >>> from ersa.verification import verify_design
    >>> check = verify_design(ersa.load_config(ersa.example_path()), "rmd",
    ...                       alpha0=[0.0349], duration=60.0)
    >>> check.passed
    True
    """
    say = progress or (lambda _text: None)
    damper_obj = config.resolve_damper(damper)
    if damper_obj is None:
        raise ErsaError(f"{config.source}: dampers: verification needs a damper")
    say("linear critical speed: state space and p-k")
    ss_result = critical_speed(build_model(config, damper_obj), v_range=(1.0, 150.0))
    pk_result = pk_critical_speed(config, damper_obj, v_range=(1.0, 150.0))
    ss, pk = ss_result.v_crit, pk_result.v_crit
    say("nonlinear free-vibration boundary")
    boundary = flutter_boundary(config, damper_obj, alpha0,
                                BoundarySettings(duration=duration), workers=1)
    say(f"buffeting scenario at Tu = {100 * turbulence_intensity:g} %")
    run = run_scenario(config, damper_obj, Scenario(
        turbulence_intensity=turbulence_intensity, duration=duration))
    criteria = run.criteria
    peaks = {name: run.controlled.peak(name) for name in
             tuple(damper_obj.inputs) + tuple(damper_obj.coordinates)
             if name in run.controlled.names}
    checks = [Check("p-k against state space [m/s]", pk, ss, 0.005, "two methods")] \
        if ss is not None else []
    disagreement = method_disagreement(ss_result, pk_result)
    if disagreement:
        disagreement += _fit_note(config, ss_result)
    checks += _paper_checks(config, damper_obj, ss, boundary.alpha0, boundary.v_crit)
    warnings = ss_result.warnings + pk_result.warnings
    warnings += tuple(f"boundary at alpha0 = {a:g} rad: {note}"
                      for a, note in zip(boundary.alpha0, boundary.notes, strict=False) if note)
    if isinstance(getattr(damper_obj, "controller", None), ModelPredictive):
        warnings += ("the linear critical speeds are those of the NMPC's fallback law "
                     "(zero input without one): an NMPC has no linearisation",)
    warnings += (disagreement,) if disagreement else ()
    if isinstance(config.aero, DerivativeAero):  # p-k ran on the raw measured derivatives
        warning = compare_with_pk(ss, pk)[1]
        warnings += (warning,) if warning else ()
    figures = None
    if robust is not None:
        say(f"uncertain derivatives: {robust.settings.samples} samples")
        study = robustness(config, damper_obj, robust.settings)
        checks += robustness_checks(study.v_crit_nominal,
                                    study.conservative_quantile(robust.quantile), robust)
        figures = {key: value for key, value in study.summary().items()
                   if key in ("v_crit_nominal", "quantiles", "worst_case", "sensitivities")}
    actuator = getattr(damper_obj, "actuator", None)
    margins = None
    if requirements.stated or actuator is not None:
        say("margins through the actuator")
        margins = compute_margins(build_model(config, damper_obj), dataclasses.replace(
            MarginSettings(), v=requirements.v)).summary()
        margins.pop("curve")
    checks += margin_checks(requirements, margins, boundary.v_crit)
    return Verification(damper_obj.name, ss, pk, boundary.alpha0, boundary.v_crit,
                        criteria, turbulence_intensity, tuple(checks), warnings, figures,
                        margins, None if actuator is None else actuator.summary(), peaks)


def margin_checks(stated: MarginRequirements, margins: dict | None,
                  boundary: Sequence[float | None]) -> list[Check]:
    """Pass or fail of the margins (:meth:`ersa.margins.Margins.summary`) and of the lowest
    boundary speed [m/s] against the stated requirements.

    Examples
    --------
    >>> checks = margin_checks(MarginRequirements(min_delay_margin=0.2, max_gain_margin_low=0.5),
    ...                        {"delay_margin": 0.3, "gain_margin_low": 0.6}, [])
    >>> [c.passed for c in checks]
    [True, False]
    """
    checks: list[Check] = []
    source = "stated requirement"
    if margins is not None:
        if stated.min_delay_margin is not None:
            checks.append(Minimum("delay margin [s]", margins["delay_margin"],
                                  stated.min_delay_margin, 0.0, source))
        if stated.max_gain_margin_low is not None:
            checks.append(Maximum("gain margin, low [-]", margins["gain_margin_low"],
                                  stated.max_gain_margin_low, 0.0, source))
        if stated.min_gain_margin_high is not None:
            checks.append(Minimum("gain margin, high [-]", margins["gain_margin_high"],
                                  stated.min_gain_margin_high, 0.0, source))
    if stated.min_boundary_speed is not None:
        lowest = None if not boundary or any(v is None for v in boundary) else min(boundary)
        checks.append(Minimum("lowest boundary speed [m/s]", lowest,
                              stated.min_boundary_speed, 0.0, source))
    return checks


def method_disagreement(statespace: FlutterResult, pk: FlutterResult,
                        tolerance: float = 0.005) -> str | None:
    """One line naming what each linear method found critical (kind, mode, frequency)
    when their critical speeds differ by more than ``tolerance``, else ``None``.

    Examples
    --------
    >>> import ersa
    >>> from ersa.flutter import FlutterResult, critical_speed, pk_critical_speed
    >>> config = ersa.load_config(ersa.example_path())
    >>> ss = critical_speed(ersa.build_model(config, None))
    >>> method_disagreement(ss, pk_critical_speed(config)) is None
    True
    """
    a, b = statespace.v_crit, pk.v_crit
    if a is not None and b is not None and abs(a - b) <= tolerance * abs(a):
        return None

    def found(result: FlutterResult) -> str:
        if result.v_crit is None:
            return f"{result.method}: no critical speed in {result.v_range[0]:g}–" \
                   f"{result.v_range[1]:g} m/s"
        mode = result.critical_mode or "an unlabelled mode"
        what = "static divergence" if result.kind == "divergence" else \
            f"flutter at {result.frequency_hz:.4f} Hz"
        return f"{result.method}: {what} of {mode} at {result.v_crit:.2f} m/s"
    return f"the linear methods disagree: {found(statespace)}; {found(pk)}"


def _fit_note(config: Config, result: FlutterResult) -> str:
    """The RFA's fit error at the state space's critical reduced frequency (k → 0 for
    divergence), where the description is fitted (Theodorsen's plate, derivatives)."""
    from ersa.flutter.aeromodel import fit_quality
    from ersa.flutter.pk import K_STATIC

    quality = fit_quality(config)
    if quality is None or result.v_crit is None or result.frequency_hz is None:
        return ""
    k = max(2 * math.pi * result.frequency_hz * config.section.half_width / result.v_crit,
            K_STATIC)
    k_lo, k_hi = quality["k_range"]
    where = "inside" if k_lo <= k <= k_hi else "OUTSIDE"
    return (f"; the RFA's fit error at the state space's k = {k:.3g} is "
            f"{100 * quality['error_at'](k):.2f} % ({where} the fitted k = "
            f"{k_lo:.3g}–{k_hi:.3g})")


def robustness_checks(nominal: float, quantile: float | None, robust: RobustnessRequirements
                      ) -> list[Check]:
    """Pass or fail of a robustness study's quantile [m/s] against the requirements (None:
    the quantile lies below the searched range, which fails).

    Examples
    --------
    >>> from ersa.robustness import RobustnessRequirements
    >>> checks = robustness_checks(50.0, 46.0, RobustnessRequirements(v_required=47.0))
    >>> [c.passed for c in checks]
    [True, False]
    """
    q = f"{robust.quantile:g} % quantile of v_crit [m/s]"
    checks: list[Check] = [Minimum(q + f", at most {100 * robust.max_loss:g} % below nominal",
                                   quantile, (1.0 - robust.max_loss) * nominal, 0.0,
                                   "uncertain derivatives")]
    if robust.v_required is not None:
        checks.append(Minimum(q, quantile, robust.v_required, 0.0, "required speed"))
    return checks


def _paper_checks(config: Config, damper: Damper, v_linear: float | None,
                  alpha0: Sequence[float], v_boundary: Sequence[float | None]) -> list[Check]:
    """Checks against the paper where the description is its example."""
    reference = paper_reference(config)
    if not reference or damper.name not in reference:
        return []
    checks = []
    if isinstance(damper, ERA):
        if damper.controller == PAPER_GAINS:
            checks.append(Check("linear v_crit, K1 [m/s]", v_linear, V_CRIT_ERA_K1, 0.015,
                                "Table 1, smallest amplitude"))
            for a, v in zip(alpha0, v_boundary, strict=True):
                if a in TABLE1["alpha0"]:
                    paper = TABLE1["v_crit"][TABLE1["alpha0"].index(a)]
                    checks.append(Check(f"boundary at α0 = {a:g} [m/s]", v, paper, 0.03,
                                        "Table 1"))
        return checks
    j1 = reference[damper.name]["J1"]
    checks.append(Check("linear v_crit [m/s]", v_linear, V_CRIT_UNCONTROLLED * (1 + j1 / 100),
                        0.015,
                        f"Table 2, J1 = {j1} %"))
    return checks


def verify_against_current(config: Config, current: Damper, designed: Damper, *,
                           alpha0: Sequence[float] = AMPLITUDES,
                           turbulence_intensity: float = 0.05, duration: float = 300.0,
                           limits: Mapping[str, float | None] | None = None,
                           j9_at_most_current: bool = False,
                           progress: Callable[[str], None] | None = None) -> dict:
    """:func:`verify_design` of a designed controller and of the damper's current one (or
    the uncontrolled damper), side by side, with whether the design is no worse, and the
    design's scenario figures beside its limits.

    Parameters
    ----------
    limits : mapping, optional
        Bound of the peak |value| in the scenario of a damper input or coordinate (its SI
        unit) by name; None: reported without a bound. Every input and coordinate is
        reported either way.
    j9_at_most_current : bool
        J9 is bounded by the current controller's (a min-energy design).

    Returns
    -------
    dict
        ``design`` and ``current`` (each :meth:`Verification.summary`), ``against`` (what
        the design is judged against), ``linear_not_worse``, ``boundary_not_worse`` (every
        amplitude), ``J9_ratio`` (design / current, None without a current J9), ``limits``
        (rows of name, value, limit, exceeded: J9 and each peak) and ``flags`` (one line
        per excess).
    """
    say = progress or (lambda _text: None)
    label = "current controller" if current.controller is not None else "uncontrolled damper"
    results: dict = {}
    for key, damper in (("design", designed), ("current", current)):
        say(f"verification of the {'design' if key == 'design' else label}")
        results[key] = verify_design(config, damper, alpha0=alpha0,
                                     turbulence_intensity=turbulence_intensity,
                                     duration=duration).summary()
    d, c = results["design"], results["current"]

    def at_least(a, b):
        return a is not None and (b is None or a >= b)
    results["against"] = label
    results["linear_not_worse"] = at_least(d["v_crit_statespace"], c["v_crit_statespace"])
    results["boundary_not_worse"] = all(
        at_least(a, b) for a, b in zip(d["v_crit_boundary"], c["v_crit_boundary"], strict=True))
    j9d, j9c = d["criteria"].get("J9"), c["criteria"].get("J9")
    results["J9_ratio"] = None if not j9c or j9d is None else j9d / j9c
    rows = [{"name": "J9 [J/m]", "value": j9d,
             "limit": j9c if j9_at_most_current and j9c else None}]
    limits = dict(limits or {})
    for name, value in d.get("peaks", {}).items():
        rows.append({"name": f"peak |{name}|", "value": value, "limit": limits.get(name)})
    flags = []
    for row in rows:
        value, limit = row["value"], row["limit"]
        row["exceeded"] = bool(limit is not None and math.isfinite(limit) and (
            value is None or not math.isfinite(value) or value > limit))
        if row["exceeded"]:
            flags.append(f"{row['name']} = {value:.5g} exceeds its limit {limit:.5g} in the "
                         f"Tu = {100 * turbulence_intensity:g} % scenario")
    results["limits"], results["flags"] = rows, flags
    return results
