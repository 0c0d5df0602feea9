"""The amplitude-dependent flutter boundary v_crit^c(α0) of Section 3.3 and Table 1.

A free-vibration test starts from α(0) = α0 (other states zero, or a given initial state)
in smooth flow at speed v and classifies the response of α by its envelope
(:func:`ersa.analysis.classify_response`: decaying, limit cycle, growing or diverged; a
limit cycle counts as the boundary reached, as in the paper). The boundary is about the
deck, so :func:`classify_free_vibration` also checks where a sustained deck motion draws
its energy from: with no control input, a deck motion that does not decay while wind and
structure together take energy out of the deck is driven by the damper's free coordinates
(ERA's freely spinning arms), is not self-excited, and counts as decaying.
For each amplitude the critical speed is bracketed and then bisected to ``tol``
(0.1 m/s), all amplitudes in lockstep so that one batched simulation
(:func:`ersa.simulate_batch`) serves every amplitude's trial speed.

Sweeps split the amplitudes into tasks and run them through any
``concurrent.futures.Executor``: a local process pool by default, or a
``dask.distributed`` client's executor. Each finished task is written atomically to an
optional checkpoint file, from which an interrupted sweep resumes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ersa.analysis.envelope import ClassifierSettings, ResponseClass, classify_response
from ersa.analysis.threshold import find_thresholds_batch
from ersa.config import Config
from ersa.errors import ConfigError, InputError
from ersa.flutter.aeromodel import aero_model, build_model
from ersa.io import atomic_write_text
from ersa.models.aero import aeroelastic_terms
from ersa.models.damper import Damper
from ersa.paper import TABLE1  # also re-exported: ersa.boundary.TABLE1
from ersa.sim.integrators import MAX_STEPS, SimulationSettings, simulate_batch
from ersa.sim.result import SimulationResult
from ersa.workers import check_workers, process_pool, stop_pool

AMPLITUDES = tuple(TABLE1["alpha0"])
"""Default initial rotations α0 [rad]: Table 1's, from 0.2° to 10°."""


MIN_TOL = 1e-9
"""Smallest bisection tolerance, relative to the top of the speed range."""


