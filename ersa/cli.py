"""The ``ersa`` command line.

Every command prints a readable summary by default; with ``--json`` stdout carries one
JSON object and nothing else, while progress and messages go to stderr. A problem with
the input is one line on stderr and exit code 2, never a traceback; an internal failure is
one line and exit code 1 (``ERSA_DEBUG=1`` shows the traceback). SIGINT and SIGTERM stop a
command cleanly (exit 130 and 143), keeping any finished work a checkpoint holds.

Option defaults are read from the settings dataclasses and the analyses' signatures, so
they are stated once, in the library.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import inspect
import io
import math
import os
import signal
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ersa.errors import (
    ErsaError,
    InputError,
    Terminated,
    clear_interrupt,
    pending_interrupt,
    raise_if_interrupted,
    record_interrupt,
)

COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def command(name: str) -> Callable:
    def register(fn: Callable[[argparse.Namespace], int]) -> Callable:
        COMMANDS[name] = fn
        return fn
    return register


_LINE_OPEN = [False]
"""A progress line is being written: a signal that ends the command in the middle of it
(``print`` writes the text and its newline apart) finds its own line's start here."""


def message(text: str) -> None:
    """Progress and notes: always stderr, so ``--json`` output stays clean."""
    _LINE_OPEN[0] = True
    sys.stderr.write(text + "\n")
    sys.stderr.flush()
    _LINE_OPEN[0] = False


_JSON_OUT: list[list[str]] = []
"""The JSON of the ``--json`` command that runs, kept until it ends: meanwhile standard
output goes to standard error (:func:`ersa.io.stdout_to_stderr`), so that nothing a plugin
or a library prints can reach it."""


def emit_json(payload: Any) -> None:
    """One JSON object on stdout; NaN and infinities become null (valid JSON)."""
    from ersa.io import json_dumps

    text = json_dumps(payload) + "\n"
    if _JSON_OUT:
        _JSON_OUT[-1].append(text)
    else:
        sys.stdout.write(text)


def _draw(args: argparse.Namespace, plot: str, *data: Any) -> None:
    """``ersa.plots.<plot>(*data, path)`` when the command was given ``--plot path``."""
    if args.plot:
        from ersa import plots

        getattr(plots, plot)(*data, args.plot)
        message(f"wrote {args.plot}")


def _load(args: argparse.Namespace, needs_damper: str = ""):
    """Config and damper (with any ``--controller`` override) shared by the commands;
    ``needs_damper`` names the job for the error when the command needs a damper."""
    import ersa

    config = ersa.load_config(args.config)
    damper = config.damper(getattr(args, "damper", None))
    controller_file = getattr(args, "controller", None)
    if controller_file:
        if damper is None:
            raise ErsaError(f"{controller_file}: --controller needs a damper (--damper NAME)")
        from ersa.models.system import replace_controller

        damper = replace_controller(damper, ersa.load_controller(controller_file),
                                    controller_file)
    if needs_damper and damper is None:
        raise ErsaError(f"{args.config}: dampers: {needs_damper} needs a damper (--damper NAME)")
    return config, damper


@command("simulate")
def _simulate(args: argparse.Namespace) -> int:
    import ersa

    config, damper = _load(args)
    model = ersa.build_model(config, damper)
    name = model.damper_name
    message(f"simulating {name} at v = {args.v:g} m/s, alpha0 = {args.alpha0:g} rad, "
            f"{args.duration:g} s ({args.integrator}, dt = {args.dt:g} s)")
    result = ersa.simulate(model, args.v, args.duration, {"alpha": args.alpha0},
                           dt=args.dt, integrator=args.integrator)
    if args.stations:
        from ersa.models.modal import with_stations

        result = with_stations(model, result, args.stations)
    if args.out:
        result.to_csv(args.out)
        message(f"wrote {args.out}")
    if args.phase_plot:
        from ersa.plots import plot_phase_portrait

        plot_phase_portrait(result, args.phase_plot)
        message(f"wrote {args.phase_plot}")
    from ersa.boundary import classify_free_vibration

    response = classify_free_vibration(config, result, damper=damper)
    summary = result.summary()
    summary["response"] = {"kind": response.kind, "growth_rate": response.growth_rate,
                           "unstable": response.unstable}
    if args.json:
        emit_json(summary)
        return 0
    state = f"DIVERGED at t = {result.t_diverged:.2f} s" if result.diverged else "bounded"
    print(f"{name} at v = {args.v:g} m/s: {state}, t_final = {summary['t_final']:g} s")
    print(f"{'state':>12} {'max |x|':>12} {'last tenth':>12}")
    for key, peak in summary["max_abs"].items():
        print(f"{key:>12} {peak:12.4g} {summary['max_abs_last_tenth'][key]:12.4g}")
    print(f"control energy E_c = {summary['energy']:.4g} J/m, "
          f"peak power = {summary['peak_power']:.4g} W/m")
    print(f"response of alpha: {response.kind} (envelope growth rate "
          f"{response.growth_rate:+.3g} 1/s)")
    if result.actuator is not None:
        figures = result.actuator
        for key in figures["saturation_fraction"]:
            unit = result.units.get(key, "")
            print(f"actuator {key}: saturated {100 * figures['saturation_fraction'][key]:.3g} "
                  f"% of the time, peak rate {figures['peak_rate'][key]:.4g} {unit}/s")
        print(f"end-stop hits: {figures['end_stop_hits']}")
    if result.controller is not None:
        print(nmpc_line(result.controller))
    return 0


def nmpc_line(figures: dict) -> str:
    """One line of an NMPC run's figures: fallbacks and solve time against the sample."""
    return (f"nmpc: {figures['samples']} samples, {figures['fallbacks']} fallbacks to the "
            f"linear law; solve time median {1e3 * figures['median_solve_s']:.0f} ms wall "
            f"({1e3 * figures['median_cpu_s']:.0f} ms CPU), max "
            f"{1e3 * figures['max_solve_s']:.0f} ms, against the sample time "
            f"{1e3 * figures['sample_time']:.0f} ms: "
            f"{'real time' if figures['real_time'] else 'NOT real time'} on "
            f"{figures['hardware']}")


@command("fit-rfa")
def _fit_rfa(args: argparse.Namespace) -> int:
    import dataclasses

    import numpy as np

    from ersa.models.aerodata import save_rfa
    from ersa.rfa import FitConstraints, fit_rfa, flat_plate_derivatives, read_derivatives
    from ersa.rfa.constraints import mass_ratio
    from ersa.rfa.derivatives import check_convention, unknowns_per_element

    if (not args.data) == (not args.theodorsen):
        raise ErsaError("fit-rfa: give either DATA.csv (or one file per group of columns) "
                        "or --theodorsen")
    from ersa.rfa.fitting import check_error_points

    check_error_points(args.error_at)
    lags = args.lag_values if args.lag_values else args.lags
    n_lags = len(lags) if isinstance(lags, list) else lags
    if args.theodorsen:
        data = flat_plate_derivatives()
    else:
        data = read_derivatives(args.data, unknowns_per_element(args.method, n_lags))
        for note in (data.unused_note(), *check_convention(data)):
            if note:
                message(note)
    constraints = FitConstraints(
        steady_state=None if args.steady_state is None else
        np.reshape(args.steady_state, (2, 2)), no_mass_term=args.no_mass_term,
        weight_range=None if args.weight_range is None else tuple(args.weight_range),
        weight=args.weight, mass_margin=args.mass_margin,
        lag_bounds=None if args.lag_bounds is None else tuple(args.lag_bounds))
    if args.section:
        import ersa

        config = ersa.load_config(args.section)
        s = config.section
        constraints = dataclasses.replace(constraints, mass_ratio=mass_ratio(
            s.mass, s.static_unbalance, s.inertia, config.air.density, s.half_width))
    message(f"fitting {args.method} RFA with {n_lags} lag(s) to {data.k.size} reduced "
            f"frequencies of {data.source or 'theodorsen'}")
    options = {"progress": message, "starts": args.starts} if args.method == "minimum-state" \
        else {}
    fit = fit_rfa(data, lags, args.method, constraints, **options)
    for line in fit.warnings:
        message(f"warning: {line}")
    if args.out:
        save_rfa(fit.rfa, args.out, f"RFA fitted by ersa fit-rfa ({fit.method}) to "
                                    f"{data.source}; max relative error "
                                    f"{fit.max_rel_error:.3e}")
        message(f"wrote {args.out}")
    if args.plot:
        from ersa.plots import plot_derivatives

        reference = flat_plate_derivatives() if not args.theodorsen else None
        plot_derivatives(data, fit.rfa, reference, args.plot,
                         title=f"{fit.method} RFA, N = {n_lags}, max error "
                               f"{100 * fit.max_rel_error:.2f} %")
        message(f"wrote {args.plot}")
    summary = fit.summary(args.error_at or ())
    if args.section:
        from ersa.flutter.aeromodel import check_fit

        message("flutter check of the fit: state space on it against p-k on the data")
        summary["flutter_check"] = check_fit(config, fit.rfa, data, constraints=constraints)
    if args.json:
        emit_json(summary)
        return 0
    print(f"{fit.method} RFA with lags {np.round(fit.lags, 5).tolist()} "
          f"in {fit.seconds:.2f} s")
    for element, error in fit.element_errors.items():
        print(f"  c_{element}: max relative error {100 * error:.4f} %")
    print(f"  maximum: {100 * fit.max_rel_error:.4f} % (k = {data.k[0]:.4g} to "
          f"{data.k[-1]:.4g})")
    print("  pointwise, against each element's size at that V* (pointwise_errors):")
    for name, item in summary["pointwise"].items():
        print(f"    {name}*: max {100 * item['error']:.3g} % at V* = {item['v_star']:.4g} "
              f"(k = {item['k']:.4g})")
    for item in summary["error_at"]:
        print(f"  at k = {item['k']:.4g}: {100 * item['error']:.4f} %")
    check = summary.get("flutter_check")
    if check is not None:
        def speed(v):
            return "none" if v is None else f"{v:.2f} m/s"
        print(f"  flutter check on {args.section}: the fit {speed(check['fit']['v_crit'])} "
              f"({check['fit']['kind']}), p-k on the data {speed(check['pk']['v_crit'])} "
              f"({check['pk']['kind']}): "
              + ("accepted" if check["accepted"] else f"REJECTED, {check['problem']}"))
    return 0


def _fit_at_flutter(config, result) -> dict | None:
    """How well the RFA behind a state-space result fits its derivatives, at the flutter
    frequency k = 2π f b / v_crit and at the data (``None``: the model is an RFA)."""
    import math

    from ersa.flutter.aeromodel import aero_model, fit_quality

    quality = fit_quality(config)
    if quality is None:
        return None
    k_range = quality["k_range"]
    out = {"max_rel_error": quality["max_rel_error"], "k_range": k_range,
           "record": aero_model(config).summary()}
    f, v = result.frequency_hz, result.v_crit
    if v is not None and f is not None and math.isfinite(f) and f > 0:
        k = 2 * math.pi * f * config.section.half_width / v
        out |= {"k_flutter": k, "error_at_flutter": quality["error_at"](k),
                "inside_data": k_range[0] <= k <= k_range[1]}
    return out


