"""Flutter derivatives: the table a user measured, read, averaged and interpolated.

Eq. (14): (−A_L b, M_L) = πρv²b² Q(k) x with Q(k) = k² c(k), x = (h/b, α), k = ωb/v.
Eqs. (16)–(17) relate c_mn to Scanlan's H_j*, A_j* (which use K = Bω/v = 2k); the
notations and their conversions are in :mod:`ersa.rfa.notation` and docs/derivatives.md.

Between the measured points the derivatives are interpolated by a shape-preserving
Hermite cubic (parabolic slopes, Hyman-limited) in the reduced velocity
V* = U/(fB) = π/k, which never leaves the range of the two neighbouring points; outside
the data one documented extrapolation policy applies (:data:`EXTRAPOLATIONS`).
"""

from __future__ import annotations

import bisect
import csv
import io
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from ersa.errors import ConfigError
from ersa.io import atomic_write_text
from ersa.rfa.notation import (
    COMPLEX_COLUMNS,
    ELEMENTS,
    LATERAL_COLUMNS,
    POLIMI_COLUMNS,
    SCANLAN_ALL,
    SCANLAN_COLUMNS,
    abscissa_kind,
    complex_to_scanlan,
    derivative_name,
    polimi_to_scanlan,
    reduced_frequency_from,
    scanlan_to_complex,
    scanlan_to_polimi,
)

__all__ = ["COMPLEX_COLUMNS", "DEFAULT_EXTRAPOLATION", "ELEMENTS", "EXTRAPOLATIONS",
           "FlutterDerivatives", "LATERAL_COLUMNS", "SCANLAN_COLUMNS", "check_convention",
           "read_derivatives", "unknowns_per_element"]

EXTRAPOLATIONS = ("hold", "linear", "quasi-steady")
"""Policies outside the data's range of reduced velocity (docs/derivatives.md):

* ``hold``: every c_mn (equally every Scanlan derivative) keeps its value at the nearest
  end of the data;
* ``linear``: every derivative continues along the straight line through its two end
  points, in V*;
* ``quasi-steady``: on both sides the derivatives follow their quasi-steady forms
  H1*, H2*, A1*, A2* ∝ V* and H3*, H4*, A3*, A4* ∝ V*², anchored at the nearest end of
  the data (so Re Q(k) is held and Im Q(k) ∝ k). Above the data (K → 0) Q(0) is then the
  static stiffness; below it (V* → 0, low wind) the damping derivatives fall linearly
  and the stiffness ones quadratically to zero with V*, so the self-excited damping
  (∝ U) and stiffness (∝ U²) vanish with the wind.
"""
DEFAULT_EXTRAPOLATION = "quasi-steady"
"""ersa's default: the only policy that keeps the aerodynamic stiffness at high wind
speed (``hold`` makes Q = k² c → 0 as k → 0, which removes static divergence)."""

MAX_BYTES = 5_000_000
"""Largest derivative file read (5 MB)."""
MAX_ROWS = 20_000
"""Most data rows in a derivative file."""
K_LIMITS = (1e-6, 1e3)
"""Reduced frequencies k = bω/U accepted from a file (V* = π/k from 3e6 down to 0.003)."""
_SAME_K = 1e-9  # relative difference under which two rows are the same reduced velocity
_NOTATIONS = ("auto", "complex", "scanlan", "polimi")


