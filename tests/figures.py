"""Checks of a figure's content, not its file size: the axes, their labels with units, the
number of panels and lines, and that the plotted data are the computed data.

Use in a test of a command with ``--plot``::

    drawn = record(monkeypatch, "plot_flutter")     # before main([...])
    assert main([..., "--plot", str(path)]) == 0
    figure, (result,) = drawn.one()                  # the figure and the data it was given
    check_png(path)
    ax_f, ax_z, ax_r = panels(figure, 3)
    check_label(ax_f.get_xlabel(), "wind speed", "m/s")

:func:`record` wraps the function of :mod:`ersa.plots` that the command calls (the CLI
and :mod:`ersa.reproduce` look it up at call time), so the figure and the arguments it
was drawn from are both at hand.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from independent import rfa_transfer

from ersa import plots


@dataclass
class Drawn:
    """The calls of one plot function: ``(args, kwargs, figure)`` each."""

    name: str
    calls: list[tuple[tuple, dict, Any]] = field(default_factory=list)

    def one(self) -> tuple[Any, tuple]:
        """(figure, positional arguments) of the only call."""
        assert len(self.calls) == 1, f"{self.name} was called {len(self.calls)} times"
        args, _, figure = self.calls[0]
        return figure, args


def record(monkeypatch, name: str) -> Drawn:
    """Wrap ``ersa.plots.<name>`` to keep each figure it returns with its arguments."""
    original = getattr(plots, name)
    drawn = Drawn(name)

    def wrapper(*args, **kwargs):
        figure = original(*args, **kwargs)
        drawn.calls.append((args, kwargs, figure))
        return figure
    monkeypatch.setattr(plots, name, wrapper)
    return drawn


def panels(figure, count: int) -> list:
    """The figure's axes, asserting that there are ``count`` of them."""
    axes = list(figure.axes)
    assert len(axes) == count, f"{len(axes)} panels, expected {count}"
    return axes


def data_lines(ax) -> list:
    """The lines drawn in data coordinates (not axhline/axvline, which are in axes units
    along one direction)."""
    return [line for line in ax.get_lines() if line.get_transform() == ax.transData]


def rules(ax, direction: str) -> list[float]:
    """Positions of the vertical (``"v"``) or horizontal (``"h"``) reference lines."""
    transform = ax.get_xaxis_transform() if direction == "v" else ax.get_yaxis_transform()
    index = 0 if direction == "v" else 1
    return [float(np.asarray(line.get_data()[index])[0]) for line in ax.get_lines()
            if line.get_transform() == transform]


def check_label(label: str, quantity: str, unit: str) -> None:
    """``label`` names ``quantity`` and ends with its unit in brackets."""
    assert quantity in label, f"label {label!r} does not name {quantity!r}"
    assert label.rstrip().endswith(f"[{unit}]"), f"label {label!r} lacks its unit [{unit}]"


def check_line(line, x, y, rtol: float = 1e-12) -> None:
    """The line's data are ``x``, ``y`` (NaN where those are)."""
    lx, ly = (np.asarray(d, dtype=float) for d in line.get_data())
    np.testing.assert_allclose(lx, np.asarray(x, dtype=float), rtol=rtol)
    np.testing.assert_allclose(ly, np.asarray(y, dtype=float), rtol=rtol)


def check_png(path: str | Path, min_pixels: int = 200) -> np.ndarray:
    """``path`` is a PNG that decodes to an image of at least ``min_pixels`` a side with
    something drawn on it (more than one colour); returns the pixels."""
    from matplotlib import image

    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    pixels = image.imread(io.BytesIO(data), format="png")
    assert min(pixels.shape[:2]) >= min_pixels, f"{path}: {pixels.shape[:2]} pixels"
    assert len(np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0)) > 2, f"{path} is blank"
    return pixels


def check_scenario_figure(figure, result) -> None:
    """Fig. 4 of :func:`ersa.plots.plot_scenario` for ``result`` (a ScenarioResult): α
    uncontrolled and controlled over t, the damper's coordinates, its control signals,
    each axis labelled with its unit and each line the result's signal."""
    top, middle, bottom = panels(figure, 3)
    c, uc = result.controlled, result.uncontrolled
    check_label(top.get_ylabel(), r"\alpha", "rad")
    check_label(bottom.get_xlabel(), "t", "s")
    lines = data_lines(top)
    assert len(lines) == 2
    check_line(lines[0], uc.time, uc["alpha"])
    check_line(lines[1], c.time, c["alpha"])
    motion = plots.damper_coordinates(c)
    if motion:
        lines = data_lines(middle)
        assert [line.get_label().split(" [")[0] for line in lines] == motion
        for line, name in zip(lines, motion, strict=True):
            check_line(line, c.time, c[name])
        units = {c.units.get(n) for n in motion}
        if len(units) == 1 and None not in units:
            check_label(middle.get_ylabel(), "damper displacement", units.pop())
    for line in data_lines(bottom):
        name = line.get_label().split(" [")[0]
        check_line(line, c.time, c[name])
        if name in c.units:
            assert line.get_label() == f"{name} [{c.units[name]}]"
    assert data_lines(bottom), "no control signal drawn"


def check_derivatives_figure(figure, data=None, rfa=None, reference=None) -> None:
    """Fig. 3 of :func:`ersa.plots.plot_derivatives`: 2 × 4 panels (real and imaginary
    parts of c_hh, c_hα, c_αh, c_αα), v_red = π/k [-] below, the data's markers at the
    data's values, the RFA's line at RFA(k) / k², the reference's at its values."""
    axes = np.array(panels(figure, 8)).reshape(2, 4)
    for column, (m, n) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        for row, part in enumerate((np.real, np.imag)):
            ax = axes[row, column]
            assert ax.get_title().endswith("[-]")
            if row == 1:
                check_label(ax.get_xlabel(), "v_{red}", "-")
            lines = iter(data_lines(ax))
            if data is not None:
                check_line(next(lines), data.reduced_velocity, part(data.coefficients[:, m, n]))
            if rfa is not None:  # Eq. (18) evaluated here, not by ersa
                line = next(lines)
                v = np.asarray(line.get_xdata(), dtype=float)
                Q = rfa_transfer({"A0": rfa.A0, "A1": rfa.A1, "A2": rfa.A2, "D": rfa.D,
                                  "E": rfa.E, "R": rfa.lags})
                c = np.array([Q(np.pi / x)[m, n] / (np.pi / x) ** 2 for x in v])
                check_line(line, v, part(c), rtol=1e-9)
            if reference is not None:
                check_line(next(lines), reference.reduced_velocity,
                           part(reference.coefficients[:, m, n]))
            assert next(lines, None) is None, "more lines than data, RFA and reference"