@command("flutter")
def _flutter(args: argparse.Namespace) -> int:

    import ersa
    from ersa.flutter import critical_speed, operating_point, pk_critical_speed
    from ersa.flutter.aeromodel import derivative_check_cached

    config, damper = _load(args)
    if getattr(damper, "actuator", None) is not None:
        message(f"note: {damper.name}'s actuator is taken as ideal here; `ersa margins` "
                "includes its delay, lag and sampling (docs/actuators.md)")
    lo, hi = args.v_range
    check = None
    if args.modes:
        config = _select_modes(config, args.modes)
    if args.method in ("pk", "pk-full"):  # pk-full: every mode by full eigenproblems
        result = pk_critical_speed(config, damper, v_range=(lo, hi), v_step=args.v_step,
                                   gamma=args.gamma,
                                   solver="full" if args.method == "pk-full" else
                                   "continuation",
                                   whole_curve=bool(args.whole_curve or args.plot))
    else:
        # the description's one checked RFA (ersa.aero_model); a fit that failed its
        # checks is shown with the warning, not refused: this is its check
        model = ersa.build_model(config, damper, job=None)
        result = critical_speed(model, (lo, hi), args.v_step,
                                operating_point(model, args.gamma))
        check = derivative_check_cached(config, damper, result, v_step=args.v_step,
                                        gamma=args.gamma)
    fit = _fit_at_flutter(config, result) if args.method == "statespace" else None
    warnings = list(result.warnings)
    if check is not None:
        warnings += check["pk_warnings"] + ([check["warning"]] if check["warning"] else [])
    for line in dict.fromkeys(warnings):
        message(f"ersa: warning: {line}")
    _draw(args, "plot_flutter", result)
    if args.json:
        summary = result.summary() | ({} if fit is None else {"rfa_fit": fit})
        if check is not None:
            summary["pk_on_derivatives"] = {k: v for k, v in check.items()
                                            if k != "pk_warnings"}
            summary["warnings"] = list(dict.fromkeys(warnings))
        emit_json(summary)
        return 0
    if fit is not None and "error_at_flutter" in fit:
        where = "inside" if fit["inside_data"] else "OUTSIDE"
        message(f"RFA fit: {100 * fit['error_at_flutter']:.2f} % from the interpolated "
                f"derivatives at the flutter frequency k = {fit['k_flutter']:.4g} ({where} "
                f"the data's k = {fit['k_range'][0]:.4g} to {fit['k_range'][1]:.4g}); "
                f"largest error at the data points {100 * fit['max_rel_error']:.2f} %")
    print(f"{result.damper}: {result.message}")
    if "note" in result.details:
        print(f"  note: {result.details['note']}")
    if check is not None and check["v_crit_pk"] is not None:
        print(f"  p-k on the raw derivatives: {check['v_crit_pk']:.2f} m/s")
    if "mode_shares" in result.details:
        shares = result.details["mode_shares"]
        print("  modes in the flutter mode (share of kinetic energy): " + ", ".join(
            f"{m} {100 * shares[m]:.1f} %" for m in sorted(shares, key=lambda m: -shares[m])))
    elif result.mode_shape is not None:
        h = result.mode_shape["h/b"]
        import cmath

        print(f"  {result.kind} mode: h/b = {abs(h):.3f} at {cmath.phase(h) * 57.29578:+.1f} "
              "deg relative to alpha")
    if result.details.get("free_coordinates"):
        print("  free coordinates (neutral zero roots, left out): "
              + ", ".join(result.details["free_coordinates"]))
    return 0


def _select_modes(config, names: list[str]):
    """The description with only the modes ``names`` of its span model."""
    import dataclasses

    if config.structure is None:
        raise ErsaError(f"{config.source}: --modes needs a span model "
                        '([structure] model = "modal")')
    return dataclasses.replace(config, structure=config.structure.select(names))


@command("placement")
def _placement(args: argparse.Namespace) -> int:
    from ersa.placement import placement_study

    config, damper = _load(args, needs_damper="placement")
    study = placement_study(config, damper, args.positions, length=args.length,
                            v_range=tuple(args.v_range), v_step=args.v_step)
    _draw(args, "plot_placement", study)
    if args.json:
        emit_json(study.summary())
        return 0
    print(f"{study.damper} of {study.length:g} m at the stations (bare deck: "
          f"{_speed(study.bare)}):")
    print(f"{'x [m]':>10} {'v_crit [m/s]':>14}")
    for x, v in zip(study.positions, study.v_crit, strict=True):
        print(f"{x:10.1f} {_speed(v):>14}")
    return 0


def _speed(value) -> str:
    return "none" if value is None else f"{value:.2f}"


@command("calibrate")
def _calibrate(args: argparse.Namespace) -> int:
    from ersa.flutter import calibrate

    config, damper = _load(args)
    value, _ = calibrate(config, args.parameter, args.critical_speed, damper)
    if args.json:
        emit_json({"parameter": args.parameter, "value": value,
                   "critical_speed": args.critical_speed})
        return 0
    print(f"{args.parameter} = {value:.6g} gives v_crit = {args.critical_speed:g} m/s")
    return 0


@command("wind")
def _wind(args: argparse.Namespace) -> int:
    from ersa.wind import generate_wind

    if args.stations is not None or args.span is not None or args.components != ["u"]:
        return _wind_field(args)
    record = generate_wind(args.v, args.tu, args.duration, args.dt, seed=args.seed,
                           spectrum=args.spectrum, f_max=args.f_max)
    record.to_csv(args.out)
    message(f"wrote {args.out}: {record.t.size} samples, Tu = "
            f"{record.sigma / record.mean_speed:.4f} ({record.spectrum_name}, {record.method})")
    if args.json:
        emit_json({"out": args.out, "samples": int(record.t.size),
                   "turbulence_intensity": record.sigma / record.mean_speed,
                   "sigma": record.sigma, "spectrum": record.spectrum_name,
                   "method": record.method, "seed": record.seed})
    return 0


def _wind_field(args: argparse.Namespace) -> int:
    """``ersa wind`` at several stations (docs/turbulence.md)."""
    import numpy as np

    from ersa.wind.field import FieldSettings, generate_field

    if args.stations is not None and args.span is not None:
        raise InputError("give --stations or --span with --n-stations, not both")
    if args.span is not None:
        if not (args.span > 0 and args.n_stations >= 2):
            raise InputError("--span must be positive and --n-stations at least 2")
        stations = np.linspace(0.0, args.span, args.n_stations)
    else:
        stations = np.array(args.stations if args.stations is not None else [0.0])
    settings = FieldSettings(components=tuple(args.components), spectrum=args.spectrum,
                             vertical_spectrum=args.vertical_spectrum,
                             vertical_ratio=args.vertical_ratio, decay_u=args.decay_u,
                             decay_w=args.decay_w, f_max=args.f_max)
    field = generate_field(args.v, args.tu, args.duration, args.dt, stations, args.seed,
                           settings)
    field.to_csv(args.out)
    message(f"wrote {args.out}: {field.t.size} samples at {stations.size} stations, "
            f"components {' '.join(field.components)}")
    if args.json:
        emit_json({"out": args.out, "samples": int(field.t.size),
                   "stations": stations.tolist(), "components": list(field.components),
                   "sigma": {c: float(v.std(axis=0).mean()) for c, v in
                             field.components.items()},
                   "spectrum": settings.spectrum_of("u").name,
                   "vertical_spectrum": settings.spectrum_of("w").name,
                   "decay_u": settings.decay_u, "decay_w": settings.decay_w,
                   "seed": field.seed, "method": settings.method})
    return 0


def _scenario_from(args: argparse.Namespace):
    from ersa.scenarios import Scenario

    extra = {"components": tuple(args.components), "admittance": args.admittance} \
        if "components" in args else {}
    return Scenario(wind_speed=args.v, turbulence_intensity=args.tu, duration=args.duration,
                    dt=args.dt, seed=args.seed, spectrum=args.spectrum, f_max=args.f_max,
                    **extra)


@command("scenario")
def _scenario(args: argparse.Namespace) -> int:
    from ersa.scenarios import run_scenario

    config, damper = _load(args, "a scenario")
    message(f"scenario: {damper.name} at v = {args.v:g} m/s, Tu = {100 * args.tu:g} %, "
            f"{args.duration:g} s, seed {args.seed}")
    result = run_scenario(config, damper, _scenario_from(args))
    if result.diverged:
        which = "controlled" if result.controlled.diverged else "uncontrolled"
        message(f"warning: the {which} run diverged; the criteria are undefined (NaN)")
    _draw(args, "plot_scenario", result)
    if args.json:
        emit_json(result.summary())
        return 0
    for key, value in result.criteria.items():
        print(f"{key:>16} = {value:.4g}")
    if result.controlled.controller is not None:
        print(nmpc_line(result.controlled.controller))
    return 0


@command("compare")
def _compare(args: argparse.Namespace) -> int:
    import ersa
    from ersa.io import atomic_write_text
    from ersa.scenarios import compare_dampers, comparison_csv, comparison_markdown, paper_reference

    config = ersa.load_config(args.config)
    if args.method != "time":  # Table 2's response criteria without simulation
        from ersa.buffeting import frequency_comparison
        from ersa.wind.field import FieldSettings

        comparison = frequency_comparison(
            config, args.tu, wind_speed=args.v, duration=args.duration,
            settings=FieldSettings(spectrum=args.spectrum, f_max=args.f_max))
    if args.method != "frequency":
        frequency = comparison if args.method == "both" else None
        comparison = compare_dampers(config, args.tu, duration=args.duration, seed=args.seed,
                                     wind_speed=args.v, dt=args.dt, spectrum=args.spectrum,
                                     f_max=args.f_max, progress=message)
        if frequency is not None:
            from ersa.buffeting import beside_time_domain

            comparison = beside_time_domain(comparison, frequency)
    paper = paper_reference(config)
    table = comparison_markdown(comparison, paper)
    if args.out:
        atomic_write_text(args.out, table)
        message(f"wrote {args.out}")
    if args.csv:
        atomic_write_text(args.csv, comparison_csv(comparison))
        message(f"wrote {args.csv}")
    if args.json:
        emit_json(comparison)
    else:
        print(table)
    return 0


# --------------------------------------------------------------------------- buffeting
def _buffeting_settings(args: argparse.Namespace):
    """The wind of ``buffeting`` and ``compare --method frequency`` as FieldSettings."""
    from ersa.wind.field import FieldSettings

    return FieldSettings(components=tuple(getattr(args, "components", ["u"])),
                         spectrum=args.spectrum,
                         vertical_spectrum=getattr(args, "vertical_spectrum", "vonkarman"),
                         vertical_ratio=getattr(args, "vertical_ratio", 0.5),
                         decay_u=getattr(args, "decay_u", 10.0),
                         decay_w=getattr(args, "decay_w", 8.0), f_max=args.f_max)