@dataclass(frozen=True)
class BoundarySettings:
    """Options of a boundary sweep.

    Parameters
    ----------
    v_range : (float, float)
        First bracket of the critical speed [m/s]; widened by its width when it does not
        hold the threshold (up to ``max_expand`` times).
    tol : float
        Width of the final bracket [m/s]; v_crit is its midpoint.
    duration : float
        Length of each free vibration [s].
    dt : float
        RK4 step [s].
    classifier : ClassifierSettings
        Tolerances of the response classification.
    """

    v_range: tuple[float, float] = (30.0, 70.0)
    tol: float = 0.1
    duration: float = 300.0
    dt: float = 0.02
    max_expand: int = 4
    classifier: ClassifierSettings = field(default_factory=ClassifierSettings)

    def __post_init__(self) -> None:
        lo, hi = self.v_range
        if not (0 < lo < hi and math.isfinite(hi)):
            raise InputError(f"the speed range must satisfy 0 < LO < HI, got {lo:g} {hi:g}",
                             "v_range")
        for name in ("tol", "duration", "dt"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise InputError(f"{name} must be positive, got {value:g}", name)
        if self.tol < MIN_TOL * hi:  # below it the bisection cannot narrow in floating point
            raise InputError(f"tol = {self.tol:g} m/s is below {MIN_TOL * hi:g} m/s, the "
                             "resolution of the bisection at this speed range", "tol")
        if self.duration / self.dt > MAX_STEPS:
            raise InputError(f"duration / dt = {self.duration / self.dt:.3g} steps; the limit "
                             f"is {MAX_STEPS:.0e} steps", ("duration", "dt"))


@dataclass(frozen=True, eq=False)
class BoundaryResult:
    """v_crit^c at each α0 and how it was found."""

    alpha0: tuple[float, ...]
    v_crit: tuple[float | None, ...]
    evaluations: tuple[int, ...]
    damper: str
    settings: BoundarySettings
    actuator: dict | None = None
    """The damper's actuator (docs/actuators.md), simulated in every run; None if ideal."""
    notes: tuple[str | None, ...] = ()
    """Per α0, why v_crit is None when the search could not establish it (the controller
    not defined above some speed), else None; empty for a result without any. Not kept
    in a checkpoint."""

    def summary(self) -> dict:
        out = {"alpha0": list(self.alpha0), "v_crit": list(self.v_crit),
               "evaluations": list(self.evaluations), "damper": self.damper,
               "tolerance": self.settings.tol, "duration": self.settings.duration,
               "actuator": self.actuator}
        if any(self.notes):
            out["notes"] = list(self.notes)
        return out


def free_vibration(config: Config, damper: str | Damper | None, wind_speed: float, alpha0: float, *,
                   duration: float = 300.0, dt: float = 0.02,
                   initial_state: dict | None = None,
                   classifier: ClassifierSettings | None = None
                   ) -> tuple[SimulationResult, ResponseClass]:
    """One free-vibration test in smooth flow and the class of its deck motion
    (:func:`classify_free_vibration`).

    Parameters
    ----------
    config : Config
    damper : str, Damper or None
        A damper of ``config`` by name, a damper description, or None for the bare deck.
    wind_speed : float
        Mean wind speed v [m/s], without turbulence.
    alpha0 : float
        Initial rotation α0 [rad] (unless ``initial_state`` sets alpha).
    duration, dt : float
        Length and step of the run [s].
    initial_state : dict, optional
        Further initial values by state name.
    classifier : ClassifierSettings, optional
        Tolerances of :func:`~ersa.analysis.classify_response`.

    Returns
    -------
    (SimulationResult, ResponseClass)
    """
    model = build_model(config, damper)
    x0 = dict(initial_state or {})
    x0.setdefault("alpha", alpha0)
    run = simulate_batch(model, [wind_speed], duration, [x0],
                         settings=SimulationSettings(dt=dt))[0]
    return run, classify_free_vibration(config, run, classifier, damper=damper)


DECK_SIGNALS = ("h", "alpha", "h_dot", "alpha_dot", "h_ddot", "alpha_ddot")
"""The section model's deck signals the aerodynamic work needs."""


def aerodynamic_power(config: Config):
    """P_aero(run) -> the power of the self-excited forces on the deck [W/m] at each sample.

    P = F_ae · (ḣ, α̇), with F_ae the forces of Eq. (19) as the model builds them
    (:func:`ersa.models.aero.aeroelastic_terms`, its A2 term included). The callable gives
    None for a span model (its lag states are the modes', not the section's) and for a run
    without the section's deck signals.
    """
    if config.structure is not None:
        return lambda _run: None
    rfa = aero_model(config).rfa
    deck, rates, accel = ca.SX.sym("q", 2), ca.SX.sym("qd", 2), ca.SX.sym("qdd", 2)
    lags, speed = ca.SX.sym("ae", rfa.n_lags), ca.SX.sym("v")
    terms = aeroelastic_terms(rfa, config.air.density, config.section.half_width, deck, rates,
                              lags, speed)
    # the A2 term sits in the mass matrix: its force is -added_mass · (ḧ, α̈)
    power = ca.Function("P_aero", [deck, rates, accel, lags, speed],
                        [ca.dot(terms.forces - ca.mtimes(terms.added_mass, accel), rates)])
    lag_names = tuple(f"ae{i + 1}" for i in range(rfa.n_lags))

    def evaluate(run: SimulationResult) -> np.ndarray | None:
        if not set(DECK_SIGNALS + lag_names) <= set(run.names):
            return None
        n = run.time.size
        q, qd, qdd = (np.vstack([run[a], run[b]]) for a, b in
                      (("h", "alpha"), ("h_dot", "alpha_dot"), ("h_ddot", "alpha_ddot")))
        ae = np.vstack([run[name] for name in lag_names]) if lag_names else np.zeros((0, n))
        return np.asarray(power.map(n)(q, qd, qdd, ae, run.wind_speed)).ravel()
    return evaluate


def _passive(run: SimulationResult, damper: Damper | None) -> bool:
    """True when the damper applied no control input over the run (none, or all zero)."""
    names = () if damper is None else tuple(getattr(damper, "inputs", ()))
    return all(name in run.names and not np.any(run[name]) for name in names)


def classify_free_vibration(config: Config, run: SimulationResult,
                            settings: ClassifierSettings | None = None, *,
                            damper: str | Damper | None = None, power=None) -> ResponseClass:
    """The class of a free vibration's deck motion: α's envelope, then its energy source.

    α's envelope is classified by :func:`~ersa.analysis.classify_response`. A non-decaying
    verdict that did not diverge is then checked, when the damper applied no control input,
    against the deck's own energy input over the envelope's fit window (after the
    transient without a fit): W = ∫ (P_ae − c_h ḣ² − c_α α̇²) dt, the wind's work
    (:func:`aerodynamic_power`) less the structure's dissipation. Flutter is self-excited:
    the wind gives the deck more than its structure dissipates, W > 0, and a limit cycle is
    that surplus taken out by the damper. With W <= 0 the deck on its own loses energy, and
    what keeps it moving is the damper: ERA's free arms, spun up by a large first swing,
    force the deck at their spin rate (their gravity compensation doing the work). That is
    not flutter: the verdict is "decaying", and its reason says so. With a control input
    the envelope's verdict stands: a controller that pumps the deck is unstable whatever
    the wind does.

    Parameters
    ----------
    config : Config
    run : SimulationResult
        A free vibration of ``config``'s section model, in smooth flow.
    settings : ClassifierSettings, optional
    damper : str, Damper or None
        The run's damper (a name of ``config``, a description, or None for the bare deck).
    power : callable, optional
        :func:`aerodynamic_power` of ``config``, when the caller has built it already.
    """
    response = classify_response(run.time, run["alpha"], run.diverged, settings)
    if not response.unstable or response.kind == "diverged" \
            or not _passive(run, config.resolve_damper(damper)):
        return response
    p = (power or aerodynamic_power(config))(run)
    if p is None:
        return response
    t0, t1 = response.fit_window
    if not (math.isfinite(t0) and math.isfinite(t1)):
        s = settings or ClassifierSettings()
        t0, t1 = run.time[0] + s.skip_fraction * (run.time[-1] - run.time[0]), run.time[-1]
    window = (run.time >= t0) & (run.time <= t1)
    section = config.section
    own = p - (section.damping_vertical * run["h_dot"] ** 2
               + section.damping_torsional * run["alpha_dot"] ** 2)
    work = float(np.trapezoid(own[window], run.time[window]))
    if work > 0.0:
        return response
    return ResponseClass("decaying", response.growth_rate, response.amplitude_start,
                         response.amplitude_end, response.n_peaks, response.fit_window,
                         f"{response.kind} of alpha ({response.reason}) not self-excited: "
                         f"wind and structural damping did {work:.3g} J/m of work on the "
                         f"deck from {t0:.0f} to {t1:.0f} s and the damper applied no input "
                         "(a motion driven by the damper's free coordinates)")


def controller_defined(model) -> Callable[[float], bool]:
    """defined(v) -> whether the damper's controller exists at wind speed v [m/s].

    NMPC's ``terminal_cost = "lyapunov"`` is its fallback law's cost-to-go
    (:func:`ersa.sim.nmpc.terminal_matrix`), finite only where that law's linearised closed
    loop is stable; every other controller is defined at every speed.
    """
    controller = getattr(getattr(model, "damper", None), "controller", None)
    if getattr(controller, "terminal_cost", None) != "lyapunov":
        return lambda _speed: True
    from ersa.errors import SimulationError
    from ersa.sim.nmpc import terminal_matrix

    def defined(speed: float) -> bool:
        try:
            terminal_matrix(model, speed)
        except SimulationError:
            return False
        return True
    return defined


def _amplitude_task(config: Config, damper: str | Damper | None, alpha0s: Sequence[float],
                    settings: BoundarySettings
                    ) -> list[tuple[float, float | None, int, str | None]]:
    """Bisect the boundary of several amplitudes in lockstep (runs in a worker).

    A trial speed where the controller is not defined (:func:`controller_defined`) is not
    simulated and counts as unstable, so that the bracket stays below it; an amplitude
    whose final bracket ends at such a speed has no v_crit, and its note says why.
    """
    model = build_model(config, damper)
    sim = SimulationSettings(dt=settings.dt)
    x0s = [{"alpha": a} for a in alpha0s]
    power = aerodynamic_power(config)
    defined = controller_defined(model)
    undefined: set[float] = set()

    def unstable(speeds: np.ndarray) -> np.ndarray:
        out = np.zeros(speeds.size, dtype=bool)
        live = []
        for i in np.flatnonzero(np.isfinite(speeds)):
            if defined(float(speeds[i])):
                live.append(i)
            else:
                undefined.add(float(speeds[i]))
                out[i] = True
        if not live:
            return out
        runs = simulate_batch(model, speeds[live], settings.duration, [x0s[i] for i in live],
                              settings=sim)
        for i, run in zip(live, runs, strict=True):
            out[i] = classify_free_vibration(config, run, settings.classifier, damper=damper,
                                             power=power).unstable
        return out
    lo, hi = settings.v_range
    found = find_thresholds_batch(unstable, lo, hi, len(alpha0s), tol=settings.tol,
                                  max_expand=settings.max_expand, lower_limit=1.0)
    rows = []
    for a, t in zip(alpha0s, found, strict=True):
        value, note = None if t.value is None else float(t.value), None
        if value is not None and float(t.hi) in undefined:
            value = None
            note = (f"stable up to {t.lo:.4g} m/s; the controller is not defined from "
                    f"{t.hi:.4g} m/s on (terminal_cost = \"lyapunov\" needs the fallback's "
                    "linearised closed loop stable), so the boundary is not established")
        rows.append((float(a), value, t.n_evaluations, note))
    return rows


def _checkpoint_key(config: Config, damper: str | Damper | None, settings: BoundarySettings) -> str:
    """A fingerprint of everything the results depend on: section, air, aerodynamics,
    damper and controller, and the sweep settings (not the file's name)."""
    damper_obj = config.resolve_damper(damper)
    from ersa.flutter.aeromodel import aero_model

    rfa = aero_model(config).rfa
    payload = pickle.dumps((config.section, config.air, config.static_coefficients,
                            [getattr(rfa, n).tolist() for n in ("A0", "A1", "A2", "D", "E",
                                                                "lags")],
                            damper_obj, asdict(settings)), protocol=4)
    return hashlib.sha256(payload).hexdigest()


MAX_AMPLITUDES = 100
"""Most initial amplitudes of one sweep (Table 1 has five)."""


def read_checkpoint(path: str | Path, key: str) -> dict[float, tuple[float | None, int]]:
    """The finished amplitudes of a checkpoint file, checked entry by entry.

    Raises
    ------
    ConfigError
        Naming the file and the entry, when the file is not a checkpoint of this sweep.
    """
    from ersa.io import read_text

    source = str(path)
    text = read_text(path)
    try:
        saved = json.loads(text)
    except (ValueError, RecursionError):  # JSONDecodeError, nesting, 5000-digit integers
        raise ConfigError(source, "", "not a boundary checkpoint (invalid JSON)") from None
    if not isinstance(saved, dict) or not {"key", "results"} <= set(saved):
        raise ConfigError(source, "", "not a boundary checkpoint (an object with 'key' and "
                                      "'results' expected)")
    if saved["key"] != key:
        raise ConfigError(source, "key", "the checkpoint belongs to another configuration or "
                                         "settings; remove it or choose another file")
    if not isinstance(saved["results"], list):
        raise ConfigError(source, "results", "must be a list of [alpha0, v_crit, evaluations]")
    done = {}
    for i, entry in enumerate(saved["results"]):
        if not (isinstance(entry, list) and len(entry) == 3 and _number(entry[0])
                and (entry[1] is None or (_number(entry[1]) and entry[1] > 0))
                and isinstance(entry[2], int) and not isinstance(entry[2], bool)
                and entry[2] >= 0):
            raise ConfigError(source, f"results[{i}]", "must be [alpha0, v_crit > 0 or null, "
                                                       f"evaluations], got {entry!r}")
        done[float(entry[0])] = (None if entry[1] is None else float(entry[1]), entry[2])
    return done


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) \
        and math.isfinite(value)


