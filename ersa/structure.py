"""Description layer of a whole span: mode shapes from a CSV file, the modes' frequencies
and damping, and where along the span a damper sits (docs/span.md).

``[structure] model = "modal"`` replaces the section's two frequencies by the bridge's
modes. The mode-shape file holds a column ``x`` [m] (stations from 0 to the span) and
``NAME.h`` [m], ``NAME.alpha`` [rad] and ``NAME.p`` [m] per mode (per unit modal
coordinate), and optionally the per-station ``mass`` [kg/m], ``inertia`` [kg m²/m] and
``lateral_mass`` [kg/m] that override the section's uniform values. Spanwise integrals are
taken by Simpson's rule on the file's stations (:func:`span_weights`). A mode may carry the
generalised mass [kg] and stiffness an FE program computed (``modal_mass``,
``modal_stiffness``), which then replace the integrals of m(x), I(x); the whole
description may instead come from one modal JSON file (:func:`read_modal_json`).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ersa.errors import ConfigError, InputError

MAX_STATIONS = 20_000
"""Most stations (data rows) of a mode-shape file: far more than a span's integrals need,
and every spanwise integral and load costs time in proportion to them."""

SPAN_RANGE = (0.1, 1e5)
"""Spans L of a span model [m]."""
MAX_FREQUENCY = 100.0
"""Highest natural frequency of a mode [Hz]: the modes that take part in a bridge's
flutter lie below a few Hz, and a far faster one makes the state matrices too stiff."""
SHAPE_RANGE = (1e-6, 10.0)
"""The largest |value| of each mode's shape (per unit modal coordinate) lies in this
range: mass-normalised shapes of a long span peak near 1e-4, unit shapes at 1. Outside
it the modal coordinates and the damper's differ so much in scale that the analyses'
round-off thresholds misjudge them (the critical speed of the example is the same from
1e-6 to 10, and wrong at 100)."""

COMPONENTS = ("h", "alpha", "p")
"""Mode-shape components: vertical h (down) [m], rotation α (nose-up) [rad], lateral p
(downwind) [m], each per unit modal coordinate."""


@dataclass(frozen=True)
class Mode:
    """One mode of the structure: natural frequency [Hz], damping ratio [-] and, where an
    FE program gave them, its generalised mass [kg] and stiffness [N/m per unit modal
    coordinate squared, i.e. kg/s²] (None: integrated from m(x), I(x); ω² M)."""

    name: str
    frequency: float
    damping_ratio: float = 0.0
    modal_mass: float | None = None
    modal_stiffness: float | None = None

    @property
    def omega(self) -> float:
        """ω = 2π f [rad/s]."""
        return 2 * math.pi * self.frequency


def span_weights(x: np.ndarray) -> np.ndarray:
    """Quadrature weights w with Σ w_s f(x_s) = Simpson's ∫ f dx on the stations x.

    The weights of ``scipy.integrate.simpson`` (uneven spacing; an even number of stations
    ends with Cartwright's correction of the last interval, as scipy ≥ 1.11 does), in
    closed form: importing scipy.integrate would cost a span model's every command half
    a second (tests/test_limits_and_signals.py checks them against scipy).

    Examples
    --------
    >>> x = np.linspace(0.0, 2.0, 5)
    >>> float(span_weights(x) @ x**2)  # exact for a parabola
    2.666...
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 2:
        return np.zeros(n)
    if n == 2:  # one interval: the trapezoid
        return np.full(2, (x[1] - x[0]) / 2)
    # Simpson's rule is local: the weights of each 3-point panel, summed (O(n))
    odd = n if n % 2 else n - 1
    index = np.arange(0, odd - 2, 2)[:, None] + np.arange(3)
    weights = np.zeros(n)
    np.add.at(weights, index, _panel_weights(x[index]))
    if n % 2 == 0:  # Cartwright's correction of the last interval, from its 3 points
        h0, h1 = x[-2] - x[-3], x[-1] - x[-2]
        weights[-1] += (2 * h1**2 + 3 * h0 * h1) / (6 * (h0 + h1))
        weights[-2] += (h1**2 + 3 * h0 * h1) / (6 * h0)
        weights[-3] -= h1**3 / (6 * h0 * (h0 + h1))
    return weights


def _panel_weights(panels: np.ndarray) -> np.ndarray:
    """Simpson weights of 3-point panels x (k, 3) of uneven widths h0, h1, shape (k, 3)."""
    h0, h1 = panels[:, 1] - panels[:, 0], panels[:, 2] - panels[:, 1]
    width = h0 + h1
    return np.column_stack([width / 6 * (2 - h1 / h0), width**3 / (6 * h0 * h1),
                            width / 6 * (2 - h0 / h1)])


@dataclass(frozen=True, eq=False)
class ModalStructure:
    """``[structure] model = "modal"``: the span's modes and their shapes.

    Attributes
    ----------
    span : float
        L [m].
    x : numpy.ndarray
        Stations of the mode-shape file [m], increasing from 0 to L.
    shapes : numpy.ndarray
        Shape (n_stations, 3, n_modes): the components h [m], α [rad], p [m] of each mode
        per unit modal coordinate, at the stations.
    modes : tuple of Mode
        In the file's column order.
    mass, inertia : numpy.ndarray or None
        Per-station values [kg/m, kg m²/m] from the file; None uses the section's.
    path : str
        The mode-shape file.
    lateral_mass : numpy.ndarray or None
        Mass per length [kg/m] that moves with the lateral component p at the stations;
        None uses ``mass`` (the section's m).
    """

    span: float
    x: np.ndarray
    shapes: np.ndarray
    modes: tuple[Mode, ...]
    mass: np.ndarray | None = None
    inertia: np.ndarray | None = None
    path: str = ""
    _splines: dict = field(default_factory=dict, repr=False)
    lateral_mass: np.ndarray | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modes)

    @property
    def n_modes(self) -> int:
        return len(self.modes)

    @property
    def weights(self) -> np.ndarray:
        """Simpson weights of the stations [m] (:func:`span_weights`)."""
        if "w" not in self._splines:
            self._splines["w"] = span_weights(self.x)
        return self._splines["w"]

    def shape_at(self, x: float | np.ndarray) -> np.ndarray:
        """The shapes at stations x [m], shape (len(x), 3, n_modes) (a scalar x drops the
        first axis): cubic splines through the file's stations (linear with < 4)."""
        xs = np.asarray(x, dtype=float)
        at = np.searchsorted(self.x, np.atleast_1d(xs)).clip(0, self.x.size - 1)
        if np.array_equal(self.x[at], np.atleast_1d(xs)):  # stations: the file's values,
            out = self.shapes[at]  # as the spline gives them, without importing scipy
            return out[0] if xs.ndim == 0 else out
        if "spline" not in self._splines:
            from scipy.interpolate import CubicSpline

            flat = self.shapes.reshape(self.x.size, -1)
            if self.x.size >= 4:
                self._splines["spline"] = CubicSpline(self.x, flat, axis=0)
            else:
                self._splines["spline"] = lambda s: np.array(
                    [np.interp(s, self.x, flat[:, j]) for j in range(flat.shape[1])]).T
        out = np.asarray(self._splines["spline"](np.atleast_1d(xs)))
        out = out.reshape(-1, 3, self.n_modes)
        return out[0] if xs.ndim == 0 else out

    def per_length(self, mass: float, inertia: float) -> tuple[np.ndarray, np.ndarray]:
        """Mass and inertia per length at the stations: the file's, else uniform."""
        m = self.mass if self.mass is not None else np.full(self.x.size, mass)
        i = self.inertia if self.inertia is not None else np.full(self.x.size, inertia)
        return m, i

    def generalized_mass(self, mass: float, inertia: float,
                         static_unbalance: float = 0.0) -> np.ndarray:
        """M_ij = ∫ m φh_i φh_j + m_p φp_i φp_j + S (φh_i φα_j + φα_i φh_j) + I φα_i φα_j dx
        [kg], from the deck's kinetic energy ½ m ḣ² + S ḣ α̇ + ½ I α̇² + ½ m_p ṗ² per length
        (m_p: ``lateral_mass``, else m).

        A mode with a given ``modal_mass`` takes it as M_ii, and its couplings M_ij are zero:
        an FE program's modes are orthogonal in its full mass matrix, which the strip
        integral of the deck alone would not reproduce (cables, towers, lateral parts).

        Examples
        --------
        One half-sine mode over L = 2 m with m = 3 kg/m: M = m L / 2.

        >>> x = np.linspace(0.0, 2.0, 21)
        >>> shapes = np.zeros((21, 3, 1)); shapes[:, 0, 0] = np.sin(np.pi * x / 2)
        >>> s = ModalStructure(2.0, x, shapes, (Mode("V1", 1.0),))
        >>> round(float(s.generalized_mass(3.0, 1.0)[0, 0]), 12)
        3.0
        """
        m, i = self.per_length(mass, inertia)
        m_p = m if self.lateral_mass is None else self.lateral_mass
        w = self.weights
        h, a, p = self.shapes[:, 0, :], self.shapes[:, 1, :], self.shapes[:, 2, :]
        cross = h.T @ ((w * static_unbalance)[:, None] * a)
        M = (h.T @ ((w * m)[:, None] * h) + p.T @ ((w * m_p)[:, None] * p)
             + a.T @ ((w * i)[:, None] * a) + cross + cross.T)
        for j, mode in enumerate(self.modes):
            if mode.modal_mass is not None:
                M[j, :] = M[:, j] = 0.0
                M[j, j] = mode.modal_mass
        return M

    def strip_integral(self, left: int, right: int) -> np.ndarray:
        """∫ φ_left,i φ_right,j dx [m] for the components indexed in :data:`COMPONENTS`."""
        w = self.weights
        return self.shapes[:, left, :].T @ (w[:, None] * self.shapes[:, right, :])

    def modal_forces(self, x: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Generalised forces Q_i = ∫ (F_h φh_i + M_α φα_i [+ F_p φp_i]) dx of loads per
        length at stations x.

        Parameters
        ----------
        x : array, shape (n_x,)
            Stations [m], increasing (Simpson's rule on them).
        forces : array, shape (..., n_x, 2 or 3)
            F_h [N/m] (downward), M_α [N m/m] (nose-up) and optionally F_p [N/m]
            (downwind) at the stations, for any leading axes (e.g. time).

        Returns
        -------
        numpy.ndarray, shape (..., n_modes) [N or N m per unit modal coordinate].

        Examples
        --------
        A uniform load of 1 N/m on a half-sine mode: ∫ sin(πx/L) dx = 2L/π.

        >>> x = np.linspace(0.0, 2.0, 41)
        >>> shapes = np.zeros((41, 3, 1)); shapes[:, 0, 0] = np.sin(np.pi * x / 2)
        >>> s = ModalStructure(2.0, x, shapes, (Mode("V1", 1.0),))
        >>> f = np.zeros((41, 2)); f[:, 0] = 1.0
        >>> round(float(s.modal_forces(x, f)[0]), 5), round(4 / np.pi, 5)
        (1.27324, 1.27324)
        """
        x = np.asarray(x, dtype=float)
        forces = np.asarray(forces, dtype=float)
        n_c = forces.shape[-1]
        if forces.shape[-2] != x.size or n_c not in (2, 3):
            raise ValueError(f"forces must have shape (..., {x.size}, 2 or 3), "
                             f"got {forces.shape}")
        phi = self.shape_at(x)[:, :n_c, :]  # (n_x, n_c, n_modes)
        w = span_weights(x)
        # one matrix product over (station, component): a three-operand einsum is ~20x slower
        weighted = (phi * w[:, None, None]).reshape(-1, phi.shape[-1])
        lead = forces.shape[:-2]
        return (forces.reshape(-1, weighted.shape[0]) @ weighted).reshape(*lead, -1)

    def select(self, names: list[str] | tuple[str, ...]) -> ModalStructure:
        """The same structure with only the modes ``names`` (in that order), e.g. to see
        whether one mode pair is enough."""
        unknown = [n for n in names if n not in self.names]
        repeated = [n for n in dict.fromkeys(names) if list(names).count(n) > 1]
        if repeated:
            raise InputError(f"mode {', '.join(repeated)} is named more than once", "modes")
        if unknown or not names:
            raise ConfigError(self.path, "modes", f"no mode {', '.join(unknown) or '(none)'} "
                                                  f"(known: {', '.join(self.names)})")
        index = [self.names.index(n) for n in names]
        return ModalStructure(self.span, self.x, self.shapes[:, :, index],
                              tuple(self.modes[i] for i in index), self.mass, self.inertia,
                              self.path, lateral_mass=self.lateral_mass)

    def dominant(self, component: str) -> int | None:
        """Index of the first mode (lowest frequency) whose largest share of kinetic energy
        is in ``component`` (h or alpha), None if none; with unit m and I per length."""
        index = COMPONENTS.index(component)
        order = sorted(range(self.n_modes), key=lambda j: self.modes[j].frequency)
        for j in order:
            energy = [float(self.weights @ self.shapes[:, c, j] ** 2) for c in range(3)]
            if energy[index] > 0 and index == int(np.argmax(energy)):
                return j
        return None


@dataclass(frozen=True)
class Placement:
    """Where a damper sits along the span (``[dampers.NAME]`` keys, docs/span.md).

    Either discrete devices at ``positions`` [m], each occupying ``length`` [m] of deck
    (its per-length values × length are the device's totals), or one device distributed
    over ``extent`` = (x0, x1) [m], whose own coordinates take the spanwise shape of
    mode ``shape`` 's component (``"TS1.alpha"``; the first torsional mode's α by
    default). Neither: distributed over the whole span.
    """

    positions: tuple[float, ...] = ()
    length: float = 0.0
    extent: tuple[float, float] | None = None
    shape: str | None = None

    @property
    def distributed(self) -> bool:
        return not self.positions


PLACEMENT_KEYS = ("position", "positions", "count", "length", "extent", "shape")


def read_placement(reader, structure: ModalStructure | None) -> Placement | None:
    """The placement keys of a ``[dampers.NAME]`` table (a :class:`ersa.config.TableReader`);
    None when it has none. They need a modal structure."""
    given = [k for k in PLACEMENT_KEYS if reader.has(k)]
    if not given:
        return None
    if structure is None:
        raise reader.error(given[0], 'needs a span model: [structure] model = "modal"')
    span = structure.span
    if reader.has("position") and reader.has("positions"):
        raise reader.error("positions", "give either position or positions, not both")
    if (reader.has("position") or reader.has("positions")) and reader.has("extent"):
        raise reader.error("extent", "give either a position or an extent, not both")
    positions: tuple[float, ...] = ()
    if reader.has("position"):
        positions = (reader.number("position", "nonnegative"),)
    elif reader.has("positions"):
        positions = tuple(float(v) for v in reader.array("positions", (None,), check="nonnegative"))
    if reader.has("count"):
        count = reader.number("count", "positive")
        if count != int(count) or int(count) != len(positions):
            raise reader.error("count", f"must be the number of positions ({len(positions)}), "
                                        f"got {count:g}")
    for value in positions:
        if value > span:
            raise reader.error("positions" if len(positions) > 1 or reader.has("positions")
                               else "position", f"{value:g} m lies beyond the span {span:g} m")
    length = 0.0
    if positions:
        length = reader.number("length", "positive")
    elif reader.has("length"):
        raise reader.error("length", "a distributed damper (extent) takes no length")
    extent = None
    if reader.has("extent"):
        x0, x1 = (float(v) for v in reader.array("extent", (2,), check="nonnegative"))
        if not x0 < x1 <= span:
            raise reader.error("extent", f"must satisfy 0 <= x0 < x1 <= span ({span:g} m), "
                                         f"got [{x0:g}, {x1:g}]")
        extent = (x0, x1)
    shape = None
    if reader.has("shape"):
        shape = reader.string("shape")
        name, _, component = shape.partition(".")
        if name not in structure.names or component not in COMPONENTS:
            raise reader.error("shape", f"must be MODE.component with a mode of "
                                        f"{', '.join(structure.names)} and a component of "
                                        f"{', '.join(COMPONENTS)}, got {shape!r}")
        if positions:
            raise reader.error("shape", "only a distributed damper (extent) takes a shape")
    return Placement(positions, length, extent, shape)


# --------------------------------------------------------------------------- the CSV
def _cell(path: str, line: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(path, f"row {line}, column {column}",
                          f"must be a number, got {text.strip()!r}") from None
    if not math.isfinite(value):
        raise ConfigError(path, f"row {line}, column {column}", f"must be finite, got {text}")
    return value


PER_STATION = ("mass", "inertia", "lateral_mass")
"""Optional per-station columns of a mode-shape file [kg/m, kg m²/m, kg/m]."""


def read_mode_shapes(path: str | Path, span: float, modes: dict[str, tuple],
                     source: str = "", scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
                     ) -> ModalStructure:
    """Read and check a mode-shape CSV (rows are counted as lines of the file).

    Parameters
    ----------
    path : str or Path
        The file: header ``x,NAME.h,NAME.alpha,NAME.p,...[,mass][,inertia]``.
    span : float
        L [m]; the stations must run from 0 to L.
    modes : dict
        Frequency [Hz], damping ratio and optionally modal mass [kg] and stiffness
        [kg/s²] of each mode of the ``[structure.modes]`` table (the fields of
        :class:`Mode` after its name).
    source : str
        The description file, named when a mode of the table is not in the CSV.
    scale : tuple of 3 floats
        Factors that turn the file's h, α, p into ersa's (h down [m], α nose-up [rad],
        p downwind [m]): −1 for an opposite direction, π/180 for degrees.
    """
    from ersa.io import read_text  # regular files only, bounded, never blocking

    path = str(path)
    text = read_text(path)
    if "\x00" in text:
        raise ConfigError(path, f"row {text[:text.index(chr(0))].count(chr(10)) + 1}",
                          "holds NUL bytes: not a CSV text file")
    try:
        rows = [(i + 1, row) for i, row in enumerate(csv.reader(text.splitlines()))
                if row and not row[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise ConfigError(path, "", f"not a CSV text file ({exc})") from None
    if len(rows) - 1 > MAX_STATIONS:
        raise ConfigError(path, "", f"{len(rows) - 1} stations; the limit is {MAX_STATIONS}")
    if not rows:
        raise ConfigError(path, "", "is empty: it needs a header x,NAME.h,NAME.alpha,...")
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    if header[0] != "x":
        raise ConfigError(path, f"row {header_line}, column 1",
                          f"the first column must be x, got {header[0]!r}")
    seen: set[str] = set()
    columns: list[tuple[str, str | None]] = []  # (mode or field, component)
    for j, name in enumerate(header[1:], start=2):
        if name in seen:
            raise ConfigError(path, f"row {header_line}, column {j}",
                              f"duplicate column {name!r}")
        seen.add(name)
        if name in PER_STATION:
            columns.append((name, None))
            continue
        mode, dot, component = name.rpartition(".")
        if not dot or not mode or component not in COMPONENTS:
            raise ConfigError(path, f"row {header_line}, column {j}",
                              f"column {name!r} must be NAME.h, NAME.alpha, NAME.p, mass, "
                              "inertia or lateral_mass")
        columns.append((mode, component))
    names = list(dict.fromkeys(m for m, c in columns if c is not None))
    for name in names:
        if name not in modes:
            raise ConfigError(path, f"row {header_line}, column {name}",
                              f"mode {name!r} has no [structure.modes.{name}] table in "
                              f"{source or 'the description'}")
    for name in modes:
        if name not in names:
            raise ConfigError(source or path, f"structure.modes.{name}",
                              f"mode {name!r} has no column in {path}")
    data = rows[1:]
    if len(data) < 2:
        raise ConfigError(path, "", "needs at least two stations (rows)")
    x = np.empty(len(data))
    shapes = np.zeros((len(data), 3, len(names)))
    extra = {name: np.empty(len(data)) for name in PER_STATION}
    for r, (line, row) in enumerate(data):
        if len(row) != len(header):
            raise ConfigError(path, f"row {line}",
                              f"has {len(row)} columns, the header {len(header)}")
        x[r] = _cell(path, line, "x", row[0])
        for (mode, component), text, label in zip(columns, row[1:], header[1:], strict=True):
            value = _cell(path, line, label, text)
            if component is None:
                if value <= 0:
                    raise ConfigError(path, f"row {line}, column {label}",
                                      f"must be positive, got {value:g}")
                extra[mode][r] = value
            else:
                shapes[r, COMPONENTS.index(component), names.index(mode)] = value
        if r and x[r] <= x[r - 1]:
            raise ConfigError(path, f"row {line}, column x",
                              f"stations must increase, got {x[r]:g} after {x[r - 1]:g}")
    tol = 1e-9 * span
    if abs(x[0]) > tol:
        raise ConfigError(path, f"row {data[0][0]}, column x",
                          f"the stations must start at 0, got {x[0]:g}")
    if abs(x[-1] - span) > tol:
        raise ConfigError(path, f"row {data[-1][0]}, column x",
                          f"the stations must end at the span {span:g} m, got {x[-1]:g}")
    shapes *= np.asarray(scale, dtype=float)[None, :, None]  # ersa's directions and units
    for j, name in enumerate(names):
        _check_peak(path, f"column {name}.*", name, shapes[:, :, j])
    ordered = tuple(Mode(n, *modes[n]) for n in names)
    given = {name: extra[name] if name in seen else None for name in PER_STATION}
    return ModalStructure(float(span), x, shapes, ordered, given["mass"], given["inertia"],
                          path, lateral_mass=given["lateral_mass"])


def _check_peak(path: str, where: str, name: str, shape: np.ndarray) -> None:
    """A mode's largest |value| (in ersa's units) must lie in :data:`SHAPE_RANGE`."""
    peak = float(np.max(np.abs(shape)))
    if peak == 0:
        raise ConfigError(path, where, f"mode {name!r} is zero everywhere")
    if not SHAPE_RANGE[0] <= peak <= SHAPE_RANGE[1]:
        raise ConfigError(path, where, f"mode {name!r} peaks at {peak:.3g}; a shape (per unit "
                                       f"modal coordinate) must peak between "
                                       f"{SHAPE_RANGE[0]:g} and {SHAPE_RANGE[1]:g}: rescale "
                                       f"the mode")


CONVENTIONS = {
    "h": {"down": 1.0, "up": -1.0},
    "alpha": {"nose-up": 1.0, "nose-down": -1.0},
    "p": {"downwind": 1.0, "upwind": -1.0},
    "alpha_unit": {"rad": 1.0, "deg": math.pi / 180.0},
}
"""``[structure.conventions]``: the directions and unit of an exported file, ersa's first."""


def _conventions(reader) -> tuple[float, float, float]:
    """Factors from a file's h, α, p to ersa's (docs/span.md, "Signs and units")."""
    table = reader.table("conventions", optional=True)
    if table is None:
        return (1.0, 1.0, 1.0)
    table.known |= set(CONVENTIONS)
    factors = {key: options[table.string(key, tuple(options), next(iter(options)))]
               for key, options in CONVENTIONS.items()}
    table.finish()
    return (factors["h"], factors["alpha"] * factors["alpha_unit"], factors["p"])


def _mode_entry(table, normalised: bool) -> tuple:
    """(frequency, damping ratio, modal mass, modal stiffness) of a [structure.modes.NAME]
    table or a mode of a modal JSON file (a reader of either)."""
    mass = table.number("modal_mass", "positive", default=None)
    if normalised and mass is not None:
        raise table.error("modal_mass", "the shapes are mass-normalised (mass_normalised = "
                                        "true): their modal mass is 1 kg")
    if normalised:
        mass = 1.0
    stiffness = table.number("modal_stiffness", "positive", default=None)
    if stiffness is not None and mass is None:
        raise table.error("modal_stiffness", "needs modal_mass (or mass_normalised = true): "
                                             "the frequency is sqrt(K/M)/2π")
    frequency = table.number("frequency", "positive", default=None)
    if stiffness is not None:
        derived = math.sqrt(stiffness / mass) / (2 * math.pi)
        if frequency is not None and abs(frequency / derived - 1) > FREQUENCY_TOLERANCE:
            raise table.error("frequency", f"{frequency:g} Hz disagrees with sqrt(modal_"
                                           f"stiffness/modal_mass)/2π = {derived:.6g} Hz")
        frequency = derived
    elif frequency is None:
        raise table.error("frequency", "is missing (or give modal_mass and modal_stiffness)")
    if frequency > MAX_FREQUENCY:
        key = "frequency" if stiffness is None else "modal_stiffness"
        raise table.error(key, f"the frequency must be at most {MAX_FREQUENCY:g} Hz, got "
                               f"{frequency:g}")
    damping = table.number("damping_ratio", "nonnegative", default=0.0)
    if damping >= 1:
        raise table.error("damping_ratio", f"must be below 1 (critical damping), got "
                                           f"{damping:g}")
    table.finish()
    return (frequency, damping, mass, stiffness)


FREQUENCY_TOLERANCE = 5e-3
"""Relative difference allowed between a mode's frequency and sqrt(K/M)/2π when both are
given (an FE export rounds its frequencies)."""


def read_structure(reader) -> ModalStructure:
    """A ``[structure]`` table (a :class:`ersa.config.TableReader`) and its mode file: a
    mode-shape CSV with ``[structure.modes.NAME]`` tables, or a modal JSON file."""
    reader.string("model", choices=("modal",))
    span = reader.number("span", "positive")
    if not SPAN_RANGE[0] <= span <= SPAN_RANGE[1]:
        raise reader.error("span", f"must lie between {SPAN_RANGE[0]:g} and {SPAN_RANGE[1]:g} m, "
                                   f"got {span:g}")
    normalised = reader.boolean("mass_normalised", False)
    lateral = reader.number("lateral_mass", "positive", default=None)
    scale = _conventions(reader)
    if reader.has("modal_file") == reader.has("mode_shapes"):
        raise reader.error("mode_shapes", "give either mode_shapes (a CSV, with "
                                          "[structure.modes.NAME] tables) or modal_file (a "
                                          "modal JSON file), not both" if
                           reader.has("modal_file") else "is missing (or give modal_file)")
    key = "modal_file" if reader.has("modal_file") else "mode_shapes"
    relative = Path(reader.string(key))
    path = relative if relative.is_absolute() else Path(reader.source).parent / relative
    if not path.exists():
        raise reader.error(key, f"file {str(path)!r} does not exist")
    if key == "modal_file":
        if reader.has("modes"):
            raise reader.error("modes", "the modal file gives the modes: drop the "
                                        "[structure.modes] tables")
        reader.finish()
        structure = read_modal_json(path, span, normalised, scale, reader_type=type(reader))
    else:
        modes_reader = reader.table("modes")
        modes: dict[str, tuple] = {}
        for name in list(modes_reader.data):
            modes[name] = _mode_entry(modes_reader.table(name), normalised)
        if not modes:
            raise modes_reader.error("", "needs at least one [structure.modes.NAME] table")
        modes_reader.finish()
        reader.finish()
        structure = read_mode_shapes(path, span, modes, reader.source, scale)
    if lateral is not None:
        if structure.lateral_mass is not None:
            raise reader.error("lateral_mass", f"{path} already gives lateral_mass per station")
        structure = ModalStructure(structure.span, structure.x, structure.shapes,
                                   structure.modes, structure.mass, structure.inertia,
                                   structure.path,
                                   lateral_mass=np.full(structure.x.size, lateral))
    return structure


MODAL_JSON_LIMIT = 20_000_000
"""Largest modal JSON file read (20 MB)."""


def read_modal_json(path: str | Path, span: float, normalised: bool = False,
                    scale: tuple[float, float, float] = (1.0, 1.0, 1.0), *,
                    reader_type: type) -> ModalStructure:
    """A span's modes from one JSON file, as FE post-processors (and wawi's ``m``, ``k``)
    give them: per mode its frequency, damping, generalised mass (and stiffness) and its
    shape at the stations (docs/span.md, "A modal JSON file").

    Layout::

        {"comment": "...",                         # optional
         "x": [0.0, ..., L],                       # stations [m]
         "mass": [...], "inertia": [...], "lateral_mass": [...],   # optional, per station
         "modes": [{"name": "VS1", "frequency": 0.1, "damping_ratio": 0.005,
                    "modal_mass": 1.4e7, "modal_stiffness": 5.5e6,
                    "h": [...], "alpha": [...], "p": [...]}, ...]}

    ``m``, ``k`` and ``xi`` are accepted for ``modal_mass``, ``modal_stiffness`` and
    ``damping_ratio``; missing components are zero. Every problem is one
    :class:`ConfigError` naming the file and the key (``modes[2].h``). ``reader_type`` is
    :class:`ersa.config.TableReader` (passed in: the description layer's modules below
    ``ersa.config`` do not import it); :func:`ersa.load_config` reads the file through
    ``[structure] modal_file``.
    """
    import json

    from ersa.io import read_bytes

    TableReader = reader_type  # noqa: N806 (a class)

    source = str(path)
    raw = read_bytes(Path(path), MODAL_JSON_LIMIT)
    try:
        data = json.loads(raw.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ConfigError(source, "", f"not a JSON text file ({str(exc)[:120]})") from None
    root = TableReader(data, source)
    comment = root.raw("comment", default="")  # JSON has no comments: a string key for one
    if not isinstance(comment, str):
        raise root.error("comment", "must be a string")
    x = root.array("x", (None,), check="nonnegative")
    if x.size < 2:
        raise root.error("x", "needs at least two stations")
    if x.size > MAX_STATIONS:
        raise root.error("x", f"{x.size} stations; the limit is {MAX_STATIONS}")
    if np.any(np.diff(x) <= 0):
        bad = int(np.flatnonzero(np.diff(x) <= 0)[0]) + 1
        raise root.error(f"x[{bad}]", f"stations must increase, got {x[bad]:g} after "
                                      f"{x[bad - 1]:g}")
    if abs(x[0]) > 1e-9 * span or abs(x[-1] - span) > 1e-9 * span:
        raise root.error("x", f"the stations must run from 0 to the span {span:g} m, got "
                              f"{x[0]:g} to {x[-1]:g}")
    per_station = {name: root.array(name, (x.size,), default=None, check="positive")
                   for name in PER_STATION}
    entries = root.raw("modes")
    if not isinstance(entries, list) or not entries:
        raise root.error("modes", "must be a non-empty list of modes")
    root.finish()
    names: list[str] = []
    modes, shapes = [], np.zeros((x.size, 3, len(entries)))
    for j, entry in enumerate(entries):
        table = TableReader(entry, source, f"modes[{j}]")
        for alias, key in (("m", "modal_mass"), ("k", "modal_stiffness"),
                           ("xi", "damping_ratio")):
            if alias in table.data:
                if key in table.data:
                    raise table.error(alias, f"give {key} or {alias}, not both")
                table.data[key] = table.data.pop(alias)
        name = table.string("name")
        if name in names or not name or "." in name:
            raise table.error("name", f"must be a unique name without a dot, got {name!r}")
        names.append(name)
        for c, component in enumerate(COMPONENTS):
            values = table.array(component, (x.size,), default=None)
            if values is not None:
                shapes[:, c, j] = values
        shapes[:, :, j] *= np.asarray(scale, dtype=float)[None, :]  # ersa's directions, units
        _check_peak(source, f"modes[{j}]", name, shapes[:, :, j])
        modes.append(Mode(name, *_mode_entry(table, normalised)))
    return ModalStructure(float(span), x, shapes, tuple(modes), per_station["mass"],
                          per_station["inertia"], source,
                          lateral_mass=per_station["lateral_mass"])