@dataclass(frozen=True, eq=False)
class FlutterDerivatives:
    """Complex flutter derivatives c(k) at reduced frequencies k = ωb/v.

    Parameters
    ----------
    reduced_frequency : array_like, shape (n,)
        k, positive; sorted ascending on construction. Rows at the same k (repeated
        measurements) are averaged, and their scatter is kept in ``scatter``.
    coefficients : array_like, shape (n, 2, 2), complex
        c_mn(k) of Eq. (14), rows and columns ordered (h, α).
    source : str
        Where the values came from, for messages.
    given : frozenset of str
        Scanlan names (``H1`` … ``A6``, ``P1`` … ``P6``) of the derivatives the data gave;
        the others are zero.
    lateral : mapping of str to array, shape (n,)
        The lateral derivatives given (``P1``–``P6``, ``H5``, ``H6``, ``A5``, ``A6``): kept
        for a lateral degree of freedom, unused by the 2-DOF analyses.
    scatter : mapping of str to array, shape (n,)
        Sample standard deviation (ddof = 1) of every given Scanlan derivative over the
        repeated rows of each point; 0 where a point was measured once.
    counts : array of int, shape (n,)
        Rows averaged into each point (1 without repeats).
    extrapolation : str
        Policy outside the data, one of :data:`EXTRAPOLATIONS`.

    Examples
    --------
    >>> import numpy as np
    >>> fd = FlutterDerivatives([0.5], np.ones((1, 2, 2)))
    >>> fd.transfer_matrix()[0, 0, 0]  # Q = k² c
    np.complex128(0.25+0j)
    """

    reduced_frequency: np.ndarray
    coefficients: np.ndarray
    source: str = field(default="", compare=False)
    given: frozenset[str] = frozenset(SCANLAN_COLUMNS)
    lateral: Mapping[str, np.ndarray] = field(default_factory=dict)
    scatter: Mapping[str, np.ndarray] = field(default_factory=dict)
    counts: np.ndarray | None = None
    extrapolation: str = DEFAULT_EXTRAPOLATION

    def __post_init__(self) -> None:
        k = np.asarray(self.reduced_frequency, dtype=float).ravel()
        if k.size == 0 or not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise ValueError("reduced frequencies must be finite and positive")
        c = np.asarray(self.coefficients, dtype=complex).reshape(k.size, 2, 2)
        if self.extrapolation not in EXTRAPOLATIONS:
            raise ValueError(f"extrapolation must be one of {', '.join(EXTRAPOLATIONS)}, "
                             f"got {self.extrapolation!r}")
        unknown = (set(self.given) - set(SCANLAN_ALL)) | (set(self.lateral) -
                                                         set(LATERAL_COLUMNS))
        if unknown:
            raise ValueError(f"unknown or not lateral derivative names {sorted(unknown)}")
        lateral = {name: np.asarray(v, dtype=float).reshape(k.size)
                   for name, v in self.lateral.items()}
        order = np.argsort(k, kind="stable")
        k, c = k[order], c[order]
        lateral = {name: v[order] for name, v in lateral.items()}
        counts = (np.ones(k.size, dtype=int) if self.counts is None else
                  np.asarray(self.counts, dtype=int).reshape(k.size)[order])
        scatter = {name: np.asarray(v, dtype=float).reshape(k.size)[order]
                   for name, v in self.scatter.items()}
        if k.size > 1 and np.any(np.diff(k) <= _SAME_K * k[1:]):
            if self.scatter or self.counts is not None:
                raise ValueError("repeated reduced frequencies with scatter already given")
            k, c, lateral, scatter, counts = _average_repeats(k, c, lateral, self.given)
        for array in (k, c, counts, *lateral.values(), *scatter.values()):
            array.setflags(write=False)
        object.__setattr__(self, "reduced_frequency", k)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "given", frozenset(self.given) | frozenset(lateral))
        object.__setattr__(self, "lateral", lateral)
        object.__setattr__(self, "scatter", scatter)
        object.__setattr__(self, "counts", counts)

    # ------------------------------------------------------------------ the table
    @property
    def k(self) -> np.ndarray:
        return self.reduced_frequency

    @property
    def k_min(self) -> float:
        """Lowest reduced frequency of the data (highest V*)."""
        return float(self.reduced_frequency[0])

    @property
    def k_max(self) -> float:
        """Highest reduced frequency of the data (lowest V*)."""
        return float(self.reduced_frequency[-1])

    @property
    def reduced_velocity(self) -> np.ndarray:
        """V* = U/(fB) = π/k, the paper's v_red of Fig. 3 (descending with k)."""
        return math.pi / self.reduced_frequency

    @property
    def unused(self) -> tuple[str, ...]:
        """The given lateral derivatives, which the 2-DOF analyses do not use."""
        return tuple(name for name in LATERAL_COLUMNS if name in self.lateral)

    def unused_note(self) -> str | None:
        """One line naming the given lateral derivatives, which the analyses ignore."""
        if not self.unused:
            return None
        names = ", ".join(f"{name}*" for name in self.unused)
        return (f"{self.source or 'derivatives'}: {names} kept but unused: ersa's deck has "
                f"no lateral degree of freedom yet")

    def transfer_matrix(self) -> np.ndarray:
        """Q(k) = k² c(k) at the data's points, shape (n, 2, 2)."""
        return self.reduced_frequency[:, None, None] ** 2 * self.coefficients

    def with_extrapolation(self, policy: str) -> FlutterDerivatives:
        """The same data with another extrapolation policy."""
        return replace(self, extrapolation=policy)

    # ------------------------------------------------------------------ notations
    @classmethod
    def from_transfer_matrix(cls, reduced_frequency, transfer, source: str = "",
                             **options) -> FlutterDerivatives:
        """From Q(k) samples, e.g. an RFA's ``evaluate`` (k must be positive)."""
        k = np.asarray(reduced_frequency, dtype=float)
        return cls(k, np.asarray(transfer) / k[:, None, None] ** 2, source, **options)

    @classmethod
    def from_scanlan(cls, K, source: str = "", extrapolation: str = DEFAULT_EXTRAPOLATION,
                     **derivatives) -> FlutterDerivatives:
        """From any of Scanlan's 18 derivatives at K = Bω/v = 2k, by Eqs. (16)–(17).

        Names are ``H1`` … ``A6``, ``P1`` … ``P6`` (any case, a trailing ``*`` allowed);
        missing ones are zero.

        Examples
        --------
        >>> fd = FlutterDerivatives.from_scanlan([1.0], H1=[-1.0], P1=[0.2])
        >>> fd.k[0], sorted(fd.given), fd.unused
        (np.float64(0.5), ['H1', 'P1'], ('P1',))
        """
        K = np.asarray(K, dtype=float).ravel()
        values: dict[str, np.ndarray] = {}
        for raw, v in derivatives.items():
            name = derivative_name(raw, "scanlan")
            if name is None:
                raise TypeError(f"unknown Scanlan derivative {raw!r}")
            values[name] = np.asarray(v, dtype=float).reshape(K.size)
        lateral = {name: v for name, v in values.items() if name in LATERAL_COLUMNS}
        return cls(K / 2.0, scanlan_to_complex(values, K.size), source,
                   given=frozenset(values), lateral=lateral, extrapolation=extrapolation)

    @classmethod
    def from_polimi(cls, K, source: str = "", extrapolation: str = DEFAULT_EXTRAPOLATION,
                    **derivatives) -> FlutterDerivatives:
        """From the Politecnico di Milano h1*–h4*, a1*–a4* at K = Bω/v (missing: zero)."""
        K = np.asarray(K, dtype=float).ravel()
        values = {}
        for raw, v in derivatives.items():
            name = derivative_name(raw, "polimi")
            if name is None:
                raise TypeError(f"unknown Politecnico di Milano derivative {raw!r}")
            values[name] = np.asarray(v, dtype=float).reshape(K.size)
        return cls.from_scanlan(K, source, extrapolation, **polimi_to_scanlan(K, values))

    def to_scanlan(self) -> dict[str, np.ndarray]:
        """Scanlan's derivatives, keyed ``K``, ``H1`` … ``A4`` (inverse of Eqs. 16–17)."""
        return {"K": 2.0 * self.reduced_frequency, **complex_to_scanlan(self.coefficients)}

    def to_polimi(self) -> dict[str, np.ndarray]:
        """The Politecnico di Milano derivatives, keyed ``K``, ``h1`` … ``a4``."""
        K = 2.0 * self.reduced_frequency
        values = {**complex_to_scanlan(self.coefficients), **self.lateral}
        return {"K": K, **scanlan_to_polimi(K, values)}

    # ------------------------------------------------------------------ interpolation
    @cached_property
    def _table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Breakpoints V* (ascending), PCHIP pieces (n−1, 4, 8), values (n, 8) and the
        secant slopes of the two ends (2, 8); the 8 columns are Re, Im of c_hh … c_αα."""
        x = self.reduced_velocity[::-1].copy()
        y = np.stack([self.coefficients.real, self.coefficients.imag], axis=-1)
        y = y.reshape(-1, 8)[::-1].copy()
        if x.size == 1:
            return x, np.zeros((0, 4, 8)), y, np.zeros((2, 8))
        from ersa.numerics import pchip_coefficients  # scipy's PCHIP, without its import

        # parabolic slopes, limited: exact on quadratics, still never overshooting
        pieces = pchip_coefficients(x, y, slopes="parabolic")
        pieces = np.ascontiguousarray(pieces.transpose(1, 0, 2))
        slopes = np.stack([(y[1] - y[0]) / (x[1] - x[0]), (y[-1] - y[-2]) / (x[-1] - x[-2])])
        return x, pieces, y, slopes

    def _parts(self, k: np.ndarray) -> np.ndarray:
        """Re and Im of Q(k) = k² c(k) (columns as in ``_table``) for k ≥ 0, shape (m, 8)."""
        x, pieces, y, slopes = self._table
        k = np.asarray(k, dtype=float).ravel()
        if np.any(~(k >= 0)):
            raise ValueError("reduced frequencies must be non-negative numbers")
        out = np.empty((k.size, 8))
        k2 = (k * k)[:, None]
        below = k < self.k_min  # V* above the data
        above = k > self.k_max  # V* below the data
        inside = ~(below | above)
        if np.any(inside):
            v = math.pi / k[inside]
            if pieces.shape[0]:
                i = np.clip(np.searchsorted(x, v, side="right") - 1, 0, pieces.shape[0] - 1)
                d = (v - x[i])[:, None]
                p = pieces[i]
                c = ((p[:, 0] * d + p[:, 1]) * d + p[:, 2]) * d + p[:, 3]
            else:
                c = np.broadcast_to(y[0], (v.size, 8))
            out[inside] = k2[inside] * c
        policy = self.extrapolation
        if np.any(below):
            kb = k[below][:, None]
            end = y[-1]
            if policy == "quasi-steady":
                q = _quasi_steady(kb, self.k_min, end)
            elif policy == "linear":  # k²(c_end + s (π/k − V*_end)), written without 1/k
                q = kb**2 * (end - slopes[1] * x[-1]) + math.pi * kb * slopes[1]
            else:
                q = kb**2 * end
            out[below] = q
        if np.any(above):
            ka = k[above][:, None]
            first = y[0]
            if policy == "quasi-steady":
                out[above] = _quasi_steady(ka, self.k_max, first)
            else:
                if policy == "linear":
                    first = first + slopes[0] * (math.pi / ka - x[0])
                out[above] = ka**2 * first
        return out

    def transfer(self, k: float) -> np.ndarray:
        """Q(k) = k² c(k), shape (2, 2), interpolated or extrapolated (k ≥ 0).

        Examples
        --------
        >>> fd = FlutterDerivatives.from_scanlan([0.4, 0.8], H1=[-2.0, -1.0])
        >>> q = fd.transfer(0.3)  # k = 0.3 lies between K/2 = 0.2 and 0.4
        >>> bool(-2.0 < q[0, 0].imag / 0.3**2 * math.pi / 2 < -1.0)
        True
        """
        k = float(k)
        breaks, pieces = self._complex_pieces
        if pieces.shape[0] and breaks[0] <= math.pi / max(k, 1e-300) <= breaks[-1]:
            # the fast path of the p-k loops: one complex cubic piece, four elements
            v = math.pi / k
            i = min(max(bisect.bisect_right(breaks, v) - 1, 0), pieces.shape[0] - 1)
            d = v - breaks[i]
            p = pieces[i]
            return (k * k * (((p[0] * d + p[1]) * d + p[2]) * d + p[3])).reshape(2, 2)
        parts = self._parts(np.array([k]))[0]
        return (parts[0::2] + 1j * parts[1::2]).reshape(2, 2)

    @cached_property
    def _complex_pieces(self) -> tuple[list[float], np.ndarray]:
        """The PCHIP pieces of ``_table`` as complex c_mn, shape (n−1, 4, 4)."""
        x, pieces, _, _ = self._table
        return x.tolist(), np.ascontiguousarray(pieces[..., 0::2] + 1j * pieces[..., 1::2])

    def interpolate(self, reduced_frequency: float | np.ndarray) -> np.ndarray:
        """Q(k) = k² c(k), shape ``k.shape + (2, 2)``, as :meth:`transfer` at every k."""
        k = np.asarray(reduced_frequency, dtype=float)
        parts = self._parts(k)
        return (parts[:, 0::2] + 1j * parts[:, 1::2]).reshape(k.shape + (2, 2))

    def coefficients_at(self, reduced_frequency: float | np.ndarray) -> np.ndarray:
        """c(k) = Q(k)/k², shape ``k.shape + (2, 2)`` (k > 0)."""
        k = np.asarray(reduced_frequency, dtype=float)
        return self.interpolate(k) / (k[..., None, None] ** 2)

    def spline(self) -> Callable[[np.ndarray], np.ndarray]:
        """c(k) as a callable k → shape ``k.shape + (4,)``, for callers of the former
        cubic-spline API: now the shape-preserving interpolant of :meth:`transfer`."""
        def c(reduced_frequency: np.ndarray) -> np.ndarray:
            k = np.asarray(reduced_frequency, dtype=float)
            return self.coefficients_at(k).reshape(k.shape + (4,))
        return c

    def contains(self, k: float) -> bool:
        """Whether k lies within the data's range of reduced frequency."""
        return self.k_min * (1 - 1e-9) <= float(k) <= self.k_max * (1 + 1e-9)

    def range_note(self, k_used_min: float, k_used_max: float) -> str | None:
        """One line for an analysis that used Q(k) over [k_used_min, k_used_max]: which
        part lay outside the data and which policy supplied it; None if all inside."""
        lo, hi = sorted((float(k_used_min), float(k_used_max)))
        if self.contains(lo) and self.contains(hi):
            return None
        sides = []
        if hi > self.k_max * (1 + 1e-9):
            sides.append(f"down to V* = {math.pi / hi:.3g}")
        if lo < self.k_min * (1 - 1e-9):
            sides.append(f"up to V* = {math.pi / lo:.3g}" if lo > 0 else "up to V* = ∞")
        v_lo, v_hi = math.pi / self.k_max, math.pi / self.k_min
        return (f"{self.source or 'derivatives'}: the analysis reached "
                f"{' and '.join(sides)}, outside the data's V* = U/(fB) = {v_lo:.3g}–"
                f"{v_hi:.3g} (k = {self.k_min:.3g}–{self.k_max:.3g}); there the derivatives "
                f"follow the '{self.extrapolation}' extrapolation (docs/derivatives.md)")

    # ------------------------------------------------------------------ output
    def to_csv(self, path: str | Path | None = None, notation: str = "complex",
               comment: str = "") -> str:
        """CSV in the complex (``k,chh_re,…``), Scanlan (``K,H1,…``, with the given lateral
        derivatives) or Politecnico di Milano (``K,h1,…``) notation."""
        buffer = io.StringIO()
        for line in comment.splitlines():
            buffer.write(f"# {line}\n")
        writer = csv.writer(buffer, lineterminator="\n")
        if notation == "complex":
            header = ("k",) + COMPLEX_COLUMNS
            table = [self.reduced_frequency] + [
                part(self.coefficients.reshape(-1, 4)[:, i])
                for i in range(4) for part in (np.real, np.imag)]
        elif notation in ("scanlan", "polimi"):
            values = self.to_scanlan() if notation == "scanlan" else self.to_polimi()
            if notation == "scanlan":
                values.update(self.lateral)
            else:
                buffer.write("# notation: polimi\n")
            header = tuple(values)
            table = list(values.values())
        else:
            raise ValueError(f"notation must be complex, scanlan or polimi, got {notation!r}")
        writer.writerow(header)
        for row in zip(*table, strict=True):
            writer.writerow([f"{v:.17g}" for v in row])
        text = buffer.getvalue()
        if path is not None:
            atomic_write_text(path, text)
        return text


