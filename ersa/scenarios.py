"""Control scenarios in turbulent wind and the comparison of dampers (Table 2).

A scenario runs the uncontrolled structure (the bare deck) and the controlled one through
the same wind realisation (Eqs. 21–23) and scores the controlled run by the criteria of
:mod:`ersa.performance`. :func:`compare_dampers` does so for every damper of a file at
several turbulence intensities, sharing one uncontrolled run per intensity.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ersa.config import Config
from ersa.errors import ErsaError, InputError
from ersa.flutter.aeromodel import build_model
from ersa.flutter.statespace import critical_speed
from ersa.models.damper import Damper
from ersa.paper import PAPER_TABLE2
from ersa.performance import ACTUATOR_CRITERIA, critical_speed_gain, performance_criteria
from ersa.sim.integrators import SimulationSettings, simulate
from ersa.sim.result import SimulationResult
from ersa.wind.records import WindRecord
from ersa.wind.synthesis import SCENARIO_CUTOFF, generate_wind, record_grid


@dataclass(frozen=True)
class Scenario:
    """One control scenario; the defaults are the paper's (300 s at 35 m/s).

    Parameters
    ----------
    wind_speed : float
        Mean wind speed v [m/s].
    turbulence_intensity : float
        Tu = σ_v / v [-] (Eq. 23).
    duration, dt : float
        Length and step of the runs [s].
    seed : int
        Seed of the random phases of the wind record.
    spectrum : str
        ``"davenport"`` (L = 1200 m), ``"kaimal"`` or ``"vonkarman"``.
    f_max : float
        Upper frequency of the wind record [Hz].
    method : {"shinozuka", "fft", "auto"}
        Synthesis of the record (Eq. 22 by default).
    initial_state : mapping
        Initial state by name (zero otherwise).
    components : tuple of str
        ``("u",)``: Eq. (21), the paper's; ``("u", "w")`` adds a vertical gust
        (docs/turbulence.md) of σ_w = ``FieldSettings.vertical_ratio`` σ_u and the w
        spectrum of :class:`~ersa.wind.field.FieldSettings`, independent of u (phases from
        a child of the seed); the section model then takes both.
    admittance : str or None
        ``"sears"`` or ``"liepmann"``: the gusts pass the rational admittance filter of
        :mod:`ersa.wind.admittance` (b of the section) before the load; None (default):
        quasi-steady.
    """

    wind_speed: float = 35.0
    turbulence_intensity: float = 0.05
    duration: float = 300.0
    dt: float = 0.02
    seed: int = 1
    spectrum: str = "davenport"
    f_max: float = SCENARIO_CUTOFF
    initial_state: Mapping[str, float] = field(default_factory=dict)
    method: str = "shinozuka"
    components: tuple[str, ...] = ("u",)
    admittance: str | None = None

    def __post_init__(self) -> None:
        if tuple(self.components) not in (("u",), ("u", "w")):
            raise ErsaError(f"scenario components must be u or u w, got {self.components!r}")
        object.__setattr__(self, "components", tuple(self.components))

    @property
    def quasi_steady_u(self) -> bool:
        """Eq. (21) as the paper has it: u only, no admittance."""
        return self.components == ("u",) and self.admittance is None

    def wind_input(self, record: WindRecord, half_width: float) -> tuple:
        """The model's wind input ``(t, U)``: the record itself for Eq. (21), else the
        columns of :attr:`components`, filtered by the admittance."""
        if self.quasi_steady_u:
            return record.samples
        from ersa.wind.admittance import admittance_by_name
        from ersa.wind.field import FieldSettings
        from ersa.wind.synthesis import fft_synthesis, shinozuka

        columns = [record.u]
        if "w" in self.components:
            settings = FieldSettings()
            method = shinozuka if record.method == "shinozuka" else fft_synthesis
            child = np.random.default_rng(np.random.SeedSequence([self.seed, 1]))
            f_max = None if self.f_max is None else min(self.f_max, 0.5 / self.dt)
            columns.append(method(settings.spectrum_of("w"), self.wind_speed,
                                  self.turbulence_intensity * settings.vertical_ratio,
                                  self.duration, self.dt, rng=child, f_max=f_max)[1])
        U = np.column_stack(columns)
        if self.admittance is not None:
            U = admittance_by_name(self.admittance).apply(U, record.dt, half_width,
                                                          self.wind_speed)
        return record.t, U

    def wind(self) -> WindRecord:
        """The wind record, by Eq. (22) unless ``method`` says otherwise: with a fixed
        method the seed gives the same realisation at any dt, so a step study compares
        like with like."""
        return generate_wind(self.wind_speed, self.turbulence_intensity, self.duration,
                             self.dt, seed=self.seed, spectrum=self.spectrum, f_max=self.f_max,
                             method=self.method)


@dataclass(frozen=True, eq=False)
class ScenarioResult:
    """Uncontrolled and controlled runs of one scenario and the controlled run's criteria."""

    scenario: Scenario
    wind: WindRecord
    uncontrolled: SimulationResult
    controlled: SimulationResult
    criteria: dict[str, float]
    damper: str

    @property
    def diverged(self) -> bool:
        """Either run left its bounds; the criteria (but J2) are then NaN."""
        return self.controlled.diverged or self.uncontrolled.diverged

    def summary(self) -> dict:
        s = self.scenario
        return {"damper": self.damper, "wind_speed": s.wind_speed,
                "turbulence_intensity": s.turbulence_intensity, "duration": s.duration,
                "seed": s.seed, "criteria": self.criteria,
                "diverged": {"uncontrolled": self.uncontrolled.diverged,
                             "controlled": self.controlled.diverged},
                "sigma_alpha": {"uncontrolled": float(np.std(self.uncontrolled["alpha"])),
                                "controlled": float(np.std(self.controlled["alpha"]))},
                # an nmpc loop's solve times against its sample time (ersa.sim.nmpc)
                **({} if self.controlled.controller is None else
                   {"controller": self.controlled.controller})}