@command("buffeting")
def _buffeting(args: argparse.Namespace) -> int:
    import numpy as np

    from ersa.buffeting import buffeting_response
    from ersa.io import atomic_write_text

    config, damper = _load(args)
    if args.stations is not None and args.span is not None:
        raise InputError("give --stations or --span with --n-stations, not both")
    stations = args.stations
    if args.span is not None:
        if not (args.span > 0 and args.n_stations >= 2):
            raise InputError("--span must be positive and --n-stations at least 2")
        stations = np.linspace(0.0, args.span, args.n_stations)
    if stations is not None and config.structure is None:
        raise InputError(f"{args.config}: --stations need a span model ([structure])")
    result = buffeting_response(config, damper, args.v, args.tu,
                                settings=_buffeting_settings(args), duration=args.duration,
                                admittance=args.admittance, gamma=args.gamma,
                                stations=stations, n_frequencies=args.n_frequencies)
    message(f"buffeting: {result.damper} at v = {args.v:g} m/s, Tu = {100 * args.tu:g} %, "
            f"{result.frequencies_hz.size} frequencies, peaks over {args.duration:g} s")
    if result.extrapolated and max(result.extrapolated["share"].values()) >= 0.01:
        message(f"note: {result.extrapolated['note']}")
    check = None
    if args.rfa_check:
        from ersa.buffeting import rfa_check

        check = rfa_check(config, damper, args.v, args.tu, settings=_buffeting_settings(args),
                          duration=args.duration, admittance=args.admittance, gamma=args.gamma,
                          exact=result)
        low, high = check["band_hz"]
        for name, difference in check["relative_difference"].items():
            message(f"RFA check: sigma_{name} of the RFA's state space differs from the exact "
                    f"derivatives' by {100 * difference:.2f} % on {low:.4g}-{high:.4g} Hz (the "
                    f"fitted k), {100 * check['relative_difference_all'][name]:.2f} % on the "
                    f"whole band")
    if args.out:
        atomic_write_text(args.out, result.to_csv())
        message(f"wrote {args.out}")
    _draw(args, "plot_buffeting", result)
    if args.json:
        emit_json(result.summary() | ({"rfa_check": check} if check else {}))
        return 0
    print(f"{'output':>18} {'rms':>12} {'peak factor':>12} {'peak':>12}  unit")
    for name in result.names:
        print(f"{name:>18} {result.rms[name]:12.4g} {result.peak_factor[name]:12.3f} "
              f"{result.peak[name]:12.4g}  {result.units.get(name, '')}")
    for name, stats in result.power.items():
        print(f"{name:>18} mean {stats['mean']:.4g}, rms {stats['rms']:.4g}, energy over "
              f"{args.duration:g} s {stats['energy']:.4g}")
    return 0


def _buffeting_parser(sub) -> None:
    buf = sub.add_parser("buffeting", help="buffeting response in the frequency domain "
                                           "(PSDs, RMS, peaks)")
    _damper_options(buf, bare=True)
    buf.add_argument("--v", type=float, default=35.0, help="mean wind speed [m/s] (35)")
    buf.add_argument("--tu", type=float, default=0.05, help="turbulence intensity (0.05)")
    buf.add_argument("--duration", type=float, default=600.0,
                     help="duration of the expected peaks [s] (600)")
    buf.add_argument("--spectrum", choices=("davenport", "kaimal", "vonkarman"),
                     default="davenport", help="spectrum of u (davenport)")
    buf.add_argument("--f-max", type=float, default=1.0,
                     help="upper end of the wind band [Hz], as the scenarios' (1)")
    _field_options(buf)
    buf.add_argument("--admittance", choices=("sears", "liepmann"),
                     help="aerodynamic admittance (none: quasi-steady)")
    buf.add_argument("--gamma", type=float, help="ERA's arm angle of the operating point [rad]")
    buf.add_argument("--n-frequencies", type=int, default=2000,
                     help="log-spaced frequencies, resonances refined (2000)")
    buf.add_argument("--out", metavar="FILE.csv", help="write the PSDs")
    buf.add_argument("--plot", metavar="FILE.png", help="draw the PSDs on log axes")
    buf.add_argument("--rfa-check", action="store_true",
                     help="also the RMS from the time-domain model's RFA state space, and the "
                          "difference (section)")


@command("design-lmi")
def _design_lmi(args: argparse.Namespace) -> int:
    import ersa
    from ersa.design.era import verify_gains
    from ersa.io import atomic_write_text, toml_dumps
    from ersa.lmi import PRESETS, LMISettings, era_damper

    config = ersa.load_config(args.config)
    if args.preset:
        gains, summary = PRESETS[args.preset], {"preset": args.preset, "status": "preset"}
        summary.update({"K1": list(gains.K1), "K2": list(gains.K2)})
    elif args.tune:  # the ERA preset of the nonlinear stage (ersa.design.nonlinear)
        from ersa.design.nonlinear import NonlinearSettings, nonlinear_stage

        message("tuning: the nonlinear stage from the current gains, on the boundary at "
                "Table 1's amplitudes and J9 (ersa design --method tune tunes the linear "
                "models)")
        tuned = nonlinear_stage(config, args.damper, NonlinearSettings(energy_budget=1.0),
                                workers=1, progress=message)
        gains = tuned.controller
        message(f"best: worst ratio to the start's boundary {tuned.score:.3f}, J9 "
                f"{tuned.energy_ratio:.2f} x the start's"
                + ("; at least as good everywhere" if tuned.improved else ""))
        summary = {"status": "tuned", "K1": list(gains.K1), "K2": list(gains.K2),
                   "tune": tuned.summary()}
    else:
        from ersa.design import DesignSettings, design_controller

        LMISettings(decay_rate=args.decay, u_max=args.umax, radius=args.radius,
                    gain_weight=args.gain_weight)  # its own checks, named by its options
        era = era_damper(config, args.damper)
        n = era.normalisation(config.section)
        try:
            settings = DesignSettings(
                structure="eq12", decay_rate=args.decay / n.tau,
                max_input=args.umax * n.torque_scale,
                initial_state=(("alpha", args.radius / n.beta_c),),
                design_speeds=None if args.design_speed is None else (args.design_speed,),
                gain_weight=args.gain_weight, verify=False)
        except InputError as exc:  # this command's option is --design-speed (one)
            raise InputError(str(exc), "design_speed" if exc.parameter == "design_speeds"
                             else exc.parameter) from None
        message(f"note: ersa design-lmi is deprecated: it is the ERA preset of ersa design, "
                f"`ersa design {args.config} --damper {era.name} --structure eq12 "
                f"--decay-rate {settings.decay_rate:.6g} --max-input {settings.max_input:.6g} "
                f"--alpha0-box {args.radius / n.beta_c:.6g}`")
        message(f"LMI synthesis: decay {args.decay:g}, |u| <= {args.umax:g} on the ball "
                f"of radius {args.radius:g}"
                + ("" if args.design_speed is None else f", wind at {args.design_speed:g} m/s"))
        result = design_controller(config, era, settings)
        gains, summary = result.controller, dict(result.objective["lmi"])
    check = verify_gains(config, gains, args.damper)
    summary["verification"] = check.summary()
    if not args.no_boundary:
        import dataclasses

        from ersa.boundary import AMPLITUDES, flutter_boundary

        message("verifying: nonlinear free-vibration boundary at Table 1's amplitudes")
        era = era_damper(config, args.damper)
        compared = [("design", gains)]
        if config.paper_example:  # the paper's gains mean nothing on another bridge
            compared.append(("paper_gains", PRESETS["paper"]))
        boundary = {label: flutter_boundary(config, dataclasses.replace(era, controller=g),
                                            AMPLITUDES).v_crit for label, g in compared}
        summary["verification"]["boundary"] = {"alpha0": list(AMPLITUDES), **boundary}
    if args.out:
        comment = (f"# ERA gains of ersa design-lmi ({summary['status']}) for {args.config}\n")
        atomic_write_text(args.out, comment + toml_dumps({"controller": gains.to_table()}))
        message(f"wrote {args.out}")
    if args.json:
        emit_json(summary)
        return 0
    print(f"K1 = {[round(k, 4) for k in gains.K1]}")
    print(f"K2 = {[round(k, 4) for k in gains.K2]}")
    print(f"status {summary['status']}"
          + (f", vertex decay rate {summary['decay_rate']:.4f} (normalised), solved in "
             f"{summary['solve_seconds']:.2f} s" if "decay_rate" in summary else ""))
    v = summary["verification"]
    print(f"linear critical speed with aerodynamics: {v['v_crit_linear']:.2f} m/s (K1), "
          f"{v['v_crit_linear_k2']:.2f} m/s (K2)")
    print(f"blended law over rho in [-1, 1]: least decay rate {v['min_decay_rate']:+.4f} "
          f"at rho = {v['worst_rho']:+.2f} (verified, not certified)")
    if "boundary" in v:
        b = v["boundary"]
        paper = b.get("paper_gains")
        print(f"{'alpha0 [rad]':>12} {'v_crit, these gains':>20}"
              + ("" if paper is None else f" {'v_crit, paper gains':>20}"))
        for i, (a, mine) in enumerate(zip(b["alpha0"], b["design"], strict=True)):
            print(f"{a:12.4f} {mine:20.2f}" + ("" if paper is None else f" {paper[i]:20.2f}"))
    return 0


# ------------------------------------------------------------------ ersa design
@command("design")
def _design(args: argparse.Namespace) -> int:
    from ersa.design import DesignSettings
    from ersa.io import atomic_write_text, toml_dumps
    from ersa.workflows import design_and_verify

    config, damper = _load(args, "a design")
    d = DesignSettings()
    settings = DesignSettings(
        method=args.method, structure=args.structure,
        measurements=tuple(args.measurements) if args.measurements else None,
        target_speed=args.target_speed,
        design_speeds=tuple(args.design_speeds) if args.design_speeds else None,
        min_damping=args.min_damping, decay_rate=args.decay_rate, max_input=args.max_input,
        objective=args.objective, max_stroke=args.max_stroke, max_drift=args.max_drift,
        starts=args.starts, seed=args.seed,
        initial_state=(("alpha", args.alpha0_box),), h2_max=args.h2_max, tu=args.tu,
        duration=args.duration, verify=not args.no_verify, robust=args.robust,
        robust_scatter=args.scatter if args.scatter is not None else d.robust_scatter,
        robust_from_data=args.scatter_from_data, robust_samples=args.robust_samples,
        robust_models=args.robust_models, start=args.start, energy_budget=args.budget,
        evaluations=args.evaluations, alpha0=tuple(args.alpha0))
    result = design_and_verify(config, damper, settings, progress=message)
    summary = result.summary()
    if args.out:
        comment = (f"# {result.damper} controller of ersa design --method "
                   f"{result.settings.method} "
                   f"({result.status}) for {args.config}\n")
        atomic_write_text(args.out, comment + toml_dumps({"controller": summary["controller"]}))
        message(f"wrote {args.out}")
    failed = (result.verification or {}).get("failed")
    if failed:  # the design is kept (written, printed) with its verification's failure
        message(f"verification FAILED: {failed}")
    if args.json:
        emit_json(summary)
        return 1 if failed else 0
    print(toml_dumps({"controller": summary["controller"]}).strip())
    v = result.critical_speed
    value = result.objective.get("value")
    print(f"status {result.status}; {result.objective.get('name', 'objective')}: "
          f"{'-' if value is None else format(value, '.4g')}; solved in "
          f"{result.solve_seconds:.2f} s"
          + (f" (best of {result.objective['starts']} starts, from the "
             f"{result.objective['start']})" if "starts" in result.objective else ""))
    for c in result.constraints:
        # tune's rows carry no "met" (its solver's status says whether they hold)
        met = {True: "met", False: "NOT MET", None: c.get("kind", "")}[c.get("met")]
        flag = met + (", active" if c["active"] else "")
        print(f"  {c['name']:<26} {c['model']:<26} {c['value']:12.5g}  bound "
              f"{c['bound']:.5g}  ({flag})")
    show = {k: ("-" if x is None else f"{x:.2f}") for k, x in v.items()
            if not isinstance(x, str)}
    print(f"linear critical speed: {show['statespace']} m/s (state space), {show['pk']} m/s "
          f"(p-k); uncontrolled {show['passive']} m/s, target {show['target']} m/s "
          f"({v['target_bound']})")
    _print_boundary_stage(result.boundary)
    for row in (result.robust or {}).get("perturbations", []):
        shown = {k: "-" if row[k] is None else f"{row[k]:.2f}"
                 for k in ("v_crit_design", "v_crit_current")}
        print(f"  robust, {row['label']:<12} critical speed {shown['v_crit_design']} m/s "
              f"(before the design: {shown['v_crit_current']} m/s)")
    if failed:
        print(f"verification FAILED: {failed}")
    elif result.verification:
        ver = result.verification
        print(f"verification against the {ver['against']}: linear speed "
              f"{'not worse' if ver['linear_not_worse'] else 'WORSE'}, boundary "
              f"{'not worse' if ver['boundary_not_worse'] else 'worse somewhere'}, J9 ratio "
              f"{'-' if ver['J9_ratio'] is None else format(ver['J9_ratio'], '.3g')}")
        for row in ver.get("limits", []):
            print(f"  scenario {row['name']:<30} {row['value']:12.5g}  limit "
                  f"{'-' if row['limit'] is None else format(row['limit'], '.5g')}"
                  + ("  EXCEEDED" if row["exceeded"] else ""))
    return 1 if failed else 0


