"""Figures in the style of the paper, drawn with matplotlib.

Each function draws into the axes it is given (``ax``, e.g. from ``plt.subplots``) or
into a new :class:`matplotlib.figure.Figure` of its own, returns the figure and, given
``path``, writes a PNG atomically. No backend is chosen here: a figure of ersa's own
renders with Agg when saved, without a display, and a user's axes keep the user's backend.

Panels and labels come from the signals a simulation carries (its states, the damper's
outputs and their units, :attr:`ersa.models.BridgeModel.units`), so a user's damper plots
like the built-in ones.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ersa.io import atomic_write_bytes
from ersa.rfa.approximation import RationalFunctionApproximation
from ersa.rfa.derivatives import FlutterDerivatives

_LABELS = {(0, 0): "hh", (0, 1): r"h\alpha", (1, 0): r"\alpha h", (1, 1): r"\alpha\alpha"}
DECK = ("h", "alpha")


def save_figure(figure, path: str | Path | None) -> None:
    """Write ``figure`` as PNG to ``path`` (atomically), if a path is given."""
    if path is None:
        return
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    atomic_write_bytes(path, buffer.getvalue())


def _axes(ax: Any, shape: tuple[int, int], figsize: tuple[float, float], **kwargs):
    """(figure, axes array of ``shape``): the caller's axes, or a new figure's."""
    if ax is None:
        from matplotlib.figure import Figure  # no pyplot, so no backend is selected

        figure = Figure(figsize=figsize)
        axes = figure.subplots(*shape, squeeze=False, **kwargs)
        return figure, axes, True
    axes = np.asarray(ax, dtype=object).reshape(-1)
    if axes.size != shape[0] * shape[1]:
        raise ValueError(f"this plot needs {shape[0] * shape[1]} axes, got {axes.size}")
    return axes[0].get_figure(), axes.reshape(shape), False


def _finish(figure, own: bool, path: str | Path | None, title: str = ""):
    if own:
        if title:
            figure.suptitle(title)
        figure.tight_layout()
    save_figure(figure, path)
    return figure


def _label(name: str, units: Mapping[str, str]) -> str:
    return f"{name} [{units[name]}]" if name in units else name


def _axis_label(what: str, names: Sequence[str], units: Mapping[str, str]) -> str:
    """``what [unit]`` when the signals share a unit, else ``what`` alone."""
    known = {units.get(n) for n in names}
    return f"{what} [{known.pop()}]" if len(known) == 1 and None not in known else what


def damper_coordinates(result) -> list[str]:
    """The damper's own generalised coordinates of a simulation (states with a rate)."""
    names = result.state_names
    return [n for n in names if f"{n}_dot" in names and n not in DECK]


def damper_signals(result) -> list[str]:
    """The damper's outputs of a simulation: control inputs and signals, without the
    power terms, the accelerations of the coordinates and the wind."""
    coordinates = [n for n in result.state_names if f"{n}_dot" in result.state_names]
    derived = {f"{c}_ddot" for c in coordinates} | {"wind"}
    return [n for n in result.output_names
            if n not in derived and n != "power" and not n.startswith("power_")]