def _require_static(config: Config) -> None:
    if config.static_coefficients is None:
        raise ErsaError(f"{config.source}: aero.static: buffeting (Eq. 21) needs the static "
                        "coefficients table [aero.static]")


def run_scenario(config: Config, damper: str | Damper | None, scenario: Scenario = Scenario(), *,
                 uncontrolled: SimulationResult | None = None,
                 settings: SimulationSettings | None = None) -> ScenarioResult:
    """Run one scenario for ``damper`` (a name of ``config`` or a damper description).

    Parameters
    ----------
    config : Config
        Needs ``[aero.static]`` coefficients for the buffeting load.
    damper : str, Damper or None
        A damper of ``config`` by name or a description; None for the file's only damper.
    scenario : Scenario
        Wind, duration and initial state (the paper's 300 s at 35 m/s by default).
    uncontrolled : SimulationResult, optional
        A bare-deck run of the same scenario, to reuse.
    settings : SimulationSettings, optional
        Integrator settings (RK4 at the scenario's dt by default).

    Returns
    -------
    ScenarioResult
    """
    return run_scenarios(config, [(damper, scenario)], settings=settings,
                         uncontrolled=None if uncontrolled is None else [uncontrolled])[0]


def run_scenarios(config: Config, jobs: Sequence[tuple[str | Damper | None, Scenario]], *,
                  settings: SimulationSettings | None = None, threads: int = 2,
                  uncontrolled: Sequence[SimulationResult | None] | None = None,
                  parallel: str | None = None) -> list[ScenarioResult]:
    """Many scenarios at once: :func:`run_scenario` of each ``(damper, scenario)`` of
    ``jobs``, with the same results, in order.

    The models are built once per damper (and once for the bare deck), the wind and the
    bare-deck run once per distinct scenario, and the runs share ``threads`` workers:
    forked processes by default, which inherit the models and the winds and send back
    only the controlled runs and their criteria (:func:`ersa.sim.integrators.map_runs`;
    ``ersa bench`` (b2) measures what each way pays, benchmarks/README.md).

    Parameters
    ----------
    jobs : sequence of (damper, Scenario)
        Dampers as for :func:`run_scenario`.
    settings : SimulationSettings, optional
        Integrator settings of every run (RK4 at each scenario's dt by default).
    threads : int
        Workers of the runs (1: one after the other).
    uncontrolled : sequence, optional
        Per job, a bare-deck run of its scenario to reuse (or None).
    parallel : {"auto", "processes", "threads"}, optional
        How the workers run (:attr:`SimulationSettings.parallel`, whose default "auto"
        is taken when None); the results do not depend on it, nor on ``threads``.

    Returns
    -------
    list of ScenarioResult

    Examples
    --------
    >>> import ersa
    >>> config = ersa.load_config(ersa.example_path())
    >>> runs = run_scenarios(config, [("era", Scenario(duration=30.0, seed=s)) for s in (1, 2)])
    >>> [run.damper for run in runs], runs[0].wind.seed != runs[1].wind.seed
    (['era', 'era'], True)
    """
    from ersa.numerics import content_key
    from ersa.sim.integrators import map_runs, prepare

    _require_static(config)
    jobs = list(jobs)
    given = list(uncontrolled) if uncontrolled is not None else [None] * len(jobs)
    if len(given) != len(jobs):
        raise ErsaError("give one uncontrolled run (or None) per scenario")
    dampers = []
    for damper, scenario in jobs:
        damper_obj = config.resolve_damper(damper, default=True)
        if damper_obj is None:
            raise InputError(f"{config.source}: dampers: a scenario needs a damper", "damper")
        if config.structure is not None and "w" in scenario.components:
            raise ErsaError(f"{config.source}: a span model takes w through a spanwise field "
                            "(docs/turbulence.md), not a scenario's one-point record")
        dampers.append(damper_obj)
    # one wind and one bare-deck run per distinct scenario (and integrator settings)
    keys = [content_key(scenario) or str(i) for i, (_, scenario) in enumerate(jobs)]
    distinct = {key: jobs[i][1] for i, key in enumerate(keys)}
    bare_given = {key: run for key, run in zip(keys, given, strict=True) if run is not None}
    for scenario in distinct.values():  # the record's checks, before anything is built
        record_grid(scenario.wind_speed, scenario.turbulence_intensity, scenario.duration,
                    scenario.dt)

    def settings_of(scenario: Scenario) -> SimulationSettings:
        return settings or SimulationSettings(dt=scenario.dt)

    built: dict = {}  # per damper object and set-up: no content key hashed per job

    def model_of(damper_obj, scenario: Scenario):
        key = (id(damper_obj), scenario.components, scenario.duration,
               scenario.dt if settings is None else None)  # what the set-up depends on
        if key not in built:
            built[key] = build_model(config, damper_obj, turbulence=scenario.components)
            prepare(built[key], scenario.duration, settings_of(scenario))
        return built[key]

    bare_models = {key: model_of(None, sc) for key, sc in distinct.items()
                   if key not in bare_given}
    models = [model_of(d, sc) for d, (_, sc) in zip(dampers, jobs, strict=True)]

    def run(model, scenario: Scenario, samples) -> SimulationResult:
        own = {k: v for k, v in scenario.initial_state.items() if k in model.state_names}
        return simulate(model, scenario.wind_speed, scenario.duration, own, wind=samples,
                        settings=settings_of(scenario))

    def wind_and_bare(key: str) -> tuple:
        scenario = distinct[key]
        wind = scenario.wind()
        samples = scenario.wind_input(wind, config.section.half_width)
        bare = bare_given.get(key) or run(bare_models[key], scenario, samples)
        return wind, samples, bare

    def controlled(i: int, samples, bare: SimulationResult
                   ) -> tuple[SimulationResult, dict[str, float]]:
        # only what the wind and the bare run do not already hold: a worker process
        # sends it back, and the rest is shared here
        scenario, damper_obj, model = jobs[i][1], dampers[i], models[i]
        own = run(model, scenario, samples)
        criteria = performance_criteria(own, bare, damper_obj, config.section,
                                        None if model.modal is None else model.modal.mass_ratio)
        if own.diverged or bare.diverged:
            # a run that left its bounds has no meaningful statistics: no criteria but J2
            criteria = {k: (v if k == "J2" else math.nan) for k, v in criteria.items()}
        return own, criteria

    pooled = settings or SimulationSettings(threads=threads)
    pooled = dataclasses.replace(pooled, threads=threads,
                                 parallel=scenario_parallel(parallel or pooled.parallel))
    def steps(scenario: Scenario) -> int:
        return int(round(scenario.duration / settings_of(scenario).dt))
    bare_steps = sum(steps(sc) for key, sc in distinct.items() if key not in bare_given)
    own_steps = sum(steps(sc) for _, sc in jobs)
    shares = _shares(keys, {key: key not in bare_given for key in distinct}, pooled.threads) \
        if pooled.parallel == "processes" and pooled.threads > 1 else None
    if shares is None:  # the winds and bare runs first, then the controlled runs
        shared = dict(zip(distinct, map_runs(wind_and_bare, distinct, pooled,
                                             steps=bare_steps), strict=True))
        runs = map_runs(lambda i: controlled(i, *shared[keys[i]][1:]), range(len(jobs)),
                        pooled, steps=own_steps)
    else:  # one share of scenarios per worker process: a single fork
        def share_of(share: dict[str, list[int]]) -> tuple[dict, dict]:
            part = {key: wind_and_bare(key) for key in share}
            return part, {i: controlled(i, *part[key][1:]) for key, own in share.items()
                          for i in own}
        shared, by_job = {}, {}
        for part, done in map_runs(share_of, shares, pooled, steps=bare_steps + own_steps):
            for key, value in part.items():  # a scenario split between two: the first
                shared.setdefault(key, value)
            by_job.update(done)
        runs = [by_job[i] for i in range(len(jobs))]
    return [ScenarioResult(scenario, shared[key][0], shared[key][2], own, criteria,
                           damper_obj.name)
            for (_, scenario), key, damper_obj, (own, criteria)
            in zip(jobs, keys, dampers, runs, strict=True)]