def _print_boundary_stage(table: dict | None) -> None:
    """The boundary stage's Table 1 beside its start's, and the J9 ratio."""
    if not table:
        return
    print(f"boundary stage ({table['evaluations']} evaluations, {table['seconds']:.0f} s), "
          f"against the {table['start']}:")
    print(f"{'alpha0 [rad]':>12} {'v_crit, design':>15} {'v_crit, start':>14} {'ratio':>7}")
    for a, v, r in zip(table["alpha0"], table["v_crit"], table["reference_v_crit"],
                       strict=True):
        shown = ["-" if x is None else f"{x:.2f}" for x in (v, r)]
        ratio = "-" if v is None or not r else f"{v / r:.4f}"
        print(f"{a:12.4f} {shown[0]:>15} {shown[1]:>14} {ratio:>7}")
    print(f"J9 {table['J9']:.4g} J/m, {table['energy_ratio']:.3f} x the start's (budget "
          f"{table['energy_budget']:g})")


def _design_parser(sub) -> None:
    des = sub.add_parser("design", help="design a controller for any damper (lmi, tune, or "
                                        "the nonlinear stage on the boundary)")
    if not _built(des):  # another command runs: no import of the design's requirements
        return
    from ersa.design.requirements import (
        METHODS,
        OBJECTIVES,
        REQUIREMENT_DEFAULTS,
        STARTS,
        STRUCTURES,
        DesignSettings,
    )

    # the defaults as declared: instantiating would run the checks, whose import of
    # ersa.robustness every command would pay at start-up
    d = argparse.Namespace(**{f.name: f.default_factory() if f.default is dataclasses.MISSING
                              else f.default for f in dataclasses.fields(DesignSettings)})
    _damper_options(des, controller=False)
    des.add_argument("--method", choices=METHODS, default=None,
                     help="lmi (certified), tune, or boundary (the nonlinear stage); default: "
                          "tune for --objective max-speed or min-energy, else auto: lmi, and "
                          "for a damper whose boundary depends on the amplitude (ERA) lmi, "
                          "then boundary")
    des.add_argument("--start", choices=STARTS, default=d.start,
                     help="boundary: start from the current controller, the linear design, "
                          "or the better of both (auto)")
    des.add_argument("--budget", type=float, default=d.energy_budget,
                     help=f"boundary: J9 at most this x the start's ({d.energy_budget:g})")
    des.add_argument("--evaluations", type=int, default=d.evaluations,
                     help="boundary: most evaluations of the search (90)")
    des.add_argument("--alpha0", type=float, nargs="+", default=list(d.alpha0),
                     help="amplitudes [rad] of the boundary of the stage and the verification "
                          "(Table 1's)")
    des.add_argument("--structure", choices=STRUCTURES, default=d.structure,
                     help="one gain, or the damper's own (ERA: a gain per vertex of rho); "
                          "auto (default): the damper's own if it schedules, else one gain")
    des.add_argument("--measurements", nargs="+", metavar="NAME",
                     help="measured coordinates and rates (default: all that feed back)")
    des.add_argument("--target-speed", type=float, default=d.target_speed,
                     help=f"highest design speed [m/s] (default: the lower of "
                          f"{d.target_factor:g} x the uncontrolled critical speed and 0.95 x "
                          "its static divergence speed, unless the damper can raise it)")
    des.add_argument("--design-speeds", type=float, nargs="+", metavar="V",
                     help="design wind speeds [m/s] (default "
                          f"{', '.join(f'{f:g}' for f in d.speed_fractions)} x the target)")
    des.add_argument("--objective", choices=OBJECTIVES, default=d.objective,
                     help="what to optimise under the requirements (default min-input; "
                          "max-speed and min-energy with --method tune)")
    defaults = ", ".join(f"{k} {v[0]:g}" for k, v in REQUIREMENT_DEFAULTS.items())
    des.add_argument("--min-damping", type=float, default=None,
                     help=f"least damping ratio of every pole (by objective: {defaults})")
    des.add_argument("--decay-rate", type=float, default=None,
                     help="least decay rate of every pole [1/s] (by objective: "
                          + ", ".join(f"{k} {v[1]:g}" for k, v in REQUIREMENT_DEFAULTS.items())
                          + ")")
    des.add_argument("--max-stroke", type=float, default=d.max_stroke,
                     help="with --method tune: bound of the expected peak of each damper "
                          "coordinate in the scenario (m or rad)")
    des.add_argument("--max-drift", type=float, default=d.max_drift,
                     help="with --method tune: bound of the expected drift of each free "
                          "damper coordinate (the RMD rotor angle) over --duration [rad]")
    des.add_argument("--starts", type=int, default=d.starts,
                     help=f"with --method tune: seeded random starts ({d.starts})")
    des.add_argument("--seed", type=int, default=d.seed,
                     help=f"with --method tune: seed of the random starts ({d.seed})")
    des.add_argument("--max-input", type=float, default=d.max_input,
                     help="bound of |u| in the input's SI unit (default: the damper's)")
    des.add_argument("--alpha0-box", type=float, default=dict(d.initial_state)["alpha"],
                     help="initial rotation on which the input bound holds [rad] "
                          f"({dict(d.initial_state)['alpha']:g})")
    des.add_argument("--h2-max", type=float, default=d.h2_max,
                     help="bound of the H2 norm from the wind fluctuation to alpha")
    des.add_argument("--tu", type=float, default=d.tu,
                     help=f"turbulence of the verification scenario ({d.tu:g})")
    des.add_argument("--duration", type=float, default=d.duration,
                     help=f"length of the verification runs [s] ({d.duration:g})")
    des.add_argument("--no-verify", action="store_true", help="skip the verification")
    des.add_argument("--robust", action="store_true",
                     help="also design against perturbed derivatives (worst case, corner, "
                          "lowest samples)")
    scatter = des.add_mutually_exclusive_group()
    scatter.add_argument("--scatter", type=float, default=None,
                         help=f"with --robust: relative scatter of the derivatives "
                              f"({d.robust_scatter:g})")
    scatter.add_argument("--scatter-from-data", action="store_true",
                         help="with --robust: the scatter of the derivative file's rows")
    des.add_argument("--robust-samples", type=int, default=d.robust_samples,
                     help=f"with --robust: Monte Carlo samples ({d.robust_samples})")
    des.add_argument("--robust-models", type=int, default=d.robust_models,
                     help=f"with --robust: lowest samples added as models ({d.robust_models})")
    des.add_argument("--out", metavar="controller.toml", help="write a [controller] table")
    des.add_argument("--json", action="store_true", help="print one JSON object")
# ------------------------------------------------------------------ end of ersa design