def plot_derivatives(data: FlutterDerivatives | None = None,
                     rfa: RationalFunctionApproximation | None = None,
                     reference: FlutterDerivatives | None = None,
                     path: str | Path | None = None, title: str = "", *, ax: Any = None):
    """Fig. 3: each c_mn (real and imaginary part) against v_red = π/k.

    Parameters
    ----------
    data : FlutterDerivatives, optional
        Measured derivatives, drawn as markers.
    rfa : RationalFunctionApproximation, optional
        An RFA, drawn as a line.
    reference : FlutterDerivatives, optional
        Reference derivatives (e.g. Theodorsen's plate), dashed.
    path : path, optional
        PNG file to write.
    title : str
        Title of a new figure.
    ax : array of 8 matplotlib Axes, optional
        Where to draw (2 rows: real and imaginary parts; 4 columns: hh, hα, αh, αα).

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (2, 4), (14, 6.5), sharex=True)
    ranges = [d.reduced_velocity for d in (data, reference) if d is not None]
    v_lo, v_hi = (min(r.min() for r in ranges), max(r.max() for r in ranges)) if ranges \
        else (2.0, 20.0)
    v_line = np.linspace(v_lo, v_hi, 300)
    c_rfa = None
    if rfa is not None:
        k_line = np.pi / v_line
        c_rfa = rfa.evaluate(k_line) / k_line[:, None, None] ** 2
    for column, (m, n) in enumerate(_LABELS):
        for row, (part, name) in enumerate(((np.real, "'"), (np.imag, "''"))):
            a = axes[row, column]
            if data is not None:
                a.plot(data.reduced_velocity, part(data.coefficients[:, m, n]), "o",
                       mfc="none", color="k", label="data")
            if c_rfa is not None:
                a.plot(v_line, part(c_rfa[:, m, n]), "-", color="C0", label="RFA")
            if reference is not None:
                a.plot(reference.reduced_velocity, part(reference.coefficients[:, m, n]),
                       "--", color="C3", label="flat plate")
            a.set_title(rf"$c{name}_{{{_LABELS[(m, n)]}}}$ [-]")
            a.grid(alpha=0.3)
            if row == 1:
                a.set_xlabel(r"$v_{red} = \pi / k$ [-]")
    axes[0, 0].legend(fontsize=8)
    return _finish(figure, own, path, title)


def plot_flutter(result, path: str | Path | None = None, title: str = "", *, ax: Any = None):
    """V–f, V–damping and the root locus over v, one line per tracked mode.

    Parameters
    ----------
    result : FlutterResult
        From :func:`ersa.flutter.critical_speed`.
    path : path, optional
        PNG file to write.
    title : str
        Title of a new figure (default: the result's message).
    ax : sequence of 3 matplotlib Axes, optional
        Where to draw: frequency, damping ratio and root locus.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (1, 3), (15, 4.5))
    ax_f, ax_z, ax_r = axes[0]
    modes = result.oscillatory_modes()
    v = result.speeds
    for n, j in enumerate(modes):
        colour = f"C{n % 10}"
        label = result.labels[j] if j < len(result.labels) else f"mode {n + 1}"
        ax_f.plot(v, result.frequencies_hz[:, j], color=colour, label=label)
        ax_z.plot(v, 100 * result.damping_ratios[:, j], color=colour)
        lam = result.eigenvalues[:, j]
        ax_r.plot(lam.real, lam.imag, color=colour)
        ax_r.plot(lam.real[0], lam.imag[0], "o", color=colour, ms=4)
    for a in (ax_f, ax_z):
        a.set_xlabel("wind speed v [m/s]")
        a.grid(alpha=0.3)
        if result.v_crit is not None:
            a.axvline(result.v_crit, color="k", ls=":", lw=1)
    ax_f.set_ylabel("frequency [Hz]")
    ax_z.set_ylabel("damping ratio [%]")
    ax_z.axhline(0, color="k", lw=0.8)
    ax_r.axvline(0, color="k", lw=0.8)
    ax_r.set_xlabel(r"Re $\lambda$ [1/s]")
    ax_r.set_ylabel(r"Im $\lambda$ [rad/s]")
    ax_r.set_title("root locus over v (o: lowest v)")
    ax_r.grid(alpha=0.3)
    if len(modes):
        ax_f.legend(fontsize=8)
    return _finish(figure, own, path, title or result.message)