def scenario_parallel(parallel: str) -> str:
    """How :func:`run_scenarios` shares its workers for
    :attr:`~ersa.sim.SimulationSettings.parallel` ``parallel``: that way, and for "auto"
    forked processes, whatever the integrator. A scenario's wind synthesis and its
    criteria are Python and numpy that hold the GIL (the compiled steps are 42–46 % of its
    CPU), so threads are capped near 1.3× by Amdahl: ``ersa bench`` (b2) on 102 scenarios
    measured medians of 1.17–1.88× for threads against 1.45–2.29× for processes
    (benchmarks/README.md)."""
    return "processes" if parallel == "auto" else parallel


BALANCE = 1.125
"""Largest load of a worker, relative to an even split, to which :func:`_shares` adds a
whole scenario rather than spread its jobs."""


def _shares(keys: list[str], bare: Mapping[str, bool], workers: int
            ) -> list[dict[str, list[int]]]:
    """The jobs of ``keys`` (a scenario's key per job) split into one share per worker
    process, ``{key: [job, …]}``, of about equal work counted in runs: a scenario goes
    whole to the least loaded worker where it fits, else its jobs are spread, and each
    worker that holds part of it makes its wind and bare run (where ``bare[key]``) too.
    Those are the same bit for bit in every worker, so a split costs one run more, never
    a second round of forks."""
    by_key: dict[str, list[int]] = {}
    for i, key in enumerate(keys):
        by_key.setdefault(key, []).append(i)
    cost = {key: len(jobs) + int(bare[key]) for key, jobs in by_key.items()}
    target = sum(cost.values()) / workers
    shares: list[dict[str, list[int]]] = [{} for _ in range(workers)]
    loads = [0] * workers
    for key in sorted(by_key, key=lambda k: -cost[k]):  # the largest first
        jobs = list(by_key[key])
        k = loads.index(min(loads))
        if loads[k] + cost[key] <= BALANCE * target or len(jobs) == 1:
            shares[k][key], loads[k] = jobs, loads[k] + cost[key]
            continue
        while jobs:
            k = loads.index(min(loads))
            extra = 0 if key in shares[k] else int(bare[key])
            room = max(1, math.floor(target - loads[k] - extra))
            shares[k].setdefault(key, []).extend(jobs[:room])
            loads[k] += extra + len(jobs[:room])
            jobs = jobs[room:]
    return [share for share in shares if share]