def flutter_boundary(config: Config, damper: str | Damper | None,
                     alpha0s: Sequence[float] = AMPLITUDES,
                     settings: BoundarySettings | None = None, *,
                     executor: Executor | None = None, workers: int | None = None,
                     checkpoint: str | Path | None = None,
                     progress: Callable[[int, int], None] | None = None) -> BoundaryResult:
    """v_crit^c(α0) of the controlled structure by free-vibration tests.

    Parameters
    ----------
    config : Config
    damper : str or Damper
    alpha0s : sequence of float
        Initial rotations [rad] (Table 1's by default).
    settings : BoundarySettings, optional
    executor : concurrent.futures.Executor, optional
        Runs the tasks (groups of amplitudes); e.g. ``distributed.Client(...)
        .get_executor()``. Without one, a process pool of ``workers`` processes is used
        (``workers=1`` runs in this process).
    workers : int, optional
        Number of tasks (and pool processes); the machine's cores by default.
    checkpoint : path, optional
        JSON file of finished amplitudes; an interrupted sweep resumes from it.
    progress : callable, optional
        Called with (amplitudes done, amplitudes in all).
    """
    settings = settings or BoundarySettings()
    alpha0s = [float(a) for a in alpha0s]
    if not alpha0s:
        raise InputError("give at least one initial amplitude alpha0", "alpha0s")
    # a deck released at rest (alpha0 = 0) never moves: no amplitude to grow or decay
    if not all(math.isfinite(a) and 0 < abs(a) <= math.pi / 2 for a in alpha0s):
        raise InputError(f"the initial amplitudes must be non-zero finite rotations up to "
                         f"pi/2 rad, got {alpha0s}", "alpha0s")
    if len(alpha0s) > MAX_AMPLITUDES:
        raise InputError(f"{len(alpha0s)} initial amplitudes; the limit is {MAX_AMPLITUDES}",
                         "alpha0s")
    if executor is None:
        check_workers(workers)
    elif workers is not None and workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}", "workers")
    key = _checkpoint_key(config, damper, settings)
    done: dict[float, tuple[float | None, int]] = {}
    if checkpoint is not None and os.path.lexists(checkpoint):
        done = read_checkpoint(checkpoint, key)
    todo = [a for a in alpha0s if a not in done]
    workers = workers or min(len(todo) or 1, os.cpu_count() or 1)
    groups = [todo[i::workers] for i in range(workers) if todo[i::workers]]
    report = progress or (lambda _done, _all: None)
    report(len(alpha0s) - len(todo), len(alpha0s))

    notes: dict[float, str] = {}

    def record(results) -> None:
        for a, v, n, note in results:
            done[a] = (v, n)
            if note:
                notes[a] = note
        if checkpoint is not None:
            atomic_write_text(checkpoint, json.dumps(
                {"key": key, "results": [[a, v, n] for a, (v, n) in sorted(done.items())]},
                indent=1))
        report(len([a for a in alpha0s if a in done]), len(alpha0s))

    if groups and executor is None and len(groups) == 1:
        record(_amplitude_task(config, damper, groups[0], settings))
    elif groups:
        own = executor is None
        pool = process_pool(len(groups)) if own else executor
        finished = False
        try:
            futures = [pool.submit(_amplitude_task, config, damper, g, settings)
                       for g in groups]
            for future in as_completed(futures):  # each task is kept as soon as it is done
                record(future.result())
            finished = True
        finally:
            if own:
                stop_pool(pool, finished)
    damper_name = damper if isinstance(damper, str) else getattr(damper, "name", "none")
    actuator = getattr(config.resolve_damper(damper), "actuator", None)
    return BoundaryResult(tuple(alpha0s), tuple(done[a][0] for a in alpha0s),
                          tuple(done[a][1] for a in alpha0s), damper_name, settings,
                          None if actuator is None else actuator.summary(),
                          tuple(notes.get(a) for a in alpha0s))