def plot_scenario(result, path: str | Path | None = None, *, ax: Any = None):
    """Fig. 4: α uncontrolled against controlled, the damper's motion and its control
    signals in a buffeting scenario.

    The middle panel shows the damper's own coordinates (or, for a damper without any,
    its outputs in m or rad); the lower one its control forces or torques (its other
    outputs where their units are not given; for a passive damper, the accelerations of
    its coordinates), each labelled with its unit.

    Parameters
    ----------
    result : ScenarioResult
        From :func:`ersa.scenarios.run_scenario`.
    path : path, optional
        PNG file to write.
    ax : sequence of 3 matplotlib Axes, optional
        Where to draw, top to bottom.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (3, 1), (11, 8), sharex=True)
    axes = axes[:, 0]
    c, uc = result.controlled, result.uncontrolled
    units = c.units
    signals = damper_signals(c)
    motion = damper_coordinates(c) or [n for n in signals if units.get(n) in ("m", "rad")]
    others = [n for n in signals if n not in motion]
    # forces and torques where the damper names their units, else all its other signals
    forces = [n for n in others if "N" in units.get(n, "")] or others
    passive = not forces
    if passive:  # nothing controls it: show how its coordinates accelerate
        forces = [f"{n}_ddot" for n in motion if f"{n}_ddot" in c.output_names]
    axes[0].plot(uc.time, uc["alpha"], ":", color="0.4", lw=0.9, label="uncontrolled")
    axes[0].plot(c.time, c["alpha"], "-", color="C0", lw=0.9, label="controlled")
    axes[0].set_ylabel(r"$\alpha$ [rad]")
    for n, name in enumerate(motion):
        axes[1].plot(c.time, c[name], color=f"C{n + 1}", lw=0.9, label=_label(name, units))
    axes[1].set_ylabel(_axis_label("damper displacement", motion, units))
    for n, name in enumerate(forces):
        axes[2].plot(c.time, c[name], color=f"C{(n + 3) % 10}", lw=0.9,
                     label=_label(name, units))
    axes[2].set_ylabel(_axis_label("damper acceleration" if passive else "control signal",
                                   forces, units))
    axes[2].set_xlabel("t [s]")
    for a in axes:
        a.grid(alpha=0.3)
        if a.get_lines():
            a.legend(fontsize=8, loc="upper right")
    s = result.scenario
    return _finish(figure, own, path, f"{result.damper}: v = {s.wind_speed:g} m/s, "
                   f"Tu = {100 * s.turbulence_intensity:g} %, seed {s.seed}")


def plot_phase_portrait(result, path: str | Path | None = None, title: str = "", *,
                        ax: Any = None):
    """Phase portraits of a free vibration: α against α̇ and, where the damper has
    coordinates of its own, each of them against its rate.

    Parameters
    ----------
    result : SimulationResult
        A free vibration (e.g. :func:`ersa.boundary.free_vibration`).
    path : path, optional
        PNG file to write.
    title : str
        Title of a new figure (default: damper and wind speed).
    ax : matplotlib Axes or sequence of 2, optional
        Where to draw: one axes for the deck, a second for the damper's coordinates.

    Returns
    -------
    matplotlib.figure.Figure
    """
    coordinates = damper_coordinates(result)
    units = result.units
    panels = 1 + bool(coordinates)
    figure, axes, own = _axes(ax, (1, panels), (5.5 * panels, 4.8))
    axes = axes[0]
    axes[0].plot(result["alpha"], result["alpha_dot"], lw=0.6, color="C0")
    axes[0].plot(result["alpha"][0], result["alpha_dot"][0], "o", color="k", ms=4)
    axes[0].set_xlabel(r"$\alpha$ [rad]")
    axes[0].set_ylabel(r"$\dot\alpha$ [rad/s]")
    for n, name in enumerate(coordinates):
        axes[1].plot(result[name], result[f"{name}_dot"], lw=0.6, color=f"C{n + 1}",
                     label=_label(name, units))
    if coordinates:
        axes[1].set_xlabel(_axis_label("damper coordinate", coordinates, units))
        axes[1].set_ylabel(_axis_label("its rate", [f"{n}_dot" for n in coordinates],
                                       units))
        axes[1].legend(fontsize=8)
    for a in axes:
        a.grid(alpha=0.3)
    return _finish(figure, own, path,
                   title or f"{result.damper} at v = {result.wind_speed:g} m/s")


def plot_boundary(curves: dict, path: str | Path | None = None, reference: dict | None = None,
                  *, ax: Any = None, reference_label: str = "paper"):
    """v_crit^c against α0 for several gain sets, with reference values as markers.

    Parameters
    ----------
    curves : dict
        ``{label: (alpha0, v_crit)}``, α0 [rad] and v_crit [m/s] (None where not found).
    path : path, optional
        PNG file to write.
    reference : dict, optional
        ``{"alpha0": [...], "v_crit": [...]}``, e.g. the paper's Table 1 for the paper's
        example (:data:`ersa.paper.TABLE1`).
    ax : matplotlib Axes, optional
        Where to draw.
    reference_label : str
        Legend entry of ``reference``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (1, 1), (6.5, 4.5))
    a = axes[0, 0]
    for n, (label, (alpha0, v)) in enumerate(curves.items()):
        a.plot(alpha0, [np.nan if x is None else x for x in v], "-o", color=f"C{n}",
               label=label, ms=4)
    if reference:
        a.plot(reference["alpha0"], reference["v_crit"], "ks", mfc="none",
               label=reference_label)
    a.set_xscale("log")
    a.set_xlabel(r"initial rotation $\alpha_0$ [rad]")
    a.set_ylabel(r"$v_{crit}^c$ [m/s]")
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=8)
    return _finish(figure, own, path)