def linear_critical_speed_gain(config: Config, damper: str | Damper | None
                               ) -> tuple[float | None, float, float | None]:
    """J1 from the linear flutter analysis: (J1 [%], v_uc, v_c) [m/s]."""
    v_uc = critical_speed(build_model(config, None)).v_crit
    v_c = critical_speed(build_model(config, damper), v_range=(1.0, 150.0)).v_crit
    if v_uc is None:
        raise ErsaError(f"{config.source}: the bare deck does not flutter below 100 m/s, so "
                        "J1 is undefined")
    return critical_speed_gain(v_c, v_uc), v_uc, v_c


AMPLITUDE_FOR_J1 = 0.0349
"""α0 [rad] of ERA's amplitude-dependent J1 (Section 3.3: |α| stays below 0.0349 rad)."""


def critical_speed_gain_of(config: Config, damper: str) -> tuple[float | None, str]:
    """J1 [%] and how it was found: from the nonlinear free-vibration boundary at
    α0 = 0.0349 rad for ERA (whose arms make the response amplitude-dependent), from the
    linear flutter analysis for the others."""
    from ersa.boundary import flutter_boundary
    from ersa.dampers.era import ERA

    if isinstance(config.damper(damper), ERA):
        v_uc = critical_speed(build_model(config, None)).v_crit
        v_c = flutter_boundary(config, damper, [AMPLITUDE_FOR_J1], workers=1).v_crit[0]
        return critical_speed_gain(v_c, v_uc), \
            f"free-vibration boundary at alpha0 = {AMPLITUDE_FOR_J1} rad"
    return linear_critical_speed_gain(config, damper)[0], "linear flutter analysis"