def _quasi_steady(k: np.ndarray, k_end: float, row: np.ndarray) -> np.ndarray:
    """Q(k) beyond the data in the quasi-steady form through the end row ``row`` (c_mn's
    Re, Im at k_end, the columns of ``_table``), shape (m, 8).

    Quasi-steady forces are Q(k) = A0 + ik A1 (:mod:`ersa.rfa.quasisteady`): Re Q is
    held at its end value and Im Q grows as k, i.e. K H1*, K H2*, K A1*, K A2* and
    K² H3*, K² H4*, K² A3*, K² A4* keep the end row's values. The same form serves both
    sides: towards K → 0 (above the data's V*) it is the static limit, towards K → ∞
    (below it, low wind) the damping derivatives fall as V* and the stiffness ones as V*²,
    so that every self-excited force vanishes with the wind (docs/derivatives.md).
    """
    q = np.empty((k.shape[0], 8))
    q[:, 0::2] = k_end**2 * row[0::2]
    q[:, 1::2] = k * k_end * row[1::2]
    return q


def _average_repeats(k: np.ndarray, c: np.ndarray, lateral: dict[str, np.ndarray],
                     given: frozenset[str]):
    """Means, sample standard deviations and counts of rows at the same k (k sorted)."""
    starts = np.flatnonzero(np.r_[True, np.diff(k) > _SAME_K * k[1:]])
    counts = np.diff(np.r_[starts, k.size])
    values = {**complex_to_scanlan(c), **lateral}
    group = np.repeat(np.arange(starts.size), counts)
    means, scatter = {}, {}
    for name, v in values.items():
        mean = np.bincount(group, v) / counts
        squares = np.bincount(group, (v - mean[group]) ** 2)
        means[name] = mean
        if name in given or name in lateral:
            scatter[name] = np.sqrt(squares / np.maximum(counts - 1, 1))
    k_mean = np.bincount(group, k) / counts
    c_mean = scanlan_to_complex(means, starts.size)
    lateral_mean = {name: means[name] for name in lateral}
    return k_mean, c_mean, lateral_mean, scatter, counts