def plot_placement(study, path: str | Path | None = None, *, ax: Any = None):
    """Critical speed against the damper's station (:func:`ersa.placement.placement_study`),
    with the bare deck's as a line."""
    figure, axes, own = _axes(ax, (1, 1), (6.0, 3.6))
    a = axes[0, 0]
    x = np.asarray(study.positions)
    v = np.array([np.nan if s is None else s for s in study.v_crit], dtype=float)
    a.plot(x, v, "o-", color="C0", label=f"{study.damper}, {study.length:g} m of deck")
    if study.bare is not None:
        a.axhline(study.bare, color="0.4", ls=":", label="bare deck")
    a.set_xlabel("station x [m]")
    a.set_ylabel("critical speed [m/s]")
    a.legend(loc="best", fontsize=8)
    a.grid(alpha=0.3)
    return _finish(figure, own, path)


def plot_robustness(result, path: str | Path | None = None, *, ax: Any = None):
    """P(v_crit < v) of a robustness study and its sensitivities (docs/robustness.md).

    Parameters
    ----------
    result : ersa.robustness.RobustnessResult
    path : path, optional
        PNG file to write.
    ax : two matplotlib Axes, optional
        Where to draw: the distribution, then the sensitivities.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (1, 2), (11.0, 4.2))
    a, s = axes[0]
    v, p = result.curve()
    a.step(v, p, where="post", color="C0", label="samples")
    a.axvline(result.v_crit_nominal, color="k", ls="-", lw=1, label="nominal")
    for key, value in result.quantiles().items():
        if value is None or not np.isfinite(value):
            continue
        a.axvline(value, color="C1", ls=":", lw=1)
        a.text(value, 1.01, f"{key} %", ha="center", va="bottom", fontsize=7,
               transform=a.get_xaxis_transform())
    if result.worst_case.v_crit is not None:
        a.axvline(result.worst_case.v_crit, color="C3", ls="--", lw=1, label="worst case")
    a.set_xlabel(r"critical speed $v_{crit}$ [m/s]")
    a.set_ylabel(r"$P(v_{crit} < v)$ [-]")
    a.set_ylim(0.0, 1.0)
    a.grid(alpha=0.3)
    a.legend(fontsize=8, loc="lower right")
    names = list(result.sensitivities)
    s.bar([f"{n}*" for n in names], [result.sensitivities[n] for n in names], color="C2")
    s.axhline(0.0, color="k", lw=0.8)
    s.set_ylabel(r"$\partial v_{crit} / \partial \varepsilon$ [m/s]")
    s.set_xlabel(r"derivative changed by $(1 + \varepsilon)$")
    s.grid(alpha=0.3, axis="y")
    return _finish(figure, own, path)


def plot_margins(margins, path: str | Path | None = None, *, ax: Any = None):
    """The critical speed against the delay: the delay margin at each speed
    (:func:`ersa.margins.compute_margins`), with the margins' speed marked.

    Parameters
    ----------
    margins : ersa.margins.Margins
    path : path, optional
        PNG file to write.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (1, 1), (6.5, 4.5))
    a = axes[0, 0]
    delays = np.array([np.nan if not np.isfinite(t) else t
                       for t in margins.curve["delay_margin"]], dtype=float)
    a.plot(delays, margins.curve["v"], "-o", ms=3, label="critical speed")
    if np.isfinite(margins.delay_margin):
        a.plot([margins.delay_margin], [margins.v], "ks", mfc="none",
               label=f"delay margin at v = {margins.v:.3g} m/s")
    a.set_xlabel(r"common delay $\tau$ [s]")
    a.set_ylabel(r"$v_{crit}$ [m/s]")
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
    return _finish(figure, own, path, f"{margins.damper}: critical speed against delay")