CHECK_SAMPLES = 100
"""Samples of the record on which :func:`compare_dampers` checks its wind inputs."""
MAX_INTENSITIES = 100
"""Most turbulence intensities of one comparison (Table 2 has three)."""


def compare_dampers(config: Config, turbulence_intensities=(0.01, 0.05, 0.2), *,
                    duration: float = 300.0, seed: int = 1, wind_speed: float = 35.0,
                    dt: float = 0.02, spectrum: str = "davenport",
                    f_max: float = SCENARIO_CUTOFF,
                    j1: Mapping[str, tuple[float | None, str]] | None = None,
                    progress: Callable[[str], None] | None = None,
                    threads: int = 2, parallel: str | None = None) -> dict:
    """Table 2 for every damper of ``config``.

    Parameters
    ----------
    threads, parallel
        Workers of the scenarios and how they run (:func:`run_scenarios`); the table
        does not depend on them.
    j1 : mapping, optional
        J1 [%] and its label per damper name, e.g. the amplitude-dependent value for ERA;
        the linear critical speed is used where none is given.

    Returns
    -------
    dict
        ``{"tu": [...], "dampers": {name: {"J1": x, "J3": [per tu], ...}}, "labels": ...}``
    """
    _require_static(config)
    if not config.dampers:
        raise ErsaError(f"{config.source}: dampers: the file has no damper to compare")
    say = progress or (lambda _text: None)
    tus = [float(tu) for tu in turbulence_intensities]
    if not 1 <= len(tus) <= MAX_INTENSITIES:
        raise InputError(f"give 1 to {MAX_INTENSITIES} turbulence intensities, got {len(tus)}",
                         "turbulence_intensities")
    if not all(math.isfinite(tu) and tu >= 0 for tu in tus):
        raise InputError(f"turbulence intensities must be finite and not negative, got {tus}",
                         "turbulence_intensities")
    # the wind's checks first, before the J1 searches: the grid of the whole record, the
    # rest on a short record of the same step (a whole one is 12 ms of serial work)
    record_grid(wind_speed, max(tus), duration, dt)
    Scenario(wind_speed, max(tus), min(duration, CHECK_SAMPLES * dt), dt, seed, spectrum,
             f_max).wind()
    table: dict[str, dict] = {name: {} for name in config.dampers}
    labels: dict[str, str] = {}
    for name in config.dampers:
        given = (j1 or {}).get(name)
        if given is not None:
            table[name]["J1"], labels[name] = given
        else:
            table[name]["J1"], labels[name] = critical_speed_gain_of(config, name)
    names = list(config.dampers)
    for tu in tus:
        say(f"Tu = {100 * tu:g} %: {', '.join(names)}")
    # every (intensity, damper) at once, one bare-deck run per intensity
    jobs = [(name, Scenario(wind_speed, tu, duration, dt, seed, spectrum, f_max))
            for tu in tus for name in names]
    results = iter(run_scenarios(config, jobs, threads=threads, parallel=parallel))
    for tu in tus:
        for name in names:
            result = next(results)
            if result.diverged:
                say(f"Tu = {100 * tu:g} %: {name} diverged; its criteria are left out")
                labels[f"{name} at Tu = {100 * tu:g} %"] = "diverged, criteria left out"
            for key, value in result.criteria.items():
                if key == "J2":
                    table[name]["J2"] = value
                else:
                    table[name].setdefault(key, []).append(value)
    return {"tu": tus, "wind_speed": wind_speed, "duration": duration, "seed": seed,
            "dampers": table, "j1_source": labels}