@dataclass(frozen=True)
class EnergyComparison:
    """J9 of two controllers' free vibrations, each at the stable edge of its own boundary.

    Lists are in the order of ``alpha0``; an amplitude whose boundary was not found has
    None. ``controller`` holds the loop figures of the first controller's runs (NMPC: its
    solve times against the sample time, :mod:`ersa.sim.nmpc`), or None.
    """

    alpha0: tuple[float, ...]
    v_edge: tuple[float | None, ...]
    J9: tuple[float | None, ...]
    kind: tuple[str | None, ...]
    reference_v_edge: tuple[float | None, ...]
    reference_J9: tuple[float | None, ...]
    reference_kind: tuple[str | None, ...]
    duration: float
    controller: tuple[dict | None, ...]

    @property
    def ratio(self) -> tuple[float | None, ...]:
        """J9 / the reference's J9 at each amplitude."""
        return tuple(None if a is None or b is None or b <= 0 else a / b
                     for a, b in zip(self.J9, self.reference_J9, strict=True))

    def summary(self) -> dict:
        return {"alpha0": list(self.alpha0), "v_edge": list(self.v_edge), "J9": list(self.J9),
                "kind": list(self.kind), "reference_v_edge": list(self.reference_v_edge),
                "reference_J9": list(self.reference_J9),
                "reference_kind": list(self.reference_kind), "J9_ratio": list(self.ratio),
                "duration": self.duration, "controller": list(self.controller)}