def unknowns_per_element(method: str, lags: int) -> int:
    """Real unknowns of one element's fit (A0, A1, A2 and the lag couplings)."""
    return 3 + int(lags)


# --------------------------------------------------------------------------- convention
_PLATE_SIGNS = (("H1", -1.0), ("H3", -1.0), ("A2", -1.0), ("A3", 1.0))
"""Signs of Theodorsen's plate that every k shares and decks share at low V*."""
_FLIP_HINTS = {
    frozenset({"H1", "H3"}): "lift of the opposite sign (lift positive downward?)",
    frozenset({"A2", "A3"}): "moment of the opposite sign",
    frozenset({"H3"}): "heave and lift positive upward, or rotation and moment positive "
                       "nose-down",
    frozenset({"H1", "H3", "A2"}): "the Politecnico di Milano notation read as Scanlan's "
                                   "(declare '# notation: polimi')",
    frozenset({"H1", "H3", "A2", "A3"}): "forces of the opposite sign",
}


def check_convention(derivatives: FlutterDerivatives) -> list[str]:
    """Warnings where the data's signs differ from Theodorsen's plate at low V*.

    At the lowest third of the data's reduced velocities (V* = U/(fB)), Scanlan's standard
    signs give H1* < 0, H3* < 0, A2* < 0 and A3* > 0 for the flat plate at every K, and so
    for most decks there. A derivative whose sign differs at most of those points is named,
    with the convention mix-up its pattern suggests (docs/derivatives.md).

    Examples
    --------
    >>> from ersa.rfa.theodorsen import flat_plate_derivatives
    >>> check_convention(flat_plate_derivatives())
    []
    >>> scanlan = flat_plate_derivatives().to_scanlan()
    >>> scanlan["A2"] = -scanlan["A2"]
    >>> len(check_convention(FlutterDerivatives.from_scanlan(**scanlan)))
    1
    """
    n = derivatives.k.size
    low = slice(n - max(1, math.ceil(n / 3)), n)  # highest k = lowest V*
    values = complex_to_scanlan(derivatives.coefficients)
    flipped = []
    for name, sign in _PLATE_SIGNS:
        if name not in derivatives.given:
            continue
        v = values[name][low]
        if np.count_nonzero(sign * v < 0) > v.size / 2:
            flipped.append(name)
    if not flipped:
        return []
    v_lo, v_hi = derivatives.reduced_velocity[low][[-1, 0]]
    plate = {"H1": "< 0", "H3": "< 0", "A2": "< 0", "A3": "> 0"}
    where = f"V* = {v_lo:.3g}" if v_lo == v_hi else f"V* = {v_lo:.3g}–{v_hi:.3g}"
    names = ", ".join(f"{name}* {'>' if plate[name] == '< 0' else '<'} 0" for name in flipped)
    hint = _FLIP_HINTS.get(frozenset(flipped))
    return [f"{derivatives.source or 'derivatives'}: {names} at the lowest reduced velocities "
            f"({where}), where Theodorsen's plate has "
            f"{', '.join(f'{name}* {plate[name]}' for name in flipped)}: ersa assumes Scanlan's "
            f"standard signs" + (f"; this pattern suggests {hint}" if hint else "")
            + " (docs/derivatives.md)"]