def _fmt(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if abs(value) >= 1e3 or (abs(value) < 1e-2 and value != 0):
        return f"{value:.3g}"
    return f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"


def paper_reference(config: Config) -> dict[str, dict] | None:
    """Table 2 of the paper by damper name, where the file is the paper's example
    (``paper_example = true``); None for any other description."""
    if not config.paper_example:
        return None
    types = {name: type(d).__name__.lower() for name, d in config.dampers.items()}
    return {name: PAPER_TABLE2[t] for name, t in types.items() if t in PAPER_TABLE2}


ROWS = ("J1", "J2", "J3", "J3_frequency", "J5", "J5_frequency", "J9", "J9_frequency", "J10",
        "J10_rms", "J11", "J12", "J13")


def comparison_markdown(comparison: dict, paper: Mapping[str, dict] | None = None) -> str:
    """Table 2 as Markdown, with the paper's values beside ersa's where given."""
    names = list(comparison["dampers"])
    tus = comparison["tu"]
    header = ["criterion", "Tu"] + [f"{n} (ersa)" if paper and n in paper else n for n in names]
    if paper:
        header += [f"{n} (paper)" for n in names if n in paper]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    extra = tuple(dict.fromkeys(k for n in names for k in comparison["dampers"][n]
                                if k.startswith(ACTUATOR_CRITERIA)))
    for key in ROWS + ("J9_gravity_net", "J9_gravity_abs") + extra:
        present = [n for n in names if key in comparison["dampers"][n]]
        if not present:
            continue
        scalar = key in ("J1", "J2")
        for i, tu in enumerate([None] if scalar else tus):
            cells = [key if scalar or i == 0 else "", "all" if scalar else f"{100 * tu:g} %"]
            for n in names:
                value = comparison["dampers"][n].get(key)
                cells.append(_fmt(value if scalar or value is None else value[i]))
            if paper:
                for n in names:
                    if n not in paper:
                        continue
                    ref = paper[n].get(key)
                    cells.append(_fmt(ref if scalar or ref is None else ref[i]))
            lines.append("| " + " | ".join(cells) + " |")
    notes = [f"- J1 of {n}: {label}" for n, label in comparison.get("j1_source", {}).items()]
    return "\n".join(lines + [""] + notes) + "\n"


def comparison_csv(comparison: dict) -> str:
    """Table 2 as CSV: ``damper,criterion,tu,value``."""
    rows = ["damper,criterion,tu,value"]
    for name, criteria in comparison["dampers"].items():
        for key, value in criteria.items():
            if isinstance(value, list):
                rows += [f"{name},{key},{tu:g},{v:.9g}" for tu, v in zip(comparison["tu"], value,
                                                                          strict=True)]
            else:
                rows.append(f"{name},{key},,{'' if value is None else f'{value:.9g}'}")
    return "\n".join(rows) + "\n"
