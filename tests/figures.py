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