@command("boundary")
def _boundary(args: argparse.Namespace) -> int:
    from ersa.boundary import BoundarySettings, flutter_boundary
    from ersa.paper import TABLE1

    config, damper = _load(args, "the boundary")
    if getattr(damper, "actuator", None) is not None:
        message(f"{damper.name} through its actuator (docs/actuators.md): "
                + ", ".join(f"{k} = {v}" for k, v in damper.actuator.summary().items()
                            if v not in (None, {}) and k != "seed"))
    settings = BoundarySettings(v_range=tuple(args.v_range), tol=args.tol,
                                duration=args.duration, dt=args.dt)
    reference = _energy_reference(args, damper)
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(args.alpha0), desc="amplitudes", unit="alpha0", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.n = done
            bar.refresh()
    try:
        result = flutter_boundary(config, damper, args.alpha0, settings, workers=args.workers,
                                  checkpoint=args.checkpoint, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    if args.plot:
        from ersa.plots import plot_boundary

        paper = TABLE1 if (config.paper_example and damper.name == "era"
                           and args.controller is None) else None
        plot_boundary({damper.name: (result.alpha0, result.v_crit)}, args.plot, paper)
        message(f"wrote {args.plot}")
    energy = _boundary_energy(args, config, damper, reference, result)
    if args.json:
        emit_json({**result.summary(), **({} if energy is None else
                                          {"energy": energy.summary()})})
        return 0
    print(f"{'alpha0 [rad]':>12} {'v_crit [m/s]':>13}")
    for a, v in zip(result.alpha0, result.v_crit, strict=True):
        print(f"{a:12.4f} {'–' if v is None else f'{v:13.2f}':>13}")
    for a, note in zip(result.alpha0, result.notes, strict=False):  # () when none
        if note:
            print(f"alpha0 = {a:g} rad: {note}")
    if energy is not None:
        _print_boundary_energy(energy, args.energy_against)
    return 0


def _energy_reference(args: argparse.Namespace, damper):
    """--energy-against's damper (FILE's controller), loaded before any boundary is run so
    that a bad file is refused before the work."""
    if not args.energy_against:
        return None
    import ersa
    from ersa.models.system import replace_controller

    return replace_controller(damper, ersa.load_controller(args.energy_against),
                              args.energy_against)


def _boundary_energy(args: argparse.Namespace, config, damper, reference, result):
    """--energy-against: J9 at the stable edge of each boundary (ersa.boundary)."""
    if reference is None:
        return None
    from ersa.boundary import energy_at_boundary

    message(f"J9 at the stable edges against {args.energy_against}")
    return energy_at_boundary(config, damper, reference, result, workers=args.workers)


def _print_boundary_energy(energy, label: str) -> None:
    print(f"J9 = ∫|W_c| dt over {energy.duration:g} s at the stable edge v_crit - tol/2, "
          f"against {label}:")
    print(f"{'alpha0 [rad]':>12} {'v [m/s]':>8} {'J9 [J/m]':>10} {'ref v':>8} "
          f"{'ref J9':>10} {'ratio':>7}")
    for row in zip(energy.alpha0, energy.v_edge, energy.J9, energy.reference_v_edge,
                   energy.reference_J9, energy.ratio, strict=True):
        a, cells = row[0], [("–" if x is None else f"{x:.4g}") for x in row[1:]]
        print(f"{a:12.4f} {cells[0]:>8} {cells[1]:>10} {cells[2]:>8} {cells[3]:>10} "
              f"{cells[4]:>7}")
    for a, loop in zip(energy.alpha0, energy.controller, strict=True):
        if loop is not None:
            print(f"alpha0 = {a:g} rad: {nmpc_line(loop)}")


# ------------------------------------------------------------------ bound (optimal control)
@command("bound")
def _bound(args: argparse.Namespace) -> int:
    from ersa.bound import BoundSettings, energy_front, optimal_bound, table1_columns

    config, damper = _load(args, "the optimal-control bound")
    weights = args.energy_weight if isinstance(args.energy_weight, list) else \
        [args.energy_weight]
    settings = BoundSettings(horizon=args.horizon, interval=args.interval,
                             substeps=args.substeps, method=args.method,
                             energy_weight=weights[0], tol=args.tol,
                             max_input=None if args.max_input is None else tuple(args.max_input),
                             max_rate=None if args.max_rate is None else tuple(args.max_rate))
    say = None if args.quiet else message
    if len(weights) > 1 or args.plot:  # the speed-energy front at the first amplitude
        front = energy_front(config, damper, args.alpha0[0], weights, settings, progress=say)
        if args.plot:
            from ersa.plots import plot_energy_front

            plot_energy_front(front, args.plot)
            message(f"wrote {args.plot}")
        if args.json:
            emit_json(front)
            return 0
        print(f"{'W':>10} {'bound [m/s]':>12} {'J9 [J/m]':>11}   alpha0 = {front['alpha0']:g} rad,"
              f" controller {front['v_controller']} m/s")
        for w, v, j in zip(front["energy_weight"], front["v_bound"], front["J9"], strict=True):
            print(f"{w:10.3g} {'-' if v is None else f'{v:.2f}':>12} "
                  f"{'-' if j is None else f'{j:.4g}':>11}")
        return 0
    if args.table:
        import ersa
        from ersa.io import atomic_write_text

        compare = {}
        for item in args.compare or []:
            label, _, path = item.rpartition("=")
            compare[label or Path(path).stem] = ersa.load_controller(path)
        table = table1_columns(config, damper, compare, args.alpha0, settings, progress=say)
        labels = list(table["columns"])
        lines = ["| alpha0 [rad] | " + " | ".join(f"{x} [m/s]" for x in labels) + " |",
                 "|---" * (len(labels) + 1) + "|"]
        for i, a in enumerate(table["alpha0"]):
            cells = [table["columns"][x][i] for x in labels]
            lines.append(f"| {a:.4f} | " + " | ".join(
                "-" if v is None else f"{v:.2f}" for v in cells) + " |")
        atomic_write_text(args.table, "\n".join(lines) + "\n")
        message(f"wrote {args.table}")
        if args.json:
            emit_json(table)
        else:
            print("\n".join(lines))
        return 0
    result = optimal_bound(config, damper, args.alpha0, settings, progress=say)
    if args.json:
        emit_json(result.summary())
        return 0
    print(f"{'alpha0 [rad]':>12} {'bound [m/s]':>12} {'J9 [J/m]':>11} {'controller [m/s]':>17}"
          f" {'max |u|':>10} {'replay off [E0]':>16}")
    for a, v, j, c, u, (lo, hi), off, ok in zip(
            result.alpha0, result.v_bound, result.J9, result.v_controller, result.max_input,
            result.bracket, result.replay_mismatch_e0, result.replay_agrees, strict=True):
        # unbracketed: the side the bound lies on ("> X": decays up to X, the last tried)
        shown = f"{v:.2f}" if v is not None else f"> {lo:.2f}" if lo is not None else \
            f"< {hi:.2f}" if hi is not None else "-"
        # the replay's final energy off the optimiser's, in E_deck(0); "!" beyond 1 %
        replay = "-" if off is None else f"{off:.2g}{'' if ok else ' !'}"
        print(f"{a:12.4f} {shown:>12} "
              f"{'-' if j is None else f'{j:.4g}':>11} {'-' if c is None else f'{c:.2f}':>17}"
              f" {max(u):10.4g} {replay:>16}")
    for a, v, why in zip(result.alpha0, result.v_bound, result.reason, strict=True):
        if v is None:
            message(f"alpha0 {a:g} rad: {why}")
    return 0


def _bound_parser(sub: Any) -> None:
    bou = sub.add_parser("bound", help="optimal-control bound of the boundary: the best any "
                                       "controller with these limits can do")
    _damper_options(bou)
    _alpha0_option(bou)
    bou.add_argument("--max-input", type=float, nargs="+", metavar="U",
                     help="|u| bound per input (one or one per input) [input unit]; default "
                          "the actuator's, else the controller's own peak at each amplitude, "
                          "else the damper's stated limit")
    bou.add_argument("--max-rate", type=float, nargs="+", metavar="R",
                     help="|du/dt| bound [input unit/s] (default the actuator's, else none)")
    bou.add_argument("--horizon", type=float, default=_lazy(_BOUND, "horizon"),
                     help="optimisation horizon [s] (%(default)s)")
    bou.add_argument("--interval", type=float, default=_lazy(_BOUND, "interval"),
                     help="control interval [s] (%(default)s)")
    bou.add_argument("--substeps", type=int, default=_lazy(_BOUND, "substeps"),
                     help="steps of the optimiser's integrator per interval (%(default)s)")
    bou.add_argument("--method", choices=("rk8", "rk4"), default=_lazy(_BOUND, "method"),
                     help="the optimiser's Runge-Kutta step (%(default)s: DOP853's eighth "
                          "order; rk4: a smaller NLP to compile, less accurate)")
    bou.add_argument("--energy-weight", type=float, nargs="+",
                     default=_lazy(_BOUND, "energy_weight"), metavar="W",
                     help="weight W of J9 beside the deck's final energy (%(default)s); "
                          "several: the speed-energy front at the first --alpha0")
    bou.add_argument("--plot", metavar="FRONT.png",
                     help="write the speed-energy front (the bound against J9 per weight)")
    bou.add_argument("--table", metavar="TABLE.md",
                     help="write Table 1 with the damper's controller, each --compare "
                          "controller and the bound as columns")
    bou.add_argument("--compare", nargs="+", metavar="LABEL=FILE.toml",
                     help="with --table: further controllers (e.g. tuned gains, nmpc)")
    bou.add_argument("--tol", type=float, default=_lazy(_BOUND, "tol"),
                     help="bisection tolerance [m/s] (%(default)s)")
    bou.add_argument("--quiet", action="store_true", help="no line per solved problem")


_BOUND = "ersa.bound:BoundSettings"


@command("design-device")
def _design_device(args: argparse.Namespace) -> int:
    from ersa.device import Motor, preliminary_design

    config, damper = _load(args, "the preliminary design")
    motor = Motor(args.motor_torque, args.motor_speed)
    given = {k: v for k, v in (("J9", args.j9), ("J10", args.j10), ("J11", args.j11),
                               ("J12", args.j12)) if v is not None}
    design = preliminary_design(config, damper, args.span, motor=motor, gear=args.gear,
                                turbulence_intensity=args.tu, duration=args.duration,
                                given=given, progress=message)
    if args.json:
        emit_json(design.summary())
        return 0
    print(design.report())
    return 0


@command("verify")
def _verify(args: argparse.Namespace) -> int:
    from ersa.io import atomic_write_text
    from ersa.verification import MarginRequirements, verify_design

    config, damper = _load(args, "verification")
    robust = None
    if args.robust:
        from ersa.robustness import RobustnessRequirements

        robust = RobustnessRequirements(
            v_required=args.v_required, settings=_robustness_settings(args),
            **({} if args.max_loss is None else {"max_loss": args.max_loss}))
    low, high = args.gain_margin or (None, None)
    requirements = MarginRequirements(args.min_delay_margin, low, high,
                                      args.min_boundary_speed, args.margin_v)
    result = verify_design(config, damper, alpha0=args.alpha0, turbulence_intensity=args.tu,
                           duration=args.duration, robust=robust, requirements=requirements,
                           progress=message)
    for line in result.warnings:
        message(f"ersa: warning: {line}")
    if args.out:
        atomic_write_text(args.out, result.markdown())
        message(f"wrote {args.out}")
    if args.json:
        emit_json(result.summary())
    else:
        print(result.markdown())
    return 1 if args.strict and not result.passed else 0


@command("robustness")
def _robustness(args: argparse.Namespace) -> int:
    from ersa.robustness import DERIVATIVES, robustness

    config, damper = _load(args)
    settings = _robustness_settings(args)
    name = "none" if damper is None else damper.name
    message(f"robustness of {name}: {settings.samples} samples ({settings.method}), "
            f"scatter {'from the data' if settings.from_data else settings.scatter}")
    result = robustness(config, damper, settings, workers=args.workers)
    _draw(args, "plot_robustness", result)
    if args.json:
        emit_json(result.summary())
        return 0
    for line in result.warnings:
        message(f"warning: {line}")
    q = result.quantiles()

    def speed(v: float | None) -> str:
        return "below the range" if v is None else f"{v:.2f} m/s"
    print(f"{name}: nominal v_crit = {result.v_crit_nominal:.2f} m/s")
    print(f"quantiles of v_crit: 5 % {speed(q['5'])}, 50 % {speed(q['50'])}, 95 % "
          f"{speed(q['95'])} ({result.samples.size - result.below_range} samples; "
          f"{result.below_range} unstable at the lowest speed, left out)")
    print(f"worst case over the box |xi| <= {settings.truncation:g}: "
          f"{speed(result.worst_case.v_crit)} (corner of the sensitivities: "
          f"{speed(result.corner.v_crit)})")
    speeds = [f * result.v_crit_nominal for f in (0.9, 0.95, 1.0)]
    print("P(v_crit < v): " + ", ".join(
        f"{v:.1f} m/s {100 * result.probability_below(v):.1f} %" for v in speeds))
    residual = result.details["rfa_residual"]
    if settings.method == "statespace":
        print(f"part of the perturbation the RFA does not follow (weighted): median "
              f"{100 * residual['median']:.0f} %, largest {100 * residual['max']:.0f} % "
              f"(--method pk uses the perturbed derivatives as they are)")
    print(f"{'derivative':>10} {'dv/d(rel. change) [m/s]':>24}")
    for key in DERIVATIVES:
        print(f"{key + '*':>10} {result.sensitivities[key]:24.3f}")
    return 0


def _robustness_settings(args: argparse.Namespace, **fixed: Any):
    """RobustnessSettings from the options given; the others keep the class's defaults."""
    from ersa.robustness import RobustnessSettings

    given = {key: getattr(args, key, None) for key in
             ("scatter", "samples", "seed", "method", "functions", "truncation")}
    given = {key: value for key, value in given.items() if value is not None}
    if getattr(args, "v_range", None):
        given["v_range"] = tuple(args.v_range)
    return RobustnessSettings(from_data=bool(getattr(args, "scatter_from_data", False)),
                              **given, **fixed)


@command("margins")
def _margins(args: argparse.Namespace) -> int:
    import dataclasses

    import ersa
    from ersa.margins import MarginSettings, compute_margins

    config, damper = _load(args, "the margins")
    settings = dataclasses.replace(MarginSettings(), v=args.v, pade_order=args.pade_order,
                                   gamma=args.gamma)
    result = compute_margins(ersa.build_model(config, damper), settings)
    _draw(args, "plot_margins", result)
    if args.json:
        emit_json(result.summary())
        return 0

    def show(value, unit=""):
        return "–" if value is None else f"{value:.4g}{unit}"
    print(f"{result.damper} at v = {result.v:.4g} m/s ({result.method})")
    print(f"  delay margin: {show(result.delay_margin, ' s')}")
    print(f"  gain margins: {show(result.gain_margin_low)} to {show(result.gain_margin_high)}")
    print(f"  linear critical speed: {show(result.v_crit, ' m/s')} with the actuator, "
          f"{show(result.v_crit_ideal, ' m/s')} ideal")
    return 0


@command("reproduce")
def _reproduce(args: argparse.Namespace) -> int:
    from ersa.reproduce import reproduce

    results = reproduce(args.out, quick=args.quick, progress=message,
                        command_start=args.command_start)
    if args.json:
        emit_json({"out": str(args.out), "seconds": results["seconds"],
                   "wall_seconds": results["wall_seconds"],
                   "report": str(Path(args.out) / "report.md")})
    else:
        print(f"report: {Path(args.out) / 'report.md'}")
    return 0


def load_benchmarks() -> Any:
    """The module ``benchmarks/bench.py`` of a source checkout: beside the package's source
    (an editable install), else in the current folder. The benchmarks are not part of the
    package, so a non-editable install has none (an :class:`ErsaError` says so)."""
    import importlib.util

    for root in (Path(__file__).resolve().parent.parent, Path.cwd()):
        path = root / "benchmarks" / "bench.py"
        if path.is_file():
            spec = importlib.util.spec_from_file_location("ersa_benchmarks", path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[spec.name] = module
            spec.loader.exec_module(module)
            return module
    raise ErsaError("bench runs the benchmarks of a source checkout (benchmarks/bench.py), "
                    "which an installed ersa does not include: run it in a clone of ersa, "
                    "after pip install -e .")


@command("bench")
def _bench(args: argparse.Namespace) -> int:
    bench = load_benchmarks()
    if args.design:  # (o): its own run (about 30-60 min; --quick: the issue's bridge)
        results = bench.run_design_benchmark(quick=args.quick,
                                             progress=None if args.json else message)
        report = bench.format_design_report
    else:
        results = bench.run_benchmarks(quick=args.quick,
                                       progress=None if args.json else message,
                                       all_studies=args.all)
        report = bench.format_report
    if args.json:
        emit_json(results)
    else:
        print(report(results))
    return 0


def default(owner: Any, name: str) -> Any:
    """The default of field ``name`` of a settings dataclass, or of parameter ``name`` of
    a function: the one place a CLI default comes from."""
    if dataclasses.is_dataclass(owner):
        for f in dataclasses.fields(owner):
            if f.name == name:
                if f.default is not dataclasses.MISSING:
                    return f.default
                return f.default_factory()  # type: ignore[misc]
        raise KeyError(name)
    value = inspect.signature(owner).parameters[name].default
    if value is inspect.Parameter.empty:
        raise KeyError(name)
    return value


# where the defaults live: settings dataclasses and the analyses' signatures
_SCENARIO = "ersa.scenarios:Scenario"
_SIMULATION = "ersa.sim.integrators:SimulationSettings"
_FIT = "ersa.rfa.fitting:fit_rfa"
_MINIMUM_STATE = "ersa.rfa.fitting:fit_minimum_state"
_FLUTTER = "ersa.flutter.statespace:critical_speed"
_COMPARE = "ersa.scenarios:compare_dampers"
_LMI = "ersa.lmi.synthesis:LMISettings"
_BOUNDARY = "ersa.boundary:BoundarySettings"
_MOTOR = "ersa.device:Motor"
_DEVICE = "ersa.device:preliminary_design"
_VERIFY = "ersa.verification:verify_design"
_SWEEP = "ersa.boundary:flutter_boundary"
_MARGINS = "ersa.margins:MarginSettings"


class _Lazy:
    """A default read from its library owner only when it is used: after parsing, for the
    chosen command alone (or for --help), so that start-up imports nothing more."""

    def __init__(self, owner: str, name: str) -> None:
        self.owner, self.name = owner, name

    def resolve(self) -> Any:
        import importlib

        module, _, attr = self.owner.partition(":")
        value = default(getattr(importlib.import_module(module), attr), self.name)
        return list(value) if isinstance(value, tuple) else value

    def __str__(self) -> str:  # as the user would type it, e.g. "1 100"
        value = self.resolve()
        items = value if isinstance(value, list) else [value]
        return " ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in items)


def _lazy(owner: str, name: str) -> _Lazy:
    return _Lazy(owner, name)


def parse_args(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse ``argv`` and read the defaults the command line left unset."""
    args = parser.parse_args(argv)
    for key, value in vars(args).items():
        if isinstance(value, _Lazy):
            setattr(args, key, value.resolve())
    return args


def _wind_options(parser: argparse.ArgumentParser, tu: bool = True,
                  record: bool = False) -> None:
    """Wind options; ``record`` for the ``wind`` command, whose record spans the whole
    default band of :func:`ersa.wind.shinozuka` (a scenario's stops at its f_max)."""
    parser.add_argument("--v", type=float, default=_lazy(_SCENARIO, "wind_speed"),
                        help="mean wind speed [m/s] (%(default)s)")
    if tu:
        parser.add_argument("--tu", type=float, default=_lazy(_SCENARIO, "turbulence_intensity"),
                            help="turbulence intensity sigma/v (%(default)s)")
    parser.add_argument("--duration", type=float, default=_lazy(_SCENARIO, "duration"),
                        help="length [s] (%(default)s)")
    parser.add_argument("--dt", type=float, default=_lazy(_SCENARIO, "dt"),
                        help="time step [s] (%(default)s)")
    parser.add_argument("--seed", type=int, default=_lazy(_SCENARIO, "seed"),
                        help="seed of the random phases (%(default)s)")
    parser.add_argument("--spectrum", choices=("davenport", "kaimal", "vonkarman"),
                        default=_lazy(_SCENARIO, "spectrum"))
    f_max = None if record else _lazy(_SCENARIO, "f_max")
    parser.add_argument("--f-max", type=float, default=f_max,
                        help="upper frequency of the wind record [Hz] "
                             f"({'min(Nyquist, 10)' if f_max is None else '%(default)s'})")


def _field_options(parser: argparse.ArgumentParser) -> None:
    """``ersa wind``'s multi-point options. The defaults are FieldSettings' (written out so
    that the parser imports no numerics; tests/test_wind_field.py checks they agree)."""
    parser.add_argument("--stations", type=float, nargs="+", metavar="X",
                        help="stations along the span [m]")
    parser.add_argument("--span", type=float, metavar="L",
                        help="equally spaced stations from 0 to L [m]")
    parser.add_argument("--n-stations", type=int, default=50, metavar="N",
                        help="number of stations with --span (50)")
    parser.add_argument("--components", nargs="+", choices=("u", "w"), default=["u"],
                        help="wind components (u)")
    parser.add_argument("--vertical-spectrum", choices=("vonkarman", "panofsky"),
                        default="vonkarman", help="spectrum of w (vonkarman)")
    parser.add_argument("--vertical-ratio", type=float, default=0.5,
                        help="sigma_w / sigma_u (0.5)")
    parser.add_argument("--decay-u", type=float, default=10.0,
                        help="coherence decay constant of u (10)")
    parser.add_argument("--decay-w", type=float, default=8.0,
                        help="coherence decay constant of w (8)")


OUTPUTS = ("out", "csv", "plot", "phase_plot", "checkpoint", "table")
"""Options naming a file the command writes (``reproduce --out`` is a folder)."""
INPUTS = {"config": "the description", "controller": "the controller file of --controller",
          "section": "the description of --section", "data": "the derivative file (DATA)",
          "compare": "a controller file of --compare",
          "energy_against": "the controller file of --energy-against"}
"""Options naming a file the command reads, with their role; the TOML ones may name more
files (:func:`ersa.config.referenced_files`)."""


def _check_outputs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse, before any work, an output that cannot be written, that is one of the files
    the command reads (the description, every file it names, a controller file, data) or
    that another output of the command writes: so no input and nothing computed is lost."""
    from ersa.io import check_outputs

    if args.command == "reproduce":
        from ersa.reproduce import OUTPUTS as written

        check_outputs({f"--out ({name})": Path(args.out) / name for name in written})
        return
    labels = {a.dest: a.option_strings[0] for a in _subparser(parser, args.command)._actions
              if a.option_strings}
    outputs = {labels[dest]: getattr(args, dest) for dest in OUTPUTS
               if getattr(args, dest, None) is not None}
    if not outputs:
        return
    inputs: dict[str, Any] = {}
    for dest, role in INPUTS.items():
        path = getattr(args, dest, None)
        if path is None or path == []:
            continue
        if isinstance(path, list):  # fit-rfa: one derivative file per group of columns
            # bound --compare gives LABEL=FILE.toml
            inputs |= {f"{role} {i + 1}": p.split("=", 1)[-1] if dest == "compare" else p
                       for i, p in enumerate(path)}
            continue
        inputs[role] = path
        if dest != "data":
            from ersa.config import referenced_files

            inputs |= referenced_files(path)
    check_outputs(outputs, inputs)


def _damper_options(parser: argparse.ArgumentParser, controller: bool = True,
                    bare: bool = False) -> None:
    """CONFIG, --damper and (optionally) --controller, shared by the commands."""
    parser.add_argument("config", help="description file (TOML)")
    parser.add_argument("--damper", help="damper of the file" + (
        ", or 'none' for the bare deck" if bare else ""))
    if controller:
        parser.add_argument("--controller", metavar="FILE.toml",
                            help="replace the damper's controller by FILE's [controller] table")


def _alpha0_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--alpha0", type=float, nargs="+",
                        default=_lazy(_SWEEP, "alpha0s"),
                        help="initial rotations of the boundary [rad] (Table 1's)")


class _Parser(argparse.ArgumentParser):
    """A usage error is one ``ersa: error:`` line too (argparse prints the usage first)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"ersa: error: {self.prog}: {' '.join(message.split())} "
                     f"(see {self.prog} --help)\n")


class _CommandParser(_Parser):
    """A command's parser, with the ``--json`` every command shares (a command that
    declares ``--json`` itself replaces it). The option is added to each parser, not taken
    from a parent parser: "resolve" would edit a parent's shared option in every command."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("conflict_handler", "resolve")
        super().__init__(*args, **kwargs)
        self.add_argument("--json", action="store_true",
                          help="print one JSON object on stdout (progress goes to stderr)")


def _robustness_options(parser: argparse.ArgumentParser) -> None:
    """--scatter | --scatter-from-data, --samples, --seed (defaults: RobustnessSettings)."""
    scatter = parser.add_mutually_exclusive_group()
    scatter.add_argument("--scatter", type=float, default=None,
                         help="relative standard deviation of H1*-H4*, A1*-A4* (0.1)")
    scatter.add_argument("--scatter-from-data", action="store_true",
                         help="standard deviation of the repeated rows of the derivative file")
    parser.add_argument("--samples", type=int, default=None, help="Monte Carlo samples (500)")
    parser.add_argument("--seed", type=int, default=None, help="random seed (1)")


class _Unbuilt(_Parser):
    """The parser of a command that does not run: its name and help (for ``ersa --help``)
    without its options, which are neither built nor their defaults' owners imported."""

    def add_argument(self, *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        return None

    def add_mutually_exclusive_group(self, **kwargs: Any) -> _Unbuilt:  # type: ignore[override]
        return self

    def add_argument_group(self, *args: Any, **kwargs: Any) -> _Unbuilt:  # type: ignore[override]
        return self


def _built(parser: argparse.ArgumentParser) -> bool:
    """Whether ``parser`` is that of the command that runs (or of every command)."""
    return not isinstance(parser, _Unbuilt)


class _Commands(argparse._SubParsersAction):
    """The subcommands: with ``only`` set, the other commands' parsers are :class:`_Unbuilt`
    (start-up: ``ersa flutter`` builds 1 of 20 parsers)."""

    only: str | None = None

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        if self.only is not None and name != self.only:
            parser_class, self._parser_class = self._parser_class, _Unbuilt
            try:
                return super().add_parser(name, **kwargs)
            finally:
                self._parser_class = parser_class
        return super().add_parser(name, **kwargs)


def chosen_command(argv: Sequence[str] | None) -> str | None:
    """The command that ``argv`` runs, if it names one of ours (else None: every parser is
    built, for ``ersa --help`` and for argparse's own error)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return argv[0] if argv and argv[0] in COMMANDS else None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser: every command's options, or with ``command`` that
    command's alone (the others keep their name and help)."""
    parser = _Parser(
        prog="ersa", description="Bridge-deck flutter analysis and active flutter control "
                                 "with mass dampers.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_CommandParser, action=_Commands)
    sub.only = command

    sim = sub.add_parser("simulate", help="free vibration in smooth flow (RK4 or CVODES)")
    _damper_options(sim, bare=True)
    sim.add_argument("--v", type=float, default=_lazy(_SCENARIO, "wind_speed"),
                     help="mean wind speed [m/s] (%(default)s)")
    sim.add_argument("--alpha0", type=float, default=0.01,
                     help="initial rotation [rad] (%(default)s)")
    sim.add_argument("--duration", type=float, default=60.0,
                     help="length of the run [s] (%(default)s)")
    sim.add_argument("--dt", type=float, default=_lazy(_SIMULATION, "dt"),
                     help="time step [s] (%(default)s)")
    sim.add_argument("--integrator", choices=("rk4", "cvodes"),
                     default=_lazy(_SIMULATION, "integrator"))
    sim.add_argument("--out", metavar="FILE.csv", help="write the time histories as CSV")
    sim.add_argument("--phase-plot", metavar="FILE.png",
                     help="phase portraits: alpha against alpha_dot, gamma against gamma_dot")
    sim.add_argument("--stations", type=float, nargs="+", metavar="X",
                     help="span model: also h, alpha and the damper's states at X [m]")

    fit = sub.add_parser("fit-rfa", help="fit a rational function approximation (Eq. 18)")
    fit.add_argument("data", nargs="*", help="flutter derivatives (CSV: complex, Scanlan or "
                                             "PoliMi), or one file per group of columns")
    fit.add_argument("--theodorsen", action="store_true", help="fit Theodorsen's flat plate")
    fit.add_argument("--lags", type=int, default=_lazy(_FIT, "lags"),
                     help="number of lag terms N (%(default)s)")
    fit.add_argument("--lag-values", type=float, nargs="+", metavar="R",
                     help="fixed lag values (Roger: a linear fit; else a first guess)")
    fit.add_argument("--method", choices=("minimum-state", "roger"),
                     default=_lazy(_FIT, "method"))
    fit.add_argument("--steady-state", type=float, nargs=4, metavar=("HH", "HA", "AH", "AA"),
                     help="prescribe A0 = Q(0), row by row")
    fit.add_argument("--no-mass-term", action="store_true", help="force A2 = 0")
    from ersa.rfa.constraints import FitConstraints

    fit_defaults = FitConstraints()  # the one source of the fit's defaults
    fit.add_argument("--section", metavar="CONFIG.toml",  # also the fit's flutter check
                     help="bound the aerodynamic mass by this description's section and air")
    fit.add_argument("--mass-margin", type=float, default=fit_defaults.mass_margin,
                     help="share of the section's mass the aerodynamic mass must leave "
                          f"({fit_defaults.mass_margin:g})")
    fit.add_argument("--weight-range", type=float, nargs=2, metavar=("K_LO", "K_HI"),
                     help="weight the reduced frequencies k = b omega / U in this range")
    fit.add_argument("--weight", type=float, default=fit_defaults.weight,
                     help=f"the weight of --weight-range ({fit_defaults.weight:g})")
    fit.add_argument("--lag-bounds", type=float, nargs=2, metavar=("R_LO", "R_HI"),
                     help="box of the lag values (default k_min/100 to 10 k_max)")
    fit.add_argument("--error-at", type=float, nargs="+", metavar="K",
                     help="also report the fit error at these reduced frequencies")
    fit.add_argument("--starts", type=int, default=_lazy(_MINIMUM_STATE, "starts"),
                     help="optimiser starts (%(default)s)")
    fit.add_argument("--out", metavar="rfa.toml", help="write the [aero] table")
    fit.add_argument("--plot", metavar="fig.png", help="draw Fig. 3")

    flu = sub.add_parser("flutter", help="linear critical wind speed (eigenvalues or p-k)")
    _damper_options(flu, bare=True)
    flu.add_argument("--method", choices=("statespace", "pk", "pk-full"),
                     default="statespace",
                     help="pk follows each mode by continuation and stops at the first "
                          "flutter; pk-full solves every mode at every speed in full")
    flu.add_argument("--whole-curve", action="store_true",
                     help="p-k: sweep the whole speed range (implied by --plot)")
    flu.add_argument("--v-range", type=float, nargs=2, metavar=("LO", "HI"),
                     default=_lazy(_FLUTTER, "v_range"),
                     help="searched wind speeds [m/s] (%(default)s)")
    flu.add_argument("--v-step", type=float, default=_lazy(_FLUTTER, "v_step"),
                     help="sweep step [m/s] (%(default)s)")
    flu.add_argument("--gamma", type=float, default=None,
                     help="arm angle of the linearisation [rad] (ERA: 0 -> K1, pi -> K2)")
    flu.add_argument("--plot", metavar="FILE.png", help="V-f, V-damping and root locus")
    flu.add_argument("--modes", nargs="+", metavar="NAME",
                     help="span model: only these modes (is one pair enough?)")

    pla = sub.add_parser("placement", help="span model: critical speed against the station "
                                           "of a damper")
    _damper_options(pla)
    pla.add_argument("--positions", type=float, nargs="+", required=True, metavar="X",
                     help="stations to try [m]")
    pla.add_argument("--length", type=float, default=None,
                     help="deck length the device occupies [m] (default: its table's)")
    pla.add_argument("--v-range", type=float, nargs=2, metavar=("LO", "HI"),
                     default=(1.0, 100.0), help="searched wind speeds [m/s] (1 100)")
    pla.add_argument("--v-step", type=float, default=0.5, help="sweep step [m/s] (0.5)")
    pla.add_argument("--plot", metavar="FILE.png", help="v_crit against the station")
    pla.add_argument("--json", action="store_true", help="print one JSON object")

    cal = sub.add_parser("calibrate", help="solve a section parameter from a critical speed")
    cal.add_argument("config", help="description file (TOML)")
    cal.add_argument("--critical-speed", type=float, required=True, help="known v_crit [m/s]")
    cal.add_argument("--parameter", default="frequency_torsional",
                     help="section parameter to solve for (frequency_torsional)")
    cal.add_argument("--damper", default="none", help="damper present in the calibration")

    win = sub.add_parser("wind", help="turbulent wind record by Shinozuka-Jan (Eq. 22)")
    _wind_options(win, record=True)
    win.add_argument("--out", required=True, metavar="wind.csv",
                     help="CSV with columns t,u (t,u@x,...,w@x,... at stations)")
    _field_options(win)

    sce = sub.add_parser("scenario", help="uncontrolled vs controlled in turbulent wind")
    _damper_options(sce)
    _wind_options(sce)
    sce.add_argument("--components", nargs="+", choices=("u", "w"), default=["u"],
                     help="gust components of the buffeting load (u: Eq. 21)")
    sce.add_argument("--admittance", choices=("sears", "liepmann"),
                     help="aerodynamic admittance filter (none: quasi-steady)")
    sce.add_argument("--plot", metavar="FILE.png", help="draw Fig. 4")

    com = sub.add_parser("compare", help="Table 2: every damper of the file")
    com.add_argument("config", help="description file (TOML)")
    _wind_options(com, tu=False)
    com.add_argument("--tu", type=float, nargs="+",
                     default=_lazy(_COMPARE, "turbulence_intensities"),
                     help="turbulence intensities (%(default)s)")
    com.add_argument("--out", metavar="table2.md", help="write the Markdown table")
    com.add_argument("--csv", metavar="table2.csv", help="write the table as CSV")
    com.add_argument("--method", choices=("time", "frequency", "both"), default="time",
                     help="time-domain scenarios, the frequency domain (J3, J5, J9 and "
                          "the RMS of the power, no simulation), or both side by side (time)")

    lmi = sub.add_parser("design-lmi", help="LMI synthesis of the ERA gains K1, K2")
    lmi.add_argument("config", help="description file (TOML)")
    lmi.add_argument("--damper", help="the ERA damper of the file")
    lmi.add_argument("--decay", type=float, default=_lazy(_LMI, "decay_rate"),
                     help="decay rate, normalised time t/tau (%(default)s)")
    lmi.add_argument("--umax", type=float, default=_lazy(_LMI, "u_max"),
                     help="bound of the normalised torque on the ball (%(default)s)")
    lmi.add_argument("--radius", type=float, default=_lazy(_LMI, "radius"),
                     help="radius of the ball of initial states z0 (%(default)s)")
    lmi.add_argument("--gain-weight", type=float, default=_lazy(_LMI, "gain_weight"),
                     help="penalty on gain size (%(default)s: feasibility)")
    lmi.add_argument("--design-speed", type=float, default=None,
                     help="design with the RFA aeroelastic model at this wind speed [m/s]")
    lmi.add_argument("--preset", choices=("paper",), help="verify a named gain set instead")
    lmi.add_argument("--tune", action="store_true",
                     help="search decay rate and torque bound, scored by the nonlinear "
                          "boundary (Table 1 amplitudes) at no more control energy")
    lmi.add_argument("--no-boundary", action="store_true",
                     help="skip the nonlinear boundary in the verification")
    lmi.add_argument("--out", metavar="gains.toml", help="write a [controller] table")

    _design_parser(sub)

    bnd = sub.add_parser("boundary", help="amplitude-dependent flutter boundary (Table 1)")
    _damper_options(bnd)
    _alpha0_option(bnd)
    bnd.add_argument("--duration", type=float, default=_lazy(_BOUNDARY, "duration"),
                     help="free vibration [s] (%(default)s)")
    bnd.add_argument("--dt", type=float, default=_lazy(_BOUNDARY, "dt"),
                     help="RK4 step [s] (%(default)s)")
    bnd.add_argument("--v-range", type=float, nargs=2,
                     default=_lazy(_BOUNDARY, "v_range"),
                     metavar=("LO", "HI"),
                     help="first bracket [m/s] (%(default)s)")
    bnd.add_argument("--tol", type=float, default=_lazy(_BOUNDARY, "tol"),
                     help="bisection tolerance [m/s] (%(default)s)")
    bnd.add_argument("--workers", type=int, default=None, help="processes (all cores)")
    bnd.add_argument("--checkpoint", metavar="FILE.json", help="resume from / save to FILE")
    bnd.add_argument("--plot", metavar="FILE.png", help="v_crit against alpha0")
    bnd.add_argument("--quiet", action="store_true", help="no progress bar")
    bnd.add_argument("--energy-against", metavar="FILE.toml",
                     help="J9 at the stable edge of the boundary beside FILE's controller's "
                          "at its own (each v_crit - tol/2); NMPC's solve times")

    _bound_parser(sub)

    dev = sub.add_parser("design-device", help="preliminary design: generalised system, "
                                               "power and motors (Section 5)")
    _damper_options(dev, controller=False)
    dev.add_argument("--span", type=float, default=None,
                     help="span L of the half-sine mode [m] (a section model only)")
    dev.add_argument("--motor-torque", type=float, default=_lazy(_MOTOR, "torque"),
                     help="peak torque of one motor [N m] (ABB M3BP 400 LKC: %(default)s)")
    dev.add_argument("--motor-speed", type=float, default=_lazy(_MOTOR, "speed_rpm"),
                     help="top speed of one motor [rpm] (%(default)s)")
    dev.add_argument("--gear", type=float, default=None,
                     help="gear ratio (by default the largest the motor speed allows)")
    dev.add_argument("--tu", type=float,
                     default=_lazy(_DEVICE, "turbulence_intensity"),
                     help="scenario turbulence (%(default)s)")
    dev.add_argument("--duration", type=float, default=_lazy(_DEVICE, "duration"),
                     help="scenario length [s] (%(default)s)")
    for key, unit in (("j9", "J/m; J on a span model"), ("j10", "W/m; W on a span model"),
                      ("j11", "N m/m"), ("j12", "rad/s")):
        dev.add_argument(f"--{key}", type=float, default=None,
                         help=f"use this {key.upper()} [{unit}] instead of a scenario's")

    ver = sub.add_parser("verify", help="closed-loop verification of a damper and controller")
    _damper_options(ver)
    _alpha0_option(ver)
    ver.add_argument("--tu", type=float, default=_lazy(_VERIFY, "turbulence_intensity"),
                     help="scenario turbulence (%(default)s)")
    ver.add_argument("--duration", type=float, default=_lazy(_VERIFY, "duration"),
                     help="runs' length [s] (%(default)s)")
    ver.add_argument("--out", metavar="FILE.md", help="write the verification as Markdown")
    ver.add_argument("--min-delay-margin", type=float, metavar="S",
                     help="require a delay margin of at least S seconds")
    ver.add_argument("--gain-margin", type=float, nargs=2, metavar=("LOW", "HIGH"),
                     help="require stability for factors LOW to HIGH on the controller")
    ver.add_argument("--min-boundary-speed", type=float, metavar="V",
                     help="require the boundary (through the actuator) at or above V m/s")
    ver.add_argument("--margin-v", type=float, metavar="V",
                     help="speed of the margins [m/s] (90 %% of the critical speed)")
    ver.add_argument("--strict", action="store_true", help="exit 1 if a check fails")
    ver.add_argument("--robust", action="store_true",
                     help="also check the critical speed under uncertain derivatives")
    _robustness_options(ver)
    ver.add_argument("--v-required", type=float, default=None,
                     help="with --robust: the 5 %% quantile of v_crit must reach it [m/s]")
    ver.add_argument("--max-loss", type=float, default=None,
                     help="with --robust: largest loss of the 5 %% quantile below nominal (0.1)")

    rob = sub.add_parser("robustness", help="critical speed under uncertain flutter "
                                            "derivatives: Monte Carlo and worst case")
    _damper_options(rob, bare=True)
    _robustness_options(rob)
    rob.add_argument("--workers", type=int, default=None, help="processes (1)")
    rob.add_argument("--method", choices=("statespace", "pk"), default=None,
                     help="critical speed of each sample (statespace)")
    rob.add_argument("--functions", type=int, default=None,
                     help="smooth random functions per derivative, odd (3)")
    rob.add_argument("--truncation", type=float, default=None,
                     help="coefficients truncated at +-this; the worst case's box (3)")
    rob.add_argument("--v-range", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                     help="searched wind speeds [m/s] (1 150)")
    rob.add_argument("--plot", metavar="FILE.png", help="P(v_crit < v) and sensitivities")
    rob.add_argument("--json", action="store_true", help="print one JSON object")

    mar = sub.add_parser("margins", help="delay and gain margins through the actuator")
    _damper_options(mar)
    mar.add_argument("--v", type=float, default=_lazy(_MARGINS, "v"),
                     help="wind speed [m/s] (90 %% of the critical speed)")
    mar.add_argument("--pade-order", type=int, default=_lazy(_MARGINS, "pade_order"),
                     help="Padé order of the delay (%(default)s)")
    mar.add_argument("--gamma", type=float, default=_lazy(_MARGINS, "gamma"),
                     help="arm angle of the linearisation [rad]")
    mar.add_argument("--plot", metavar="FILE.png", help="critical speed against delay")
    mar.add_argument("--json", action="store_true", help="print one JSON object")

    _buffeting_parser(sub)

    rep = sub.add_parser("reproduce", help="the paper's example end to end, with a report")
    rep.add_argument("--out", default="ersa-out", help="output folder (ersa-out)")
    rep.add_argument("--quick", action="store_true", help="a smoke version in seconds")

    ben = sub.add_parser("bench", help="time ersa against plain numpy and scipy baselines")
    ben.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    ben.add_argument("--all", action="store_true",
                     help="also the long studies (the ERA nonlinear stage, about 3 min)")
    ben.add_argument("--design", action="store_true",
                     help="only (o): ersa design on 5 decks x 4 dampers against a Nelder-Mead "
                          "baseline (30-60 min; --quick: the issue's bridge)")
    for command_parser in sub.choices.values():  # no option takes nan or infinity
        for action in command_parser._actions:
            if action.type is float:
                action.type = _finite_float
    return parser


def _on_signal(signum: int, frame: Any) -> None:
    """SIGINT and SIGTERM: recorded (a C++ solver may swallow the exception) and raised."""
    raise record_interrupt(signum)


def _finite_float(text: str) -> float:
    """A number option's value: finite (nan and inf are refused as the option's error)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid float value: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


_SIGNAL_EXIT = {signal.SIGINT: (130, "interrupted (SIGINT)"),
                signal.SIGTERM: (143, "terminated (SIGTERM)")}


def _interrupted(signum: int) -> int:
    """The one line and the exit code of a command stopped by ``signum``."""
    code, what = _SIGNAL_EXIT[signum]
    if _LINE_OPEN[0]:  # the signal cut a progress line short: end it first
        _LINE_OPEN[0] = False
        sys.stderr.write("\n")
    print(f"ersa: {what}; finished work is kept", file=sys.stderr)
    return code


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


_PARAMETERS = {"wind_speed": "v", "mean_speed": "v", "turbulence_intensity": "tu",
               "target_speed": "critical_speed", "x0": "alpha0", "alpha0s": "alpha0",
               "decay_rate": "decay", "u_max": "umax", "turbulence_intensities": "tu",
               "initial_state": "alpha0_box", "max_gain_margin_low": "gain_margin",
               "min_gain_margin_high": "gain_margin", "robust_scatter": "scatter"}
"""Library parameters whose option has another name (the rest share theirs)."""


def _option_of(parser: argparse.ArgumentParser, command: str, parameter: Any) -> str:
    """The command's options that set library ``parameter`` (a name or a tuple of names)."""
    names = parameter if isinstance(parameter, tuple | list) else (parameter,)
    actions = _subparser(parser, command)._actions
    found = []
    for name in names:
        for dest in dict.fromkeys((_PARAMETERS.get(name, name), name)):  # renamed, else same
            matches = [a for a in actions if a.dest == dest]
            found += [a.option_strings[0] if a.option_strings else (a.metavar or dest).upper()
                      for a in matches]
            if matches:
                break
    return " / ".join(dict.fromkeys(found))


def _one_line_warning(message: Any, category: type, filename: str, lineno: int,
                      file: Any = None, line: str | None = None) -> None:
    """Warnings of the libraries below (cvxpy, scipy) as one line, without source paths."""
    text = " ".join(str(message).split())
    print(f"ersa: warning: {text}", file=sys.stderr, flush=True)


def _quiet_stdout() -> None:
    """After a broken pipe, point stdout at /dev/null so the exit flush cannot fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # a stdout without a file descriptor
        pass


def _process_seconds() -> float:
    """Wall time since this process started [s], from Linux's /proc (10 ms ticks); 0 where
    that is unknown."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, uptime - int(fields[19]) / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError, AttributeError):
        return 0.0


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; returns the exit code (2 for bad input, 1 for internal errors,
    130/143 when interrupted by SIGINT/SIGTERM)."""
    parser = build_parser(chosen_command(argv))
    try:
        args = parse_args(parser, argv)
    except SystemExit as exc:  # argparse's usage errors (2) and --help (0)
        return exc.code if isinstance(exc.code, int) else 2
    # a command in a process of its own (argv from the command line) starts with its process
    args.command_start = time.perf_counter() - (_process_seconds() if argv is None else 0.0)
    previous = {}
    clear_interrupt()
    from ersa.flutter.aeromodel import start_run

    start_run()  # the fit's warnings repeat on every run, in one process too
    if threading_main():
        previous = {n: signal.signal(n, _on_signal) for n in _SIGNAL_EXIT}
    debug = os.environ.get("ERSA_DEBUG", "") not in ("", "0")
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            _check_outputs(parser, args)
            code, json_text = _run(args)
            raise_if_interrupted()  # a solver swallowed the signal: its result is not used
            _write_stdout(json_text)
            return code
    except BrokenPipeError:  # e.g. piped into head: not an error of the user's
        _quiet_stdout()
        return 0
    except KeyboardInterrupt:
        return _interrupted(signal.SIGINT)
    except Terminated:
        return _interrupted(signal.SIGTERM)
    except ErsaError as exc:
        if pending_interrupt() is not None:  # e.g. a solver stopped by the signal
            return _interrupted(pending_interrupt())
        if debug:
            import traceback

            traceback.print_exc()
        option = _option_of(parser, args.command, exc.parameter) if exc.parameter else ""
        text = " ".join(str(exc).split())
        print(f"ersa: error: {option + ': ' if option else ''}{text}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:  # e.g. a disk that filled up while writing
        if pending_interrupt() is not None:
            return _interrupted(pending_interrupt())
        where = exc.filename or ("standard output" if exc.errno in _WRITE_ERRNOS else "")
        if exc.errno in _WRITE_ERRNOS:
            _quiet_stdout()  # what stdout could not take must not fail again at exit
        print(f"ersa: error: {where + ': ' if where else ''}{exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except Exception as exc:  # last resort: one line, exit 1, traceback on request
        if pending_interrupt() is not None:  # the handler's exception, wrapped by C code
            return _interrupted(pending_interrupt())
        if debug:
            import traceback

            traceback.print_exc()
        text = " ".join(str(exc).split())[:300] or "no message"
        hint = "" if debug else " (ERSA_DEBUG=1 shows the traceback)"
        print(f"ersa: error: internal error, {type(exc).__name__}: {text}{hint}",
              file=sys.stderr)
        return 1
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        clear_interrupt()  # a library call after this command must not see its signal


_WRITE_ERRNOS = (errno.EFBIG, errno.ENOSPC, errno.EDQUOT, errno.EIO)
"""A write that failed for want of room: every file ersa writes is named by its writer
(:func:`ersa.io.atomic_write_bytes`), so one without a name is standard output."""


def _run(args: argparse.Namespace) -> tuple[int, str]:
    """The command's exit code and what it prints, written by :func:`_write_stdout` when
    it ends. With ``--json`` the command runs with standard output sent to standard error,
    so that only its JSON reaches stdout, whatever a plugin or a library prints."""
    from ersa.io import stdout_to_stderr

    pending: list[str] = []
    _JSON_OUT.append(pending)
    try:
        if getattr(args, "json", False):
            with stdout_to_stderr():
                code = COMMANDS[args.command](args)
        else:
            printed = io.StringIO()
            with contextlib.redirect_stdout(printed):
                code = COMMANDS[args.command](args)
            pending.append(printed.getvalue())
    finally:
        _JSON_OUT.remove(pending)
    return code, "".join(pending)


def _write_stdout(text: str) -> None:
    """``text`` on stdout, by whole writes of its file descriptor (a buffered flush can
    drop the rest of a partial write silently); a full disk or a file-size limit is one
    line naming standard output."""
    try:
        sys.stdout.flush()
        try:
            fd = sys.stdout.fileno()
        except (AttributeError, OSError, ValueError):  # a captured stream
            sys.stdout.write(text)
            sys.stdout.flush()
            return
        data = memoryview(text.encode("utf-8"))
        while data:
            data = data[os.write(fd, data):]
    except BrokenPipeError:
        raise
    except OSError as exc:
        _quiet_stdout()
        raise ErsaError(f"standard output: cannot write ({exc.strerror or exc})") from None


def threading_main() -> bool:
    """Signal handlers can only be set in the main thread of the main interpreter."""
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