def plot_buffeting(result, path: str | Path | None = None, *, ax: Any = None):
    """The response PSDs of :func:`ersa.buffeting.buffeting_response` on log axes: the
    deck (h and α, or per station on a span) above, the damper's coordinates below.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (2, 1), (9, 7), sharex=True)
    axes = axes[:, 0]
    units = result.units
    deck = [n for n in result.names if n.split("@")[0] in DECK]
    others = [n for n in result.names if n not in deck and not n.endswith(("_dot", "_ddot"))
              and units.get(n) in ("m", "rad")]
    f = result.frequencies_hz
    for a, names in zip(axes, (deck, others), strict=True):
        for n, name in enumerate(names):
            s = result.spectrum(name)
            if np.any(s > 0):
                a.loglog(f, np.where(s > 0, s, np.nan), color=f"C{n % 10}", lw=0.9,
                         label=f"{name} [{units.get(name, '-')}²/Hz]")
        a.grid(alpha=0.3, which="both")
        if a.get_lines():
            a.legend(fontsize=8, loc="lower left")
    axes[0].set_ylabel("PSD of the deck [unit²/Hz]")
    axes[1].set_ylabel("PSD of the damper [unit²/Hz]")
    axes[1].set_xlabel("f [Hz]")
    return _finish(figure, own, path, f"{result.damper}: v = {result.wind_speed:g} m/s, "
                   f"Tu = {100 * result.turbulence_intensity:g} %")


def plot_energy_front(front: dict, path: str | Path | None = None, *, ax: Any = None):
    """The speed–energy front of the optimal-control bound (:func:`ersa.bound.energy_front`):
    the bound against the J9 of its optimal torques, one point per energy weight, with the
    current controller's boundary as a line.

    Parameters
    ----------
    front : dict
        ``{"alpha0", "energy_weight", "v_bound", "J9", "v_controller"}``.
    path : path, optional
        PNG file to write.
    ax : matplotlib Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axes, own = _axes(ax, (1, 1), (6.0, 4.0))
    a = axes[0, 0]
    pairs = [(j, v, w) for j, v, w in zip(front["J9"], front["v_bound"],
                                          front["energy_weight"], strict=True)
             if j is not None and v is not None]
    if pairs:
        j9, v, w = zip(*sorted(pairs), strict=True)
        a.plot(j9, v, "o-", color="C0", label=f"bound, alpha0 = {front['alpha0']:g} rad")
        for x, y, weight in zip(j9, v, w, strict=True):
            a.annotate(f"W = {weight:g}", (x, y), fontsize=7, textcoords="offset points",
                       xytext=(4, 4))
        a.set_xscale("log")
    if front.get("v_controller") is not None:
        a.axhline(front["v_controller"], color="0.4", ls=":", label="current controller")
    a.set_xlabel("control energy J9 of the optimal torques [J/m]")
    a.set_ylabel("bound of the boundary [m/s]")
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=8)
    return _finish(figure, own, path)
