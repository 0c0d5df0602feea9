"""``ersa reproduce``: the paper's example end to end, with a report beside the paper.

Stages: the RFA fit of the example derivatives (Fig. 3); the uncontrolled and controlled
critical speeds; the LMI design next to the paper's gains; Table 1 for both gain sets;
Table 2 and the Fig. 4 scenario; the preliminary design. :func:`compute_reproduction`
runs them and returns a :class:`Reproduction`; :func:`render_report`,
:meth:`Reproduction.summary` and :func:`render_figures` turn it into ``report.md``,
``results.json`` and the PNG figures, which :func:`reproduce` writes into the output
folder, each file atomically.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import ersa
from ersa.boundary import BoundaryResult, BoundarySettings, flutter_boundary
from ersa.design.era import GainVerification, verify_gains
from ersa.device import DeviceDesign, preliminary_design
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.io import atomic_write_text, json_dumps
from ersa.lmi import LMIDesign, design_gains
from ersa.paper import (
    PAPER_GAINS,
    PAPER_TABLE2,
    PRELIMINARY_DESIGN,
    PUBLISHED_SPEEDS,
    RFA_LAGS,
    TABLE1,
    V_CRIT_UNCONTROLLED,
)
from ersa.rfa import FlutterDerivatives, RFAFit, fit_rfa, flat_plate_derivatives, read_derivatives
from ersa.scenarios import (
    Scenario,
    ScenarioResult,
    compare_dampers,
    comparison_markdown,
    paper_reference,
    run_scenario,
)

STAGES = ("RFA fit and Fig. 3", "critical speeds", "LMI design", "Table 1", "Table 2 and Fig. 4",
          "preliminary design")


def _rel(ersa_value, paper_value) -> str:
    if ersa_value is None or paper_value in (None, 0):
        return "–"
    return f"{100 * (ersa_value - paper_value) / abs(paper_value):+.1f} %"


def _row(name: str, ersa_value, paper_value, fmt: str = "{:.2f}") -> str:
    def show(value):
        return "–" if value is None else fmt.format(value)
    difference = _rel(ersa_value, paper_value)
    return f"| {name} | {show(ersa_value)} | {show(paper_value)} | {difference} |"


HEADER = "| quantity | ersa | paper | difference |\n|---|---|---|---|"


@dataclass(frozen=True, eq=False)
class Reproduction:
    """Everything :func:`compute_reproduction` found, ready to render.

    Attributes
    ----------
    config : Config
        The paper's example.
    quick : bool
        Shortened scenarios and sweeps (a smoke run).
    derivatives : FlutterDerivatives
        The example's derivatives; ``fit`` is their RFA (Eq. 18).
    fit : RFAFit
    v_refit : float or None
        v_crit of the bare deck with the refitted RFA [m/s].
    speeds : dict
        Linear v_crit [m/s] by damper name (state space); ``pk`` the bare deck's by p-k.
    pk : float or None
    design : LMIDesign
        ersa's own gains; ``checks`` their and the paper's verification by name.
    checks : dict
    table1 : dict
        BoundaryResult by gain set ("paper gains", "ersa LMI").
    comparison : dict
        Table 2 (:func:`~ersa.scenarios.compare_dampers`) at ``tus`` over ``duration`` [s].
    tus : list of float
    duration : float
    scenario : ScenarioResult
        The Fig. 4 scenario (ERA, Tu = 20 %).
    devices : dict
        Preliminary designs by "damper, source of J".
    seconds : float
        Wall time of the stages [s].
    startup_seconds : float, optional
        Wall time from the start of the command to the first stage [s] (Python, the
        imports), when the command's start is known (``started``).
    wall_seconds : float, optional
        Wall time from the start of the command until the report is written [s]: the
        start-up, the stages and the figures.
    """

    config: ersa.Config
    quick: bool
    derivatives: FlutterDerivatives
    fit: RFAFit
    v_refit: float | None
    speeds: dict[str, float | None]
    pk: float | None
    design: LMIDesign
    checks: dict[str, GainVerification]
    table1: dict[str, BoundaryResult]
    comparison: dict
    tus: list[float]
    duration: float
    scenario: ScenarioResult
    devices: dict[str, DeviceDesign]
    seconds: float
    startup_seconds: float | None = None
    wall_seconds: float | None = None

    @property
    def alpha0(self) -> list[float]:
        """The amplitudes of Table 1 that were computed [rad]."""
        return list(self.table1["paper gains"].alpha0)

    def summary(self) -> dict:
        """The results written to ``results.json``."""
        return {"quick": self.quick, "rfa": self.fit.summary(),
                "critical_speeds": {"statespace": self.speeds, "pk_uncontrolled": self.pk},
                "lmi": {"design": self.design.summary(),
                        "verification": {k: v.summary() for k, v in self.checks.items()}},
                "table1": {k: v.summary() for k, v in self.table1.items()},
                "table2": self.comparison,
                "design": {k: v.summary() for k, v in self.devices.items()},
                "seconds": self.seconds, "startup_seconds": self.startup_seconds,
                "wall_seconds": self.wall_seconds}


def compute_reproduction(quick: bool = False, progress: Callable[[str], None] | None = None,
                         command_start: float | None = None) -> Reproduction:
    """Run every stage on the paper's example; nothing is written. ``command_start``: the
    ``time.perf_counter()`` at which the command started, to report its start-up."""
    say = progress or (lambda _text: None)
    config = ersa.load_config(ersa.example_path())
    started = time.perf_counter()
    startup = None if command_start is None else started - command_start

    def stage(i: int) -> None:
        say(f"[{i + 1}/{len(STAGES)}] {STAGES[i]} ({time.perf_counter() - started:.1f} s)")

    stage(0)  # RFA fit
    data = read_derivatives(ersa.example_path("great_belt_derivatives.csv"))
    fit = fit_rfa(data, 2, starts=2 if quick else 4)
    refitted = dataclasses.replace(config, aero=fit.rfa)
    v_refit = critical_speed(ersa.build_model(refitted, None)).v_crit
    stage(1)  # critical speeds
    speeds = {name: critical_speed(ersa.build_model(config, name), v_range=(1, 150)).v_crit
              for name in ("none", "rmd", "memd", "era")}
    pk = pk_critical_speed(config, None, data).v_crit
    stage(2)  # LMI design beside the paper's gains
    design = design_gains(config, "era")
    checks = {"paper": verify_gains(config, PAPER_GAINS, "era"),
              "ersa": verify_gains(config, design.controller, "era")}
    stage(3)  # Table 1
    alpha0 = TABLE1["alpha0"] if not quick else TABLE1["alpha0"][::2]
    bsettings = BoundarySettings(duration=120.0 if quick else 300.0, tol=0.5 if quick else 0.1)
    era_mine = dataclasses.replace(config.dampers["era"], controller=design.controller)
    table1 = {"paper gains": flutter_boundary(config, "era", alpha0, bsettings, workers=1),
              "ersa LMI": flutter_boundary(config, era_mine, alpha0, bsettings, workers=1)}
    stage(4)  # Table 2 and Fig. 4
    tus = [0.2] if quick else [0.01, 0.05, 0.2]
    duration = 60.0 if quick else 300.0
    comparison = compare_dampers(config, tus, duration=duration)
    scenario = run_scenario(config, "era", Scenario(turbulence_intensity=0.2,
                                                    duration=duration))
    stage(5)  # preliminary design, with the paper's J9–J12 (Tu = 20 %) and with ersa's
    d = comparison["dampers"]
    given = {"paper J": {name: {k: PAPER_TABLE2[name][k][2] for k in ("J9", "J10", "J11", "J12")}
                         for name in ("era", "rmd")},
             "ersa J": {name: {k: d[name][k][-1] for k in ("J9", "J10", "J11", "J12")}
                        for name in ("era", "rmd")}}
    devices = {}
    for name, gear in (("era", 80.0), ("rmd", 40.0)):
        for source in ("paper J", "ersa J"):
            devices[f"{name}, {source}"] = preliminary_design(
                config, name, SPAN, gear=gear, given=given[source][name],
                duration=300.0 if not quick else duration)
    return Reproduction(config, quick, data, fit, v_refit, speeds, pk, design, checks, table1,
                        comparison, tus, duration, scenario, devices,
                        time.perf_counter() - started, startup)


SPAN = 1624.0
"""Main span of the Great Belt East Bridge [m], for the preliminary design."""


FIGURES = ("fig3_derivatives.png", "table1_boundary.png", "fig4_scenario.png")
OUTPUTS = (*FIGURES, "results.json", "report.md")
"""The files :func:`reproduce` writes in its folder (checked before any work)."""


def render_figures(r: Reproduction, out: str | Path) -> list[Path]:
    """Fig. 3, Table 1 and Fig. 4 as PNG files in ``out``; returns their paths."""
    from ersa.plots import plot_boundary, plot_derivatives, plot_scenario

    out = Path(out)
    paths = [out / name for name in FIGURES]
    plot_derivatives(r.derivatives, r.fit.rfa, flat_plate_derivatives(), paths[0],
                     title="Flutter derivatives (o), 2-lag RFA (line), flat plate (--)")
    plot_boundary({k: (v.alpha0, v.v_crit) for k, v in r.table1.items()}, paths[1], TABLE1)
    plot_scenario(r.scenario, paths[2])
    return paths


def render_report(r: Reproduction) -> str:
    """The Markdown report, ersa's figures beside the paper's."""
    config, fit, data, speeds, quick = r.config, r.fit, r.derivatives, r.speeds, r.quick
    sections: list[str] = [
        "# ersa reproduction of *Bridge flutter control using eccentric rotational actuators*",
        "", f"Example: {config.source} (Great Belt East Bridge, erection stage; data of "
        "docs/theory.md §11). " + ("**Quick smoke run: shortened scenarios and sweeps.**" if quick
                            else "")]
    sections += ["", "## 1. Rational function approximation (Eq. 18, Fig. 3)", "",
                 f"Minimum-state fit with N = 2 lags of {len(data.k)} derivatives sampled from "
                 f"Eq. (25): maximum relative error {100 * fit.max_rel_error:.2e} %, "
                 f"{fit.seconds:.2f} s.", "", HEADER,
                 _row("lag R1", fit.lags[0], RFA_LAGS[0], "{:.4f}"),
                 _row("lag R2", fit.lags[1], RFA_LAGS[1], "{:.4f}"),
                 _row("v_crit of the refitted RFA [m/s]", r.v_refit, V_CRIT_UNCONTROLLED), "",
                 "![Fig. 3](fig3_derivatives.png)"]
    sections += ["", "## 2. Linear critical wind speeds", "", HEADER,
                 _row("uncontrolled, state space [m/s]", speeds["none"], V_CRIT_UNCONTROLLED),
                 _row("uncontrolled, p-k on the derivatives [m/s]", r.pk, V_CRIT_UNCONTROLLED),
                 _row("RMD (J1 = 27.2 %) [m/s]", speeds["rmd"], PUBLISHED_SPEEDS["rmd"]),
                 _row("MEMD (J1 = 27.2 %) [m/s]", speeds["memd"], PUBLISHED_SPEEDS["memd"]),
                 _row("ERA with K1, linearised [m/s]", speeds["era"], PUBLISHED_SPEEDS["era"])]
    design, mine = r.design, r.design.controller
    sections += ["", "## 3. LMI gain scheduling (Eq. 12, Eq. 26)", "",
                 f"Vertex LMIs (decay rate {design.settings.decay_rate:g}, |u| ≤ "
                 f"{design.settings.u_max:g} on the unit ball), solved by Clarabel in "
                 f"{design.solve_seconds:.2f} s, status {design.status}.", "",
                 "| gains | K1 | K2 | linear v_crit [m/s] | least decay over ρ |",
                 "|---|---|---|---|---|"]
    for label, key, gains in (("paper (Eq. 26)", "paper", PAPER_GAINS), ("ersa LMI", "ersa", mine)):
        check = r.checks[key]
        sections.append(f"| {label} | {np.round(gains.K1, 4).tolist()} | "
                        f"{np.round(gains.K2, 4).tolist()} | {check.v_crit_k1:.2f} | "
                        f"{check.decay_rate.min():+.4f} at ρ = {check.worst_rho:+.2f} |")
    paper_v = dict(zip(TABLE1["alpha0"], TABLE1["v_crit"], strict=True))
    sections += ["", "## 4. Amplitude-dependent critical speed (Table 1)", "",
                 "| α0 [rad] | paper | ersa, paper's gains | difference | ersa, own LMI gains "
                 "| difference |", "|---|---|---|---|---|---|"]
    for i, a in enumerate(r.alpha0):
        vp, vo = r.table1["paper gains"].v_crit[i], r.table1["ersa LMI"].v_crit[i]
        sections.append(f"| {a:g} | {paper_v[a]:.1f} | {vp:.2f} | {_rel(vp, paper_v[a])} | "
                        f"{vo:.2f} | {_rel(vo, paper_v[a])} |")
    sections += ["", "![Table 1](table1_boundary.png)"]
    paper_table = paper_reference(config)
    if quick:
        paper_table = {n: {k: (v[-1:] if isinstance(v, list) else v) for k, v in t.items()}
                       for n, t in paper_table.items()}
    d = r.comparison["dampers"]
    ratios = [(f"J9({other.upper()}) / J9(ERA) at Tu = {100 * tu:g} %",
               d[other]["J9"][i] / d["era"]["J9"][i],
               PAPER_TABLE2[other]["J9"][PAPER_TABLE2["tu"].index(tu)]
               / PAPER_TABLE2["era"]["J9"][PAPER_TABLE2["tu"].index(tu)])
              for other in ("rmd", "memd") for i, tu in enumerate(r.tus)]
    sections += ["", "## 5. Performance of the dampers (Table 2) and the Fig. 4 scenario", "",
                 f"v = 35 m/s, {r.duration:g} s, seed 1, Davenport spectrum (L = 1200 m) up to "
                 "1 Hz. Absolute energies depend on the buffeting load; the ratios between "
                 "dampers are the stable figures.", "",
                 comparison_markdown(r.comparison, paper_table), HEADER]
    sections += [_row(name, a, b, "{:.2f}") for name, a, b in ratios]
    sections += ["", "![Fig. 4](fig4_scenario.png)"]
    sections += ["", f"## 6. Preliminary design (Section 5), L = {SPAN:g} m", "",
                 "Half-sine torsional mode: generalised quantity = per-length value × L/2. "
                 "Motors ABB M3BP 400 LKC (3.2 × 4547 N m, 1491 rpm); gears 80:1 (ERA) and "
                 "40:1 (RMD). With the paper's J9–J12 (Tu = 20 %) and with ersa's.", "",
                 HEADER]
    for name in ("era", "rmd"):
        p, o = r.devices[f"{name}, paper J"], r.devices[f"{name}, ersa J"]
        n, ref = name.upper(), {k: PRELIMINARY_DESIGN[f"{name}_{k}"]
                                for k in ("mass_t", "mean_MW", "peak_MW", "motors")}
        sections += [
            _row(f"{n} lumped mass [t]", p.mass / 1e3, ref["mass_t"]),
            _row(f"{n} mean power, paper's J9 [MW]", p.mean_power / 1e6, ref["mean_MW"],
                 "{:.3f}"),
            _row(f"{n} peak power, paper's J10 [MW]", p.peak_power / 1e6, ref["peak_MW"],
                 "{:.3f}"),
            _row(f"{n} motors per actuator, paper's J11", p.motors, ref["motors"], "{:.0f}"),
            _row(f"{n} mean power, ersa's J9 [MW]", o.mean_power / 1e6, ref["mean_MW"],
                 "{:.3f}"),
            _row(f"{n} peak power, ersa's J10 [MW]", o.peak_power / 1e6, ref["peak_MW"],
                 "{:.3f}"),
            _row(f"{n} motors per actuator, ersa's J11", o.motors, ref["motors"], "{:.0f}")]
    if r.wall_seconds is None:
        sections += ["", f"Run time: {r.seconds:.1f} s for the stages (the start-up of a "
                     "new process and the figures not counted)."]
    else:
        startup = "" if r.startup_seconds is None else \
            f"{r.startup_seconds:.1f} s of start-up (Python, the imports), "
        sections += ["", f"Run time: {r.wall_seconds:.1f} s from the start of the command "
                     f"to this report: {startup}{r.seconds:.1f} s for the stages, the rest "
                     "for the figures."]
    return "\n".join(sections) + "\n"


def reproduce(out_dir: str | Path = "ersa-out", quick: bool = False,
              progress: Callable[[str], None] | None = None,
              command_start: float | None = None) -> dict:
    """Run every stage and write the report; returns the results written to JSON.

    Parameters
    ----------
    out_dir : path
        Folder of ``report.md``, ``results.json`` and the figures (created if needed).
    quick : bool
        Shortened scenarios and sweeps, for a smoke run.
    progress : callable, optional
        Called with one line per stage.
    command_start : float, optional
        ``time.perf_counter()`` at the start of the command (of its process, for
        ``ersa reproduce``): the report's run time then counts from it, start-up included.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda _text: None)
    r = compute_reproduction(quick, progress, command_start)
    render_figures(r, out)
    if command_start is not None:
        r = dataclasses.replace(r, wall_seconds=time.perf_counter() - command_start)
    results = r.summary()
    atomic_write_text(out / "results.json", json_dumps(results, indent=1))
    atomic_write_text(out / "report.md", render_report(r))
    say(f"wrote {out / 'report.md'} ({r.seconds:.1f} s for the stages"
        + ("" if r.wall_seconds is None else f", {r.wall_seconds:.1f} s in all") + ")")
    return results