# --------------------------------------------------------------------------- reading
_DIRECTIVE = re.compile(r"^#\s*notation\s*[:=]\s*([A-Za-z_-]+)\s*$", re.IGNORECASE)
_DECIMAL_COMMA = re.compile(r"^[+-]?\d*,\d+([eE][+-]?\d+)?$|^[+-]?\d+,\d*([eE][+-]?\d+)?$")


def _text(path: Path) -> str:
    from ersa.io import read_bytes  # regular files only, at most MAX_BYTES, never blocking

    source = str(path)
    raw = read_bytes(path, MAX_BYTES)
    if b"\x00" in raw:
        line = raw[:raw.index(b"\x00")].count(b"\n") + 1
        raise ConfigError(source, f"row {line}", "holds NUL bytes: not a text file (save "
                                                 "UTF-16 tables as UTF-8)")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("cp1252", errors="replace")  # e.g. 'ö' in a comment from Excel


def _cells(line: str, separator: str) -> list[str]:
    cells = [cell.strip().strip('"').strip() for cell in line.split(separator)]
    while len(cells) > 1 and cells[-1] == "":  # spreadsheets add trailing separators
        cells.pop()
    return cells


def read_derivatives(path: str | Path, min_points: int = 1, *, notation: str = "auto",
                     extrapolation: str = DEFAULT_EXTRAPOLATION) -> FlutterDerivatives:
    """Read flutter derivatives from a CSV file; the notation is detected from the header.

    The first column is the reduced frequency ``k`` = bω/U, ``K`` = Bω/U = 2k, or the
    reduced velocity ``V*`` (also ``v_red`` or ``U/(fB)``) = U/(fB) = π/k. The others are

    * Scanlan's derivatives, any subset of ``H1`` … ``H6``, ``A1`` … ``A6``,
      ``P1`` … ``P6`` (any case, with or without ``*``; missing ones are zero);
    * the Politecnico di Milano ``h1`` … ``h4``, ``a1`` … ``a4``, when a comment line
      ``# notation: polimi`` precedes the header (or ``notation="polimi"``);
    * the complex ``chh_re, chh_im, cha_re, cha_im, cah_re, cah_im, caa_re, caa_im``.

    Cells are separated by commas or semicolons (then a decimal comma is accepted), or
    tabs; ``#``
    starts a comment anywhere. Rows at the same reduced velocity are averaged and their
    scatter kept (:class:`FlutterDerivatives`).

    Parameters
    ----------
    min_points : int
        Fewest distinct reduced velocities accepted, e.g. the unknowns per element of the
        intended fit.
    notation : {"auto", "scanlan", "polimi", "complex"}
        Force a notation; ``"auto"`` reads the header (and a ``# notation:`` line).
    extrapolation : str
        Policy outside the data's range, one of :data:`EXTRAPOLATIONS`.

    Raises
    ------
    ConfigError
        One line naming the file, the row (the file's line number) and the column.
    """
    path = Path(path)
    source = str(path)
    if notation not in _NOTATIONS:
        raise ValueError(f"notation must be one of {', '.join(_NOTATIONS)}, got {notation!r}")
    text = _text(path)
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    declared = None
    rows: list[tuple[int, str]] = []
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        directive = _DIRECTIVE.match(stripped)
        if directive and not rows:
            declared = directive.group(1).lower()
            if declared not in _NOTATIONS[1:]:
                raise ConfigError(source, f"row {number}", f"unknown notation {declared!r}; "
                                  f"use {', '.join(_NOTATIONS[1:])}")
            continue
        content = line.split("#", 1)[0].strip()
        if content:
            rows.append((number, content))
            if len(rows) > MAX_ROWS + 1:
                raise ConfigError(source, f"row {number}", f"more than {MAX_ROWS} data rows")
    if not rows:
        raise ConfigError(source, "", "no header and no data")
    if declared and notation != "auto" and declared != notation:
        raise ConfigError(source, "", f"declares notation {declared!r} but {notation!r} was "
                                      f"asked for")
    notation = declared or notation
    header_line, header_text = rows[0]
    separator = next((s for s in ";," if s in header_text), "\t" if "\t" in header_text else ",")
    header = _cells(header_text, separator)
    kind = abscissa_kind(header[0])
    where = f"row {header_line}, column {header[0] or 1}"
    if kind is None:
        problem = f"first column must be k, K, V*, v_red or U/(fB), got {header[0]!r}"
        if "/" in header[0] and header[0].rstrip(")").endswith("b"):
            problem += " (V* = U/(fB) uses the full width B)"
        elif len(header) == 1 and len(header[0].split()) > 1:
            problem += " (separate the columns by commas or semicolons)"
        raise ConfigError(source, where, problem)
    names = _column_names(source, header_line, header, notation)
    chosen = ("complex" if names[0] in COMPLEX_COLUMNS else
              "polimi" if names[0] in POLIMI_COLUMNS else "scanlan")
    if chosen == "complex" and set(names) != set(COMPLEX_COLUMNS):
        missing = [c for c in COMPLEX_COLUMNS if c not in names]
        raise ConfigError(source, f"row {header_line}",
                          f"header must be k,{','.join(COMPLEX_COLUMNS)} (the complex notation "
                          f"needs all eight columns; missing {', '.join(missing)})")
    data = _read_rows(source, rows[1:], header, separator)
    if data.shape[0] == 0:
        raise ConfigError(source, "", "has a header but no data rows")
    k = reduced_frequency_from(kind, data[:, 0])
    for i, value in enumerate(k):
        if not K_LIMITS[0] <= value <= K_LIMITS[1]:
            raise ConfigError(source, f"row {rows[i + 1][0]}, column {header[0]}",
                              f"gives k = {value:.3g}, outside {K_LIMITS[0]:g} … "
                              f"{K_LIMITS[1]:g} (V* = U/(fB) from {math.pi / K_LIMITS[1]:.3g} "
                              f"to {math.pi / K_LIMITS[0]:.3g})")
    columns = dict(zip(names, data[:, 1:].T, strict=True))
    options = {"source": source, "extrapolation": extrapolation}
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported per row below
        fd_args, lateral, given = _convert(chosen, k, columns)
    if given is not None:
        options["given"] = given
        options["lateral"] = lateral
    for i, row in enumerate(np.column_stack([fd_args[1].reshape(-1, 4).view(float),
                                             *lateral.values()])):
        if not np.all(np.isfinite(row)):
            raise ConfigError(source, f"row {rows[i + 1][0]}", "a derivative overflows on "
                                                               "conversion (value too large)")
    result = FlutterDerivatives(*fd_args, **options)
    n = result.k.size
    if n < min_points:
        rows_text = (f"has {n} data rows" if n == data.shape[0] else
                     f"has {n} distinct reduced velocities in {data.shape[0]} data rows")
        raise ConfigError(source, "", f"{rows_text}; the fit needs at least {min_points}")
    return result