def _edge_energy(config: Config, damper: str | Damper | None, result: BoundaryResult
                 ) -> tuple[list, list, list, list]:
    """J9 [J/m] and class of the free vibration at the lower end of each final bracket."""
    s = result.settings
    edges, j9s, kinds, loops = [], [], [], []
    for a, v in zip(result.alpha0, result.v_crit, strict=True):
        if v is None:
            row = (None, None, None, None)
        else:
            edge = v - s.tol / 2
            run, response = free_vibration(config, damper, edge, a, duration=s.duration,
                                           dt=s.dt, classifier=s.classifier)
            row = (edge, run.energy("power"), response.kind, run.controller)
        for column, value in zip((edges, j9s, kinds, loops), row, strict=True):
            column.append(value)
    return edges, j9s, kinds, loops


def energy_at_boundary(config: Config, damper: str | Damper, reference: str | Damper,
                       result: BoundaryResult,
                       reference_settings: BoundarySettings | None = None,
                       workers: int | None = None) -> EnergyComparison:
    """The control energy J9 = ∫|W_c| dt of ``damper`` beside that of ``reference``.

    Each is taken from the free vibration of ``flutter_boundary``'s test (from α0, the
    result's duration and step) at the stable edge of its own boundary, v_crit − tol/2:
    ``result`` is ``damper``'s boundary; the reference's is bisected here with
    ``reference_settings`` (by default ``result``'s with the default first bracket, so
    that the reference's boundary need not lie in the other's bracket).
    """
    s = result.settings
    ref_settings = reference_settings or BoundarySettings(
        tol=s.tol, duration=s.duration, dt=s.dt, classifier=s.classifier)
    ref = flutter_boundary(config, reference, result.alpha0, ref_settings, workers=workers)
    v, j, k, loops = _edge_energy(config, damper, result)
    rv, rj, rk, _ = _edge_energy(config, reference, ref)
    return EnergyComparison(result.alpha0, tuple(v), tuple(j), tuple(k), tuple(rv),
                            tuple(rj), tuple(rk), s.duration, tuple(loops))
