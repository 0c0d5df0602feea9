"""Where to put a damper along the span: the critical speed against its station
(``ersa placement``, docs/span.md)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ersa.config import Config
from ersa.errors import InputError
from ersa.flutter.aeromodel import build_model
from ersa.flutter.statespace import critical_speed, sweep_speeds
from ersa.models.damper import Damper
from ersa.structure import Placement


@dataclass(frozen=True)
class PlacementStudy:
    """Critical speeds [m/s] of one device of ``length`` [m] at each of ``positions`` [m]
    (None: no flutter in the range), beside the bare deck's."""

    damper: str
    length: float
    positions: tuple[float, ...]
    v_crit: tuple[float | None, ...]
    bare: float | None
    v_range: tuple[float, float]

    @property
    def best(self) -> float | None:
        """The station of the highest critical speed [m]."""
        found = [(v, x) for x, v in zip(self.positions, self.v_crit, strict=True)
                 if v is not None]
        return max(found)[1] if found else None

    def summary(self) -> dict:
        """The figures ``ersa placement --json`` prints."""
        return {"damper": self.damper, "length": self.length,
                "positions": list(self.positions), "v_crit": list(self.v_crit),
                "bare": self.bare, "best_position": self.best, "v_range": list(self.v_range)}


def placement_study(config: Config, damper: str | Damper, positions, *,
                    length: float | None = None, v_range: tuple[float, float] = (1.0, 100.0),
                    v_step: float = 0.5, tol: float = 0.01) -> PlacementStudy:
    """Critical speed of a span model with ``damper`` as one device at each station.

    Parameters
    ----------
    config : Config
        A span model (``[structure] model = "modal"``).
    damper : str or Damper
        The damper (its controller included).
    positions : sequence of float
        Stations x [m] to try, within the span.
    length : float, optional
        Deck length the device occupies [m]; its table's ``length`` by default.
    v_range, v_step, tol
        As for :func:`ersa.flutter.critical_speed`.

    Examples
    --------
    >>> import ersa
    >>> config = ersa.load_config(ersa.example_path("multimode_span.toml"))
    >>> study = placement_study(config, "rmd", [406.0, 812.0], v_range=(30.0, 60.0))
    >>> study.best  # TS1's rotation is largest near the quarter points, not at midspan
    406.0
    """
    if config.structure is None:
        raise InputError(f"{config.source}: a placement study needs a span model "
                         '([structure] model = "modal")')
    damper = config.resolve_damper(damper)
    if damper is None:
        raise InputError("a placement study needs a damper")
    xs = tuple(float(x) for x in np.atleast_1d(np.asarray(positions, dtype=float)))
    span = config.structure.span
    if not xs or any(not 0.0 <= x <= span for x in xs):
        raise InputError(f"the stations must lie on the span, 0 to {span:g} m, got "
                         f"{', '.join(f'{x:g}' for x in xs) or 'none'}", "positions")
    if length is None:
        length = config.placement(damper).length
    if not length:
        raise InputError(f"give the deck length of the {damper.name} device (--length [m])",
                         "length")
    if not 0 < length <= span:
        raise InputError(f"the deck length of the device must be positive and at most the "
                         f"span {span:g} m, got {length:g}", "length")
    sweep_speeds(v_range, v_step)  # checked once, before the runs
    bare = critical_speed(build_model(config, None), v_range, v_step, tol=tol).v_crit
    speeds = []
    shapes = config.structure.shape_at(np.array(xs))[:, :2, :]  # h and alpha
    for x, shape in zip(xs, shapes, strict=True):
        if not np.any(np.abs(shape) > 1e-12 * np.max(np.abs(config.structure.shapes))):
            speeds.append(bare)  # at a node of every mode the device does not move
            continue
        placed = dataclasses.replace(config, placements={
            **config.placements, damper.name: Placement(positions=(x,), length=float(length))})
        speeds.append(critical_speed(build_model(placed, damper), v_range, v_step,
                                     tol=tol).v_crit)
    return PlacementStudy(damper.name, float(length), xs, tuple(speeds), bare,
                          (float(v_range[0]), float(v_range[1])))