def _convert(notation: str, k: np.ndarray, columns: dict[str, np.ndarray]):
    """(k, c), the lateral derivatives and the given names (None: all in-plane ones)."""
    if notation == "complex":
        c = np.stack([columns[f"c{e}_re"] + 1j * columns[f"c{e}_im"] for e in ELEMENTS], axis=1)
        return (k, c.reshape(-1, 2, 2)), {}, None
    if notation == "polimi":
        columns = polimi_to_scanlan(2.0 * k, columns)
    lateral = {name: v for name, v in columns.items() if name in LATERAL_COLUMNS}
    return (k, scanlan_to_complex(columns, k.size)), lateral, frozenset(columns)


def _column_names(source: str, line: int, header: list[str], notation: str) -> list[str]:
    """Canonical names of the derivative columns, checked for unknown, repeated and mixed
    notations."""
    if len(header) < 2:
        raise ConfigError(source, f"row {line}", "no derivative columns after the first")
    names: list[str] = []
    for raw in header[1:]:
        candidates = ([notation] if notation != "auto" else ["complex", "scanlan"])
        name = next((n for n in (derivative_name(raw, c) for c in candidates) if n), None)
        if name is None:
            expected = {"complex": "chh_re … caa_im",
                        "polimi": "h1* … h6*, a1* … a6*, p1* … p6*",
                        "scanlan": "H1* … H6*, A1* … A6*, P1* … P6*"}
            wanted = "; ".join(expected[c] for c in candidates)
            raise ConfigError(source, f"row {line}, column {raw or len(names) + 2}",
                              f"unknown column {raw!r}; expected {wanted}"
                              + ("" if notation != "auto" else
                                 " (or h1* … a4* after a '# notation: polimi' line)"))
        if name in names:
            raise ConfigError(source, f"row {line}, column {raw}", "repeats a column")
        names.append(name)
    if len({n in COMPLEX_COLUMNS for n in names}) > 1:
        raise ConfigError(source, f"row {line}", "mixes the complex and Scanlan notations")
    return names


def _number(cell: str, separator: str) -> float:
    if separator == ";" and _DECIMAL_COMMA.match(cell):
        cell = cell.replace(",", ".")
    try:
        return float(cell)
    except ValueError:
        return math.nan


def _read_rows(source: str, rows: list[tuple[int, str]], header: list[str], separator: str
               ) -> np.ndarray:
    data = np.empty((len(rows), len(header)))
    for i, (number, line) in enumerate(rows):
        cells = _cells(line, separator)
        if len(cells) != len(header):
            raise ConfigError(source, f"row {number}",
                              f"has {len(cells)} values, expected {len(header)}")
        for j, cell in enumerate(cells):
            value = _number(cell, separator)
            if not math.isfinite(value):
                raise ConfigError(source, f"row {number}, column {header[j]}",
                                  f"must be a finite number, got {cell!r}")
            data[i, j] = value
        if data[i, 0] <= 0:
            raise ConfigError(source, f"row {number}, column {header[0]}",
                              f"must be positive, got {cells[0]}")
    return data
