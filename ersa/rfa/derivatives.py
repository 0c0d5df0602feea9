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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from ersa.errors import ConfigError
from ersa.io import MAX_INPUT_BYTES, atomic_write_text
from ersa.rfa.notation import (
    COMPLEX_COLUMNS,
    ELEMENTS,
    LATERAL_COLUMNS,
    POLIMI_COLUMNS,
    POLIMI_MAP,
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

MAX_BYTES = MAX_INPUT_BYTES
"""Largest derivative file read: every input file's, 16 MiB (:data:`ersa.io.MAX_INPUT_BYTES`)."""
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
    extrapolation : str or mapping
        Policy outside the data, one of :data:`EXTRAPOLATIONS`; or a mapping
        ``{"default": policy, "notation": "scanlan" | "polimi", NAME: policy, ...}`` with a
        policy per derivative, NAME a Scanlan (``H4``) or PoliMi (``h4``) name: the policy
        then acts on that notation's value (``h4 = "hold"`` holds h4*), ``notation`` sets
        the notation of the default (docs/derivatives.md).
    policies : mapping of str to str
        The per-derivative policies (set from a mapping ``extrapolation``).
    measured : mapping of str to array of bool, shape (n,)
        For a derivative measured on its own grid (empty cells, or another file), the
        points where it was measured; the others hold its own interpolant's values.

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
    policies: Mapping[str, str] = field(default_factory=dict)
    measured: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        k = np.asarray(self.reduced_frequency, dtype=float).ravel()
        if k.size == 0 or not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise ValueError("reduced frequencies must be finite and positive")
        c = np.asarray(self.coefficients, dtype=complex).reshape(k.size, 2, 2)
        default, policies = split_policies(self.extrapolation, self.policies)
        object.__setattr__(self, "extrapolation", default)
        object.__setattr__(self, "policies", policies)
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
        measured = {name: np.asarray(v, dtype=bool).reshape(k.size)[order]
                    for name, v in self.measured.items()}
        if k.size > 1 and np.any(np.diff(k) <= _SAME_K * k[1:]):
            if self.scatter or self.counts is not None or measured:
                raise ValueError("repeated reduced frequencies with scatter already given")
            k, c, lateral, scatter, counts = _average_repeats(k, c, lateral, self.given)
        c, lateral, measured = self._fill_gaps(k, c, lateral, measured)
        for array in (k, c, counts, *lateral.values(), *scatter.values(),
                      *measured.values()):
            array.setflags(write=False)
        object.__setattr__(self, "measured", measured)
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

    def with_extrapolation(self, policy: str | Mapping[str, str]) -> FlutterDerivatives:
        """The same data with another extrapolation policy (a name, or a mapping of
        policies per derivative as for ``extrapolation``)."""
        return replace(self, extrapolation=policy, policies={})

    def resampled(self, reduced_frequency, source: str = "") -> FlutterDerivatives:
        """The same derivatives, in-plane and lateral, interpolated at the reduced
        frequencies k (> 0), with the same extrapolation policies: a dense table for a fit
        that keeps everything the data say (``from_transfer_matrix`` of ``interpolate``
        keeps only the in-plane ones and the default policy).

        Examples
        --------
        >>> fd = FlutterDerivatives.from_scanlan([1.0, 2.0], H1=[-1.0, -0.5], P1=[0.2, 0.1],
        ...                                      extrapolation={"H1": "hold"})
        >>> dense = fd.resampled([0.5, 0.75, 1.0])
        >>> sorted(dense.lateral), dense.policies
        (['P1'], {'H1': 'hold'})
        """
        k = np.asarray(reduced_frequency, dtype=float).ravel()
        values = self._table.evaluate(k) / (k * k)[:, None]
        c = (values[:, 0:8:2] + 1j * values[:, 1:8:2]).reshape(-1, 2, 2)
        lateral = {name: values[:, 8 + i].copy() for i, name in enumerate(self.lateral)}
        return FlutterDerivatives(k, c, source or self.source, given=self.given,
                                  lateral=lateral, extrapolation=self.extrapolation,
                                  policies=self.policies)

    def _fill_gaps(self, k, c, lateral, measured):
        """Values on the whole grid for derivatives measured on a part of it (NaN cells):
        each from its own points, interpolated and extrapolated as the derivative itself."""
        parts = _stack(c, lateral)
        names = IN_PLANE_ORDER + tuple(lateral)
        gaps = ~np.isfinite(parts)
        for j, name in enumerate(names):
            if np.any(gaps[:, j]):
                if name not in measured:
                    measured[name] = ~gaps[:, j]
                if not np.any(measured[name]):
                    raise ValueError(f"derivative {name} has no value")
        if not np.any(gaps):
            return c, lateral, measured
        filler = _Table(k, np.where(gaps, 0.0, parts), names,
                        {n: measured.get(n) for n in names}, self._column_policies(names))
        filled = np.where(gaps, filler.evaluate(k) / (k * k)[:, None], parts)
        c = (filled[:, 0:8:2] + 1j * filled[:, 1:8:2]).reshape(-1, 2, 2)
        lateral = {name: filled[:, 8 + i].copy() for i, name in enumerate(lateral)}
        return c, lateral, measured

    def _column_policies(self, names: tuple[str, ...]) -> list[tuple[str, int, int]]:
        """(policy, power of the notation it acts in, quasi-steady power) per column."""
        from ersa.rfa.notation import POLIMI_MAP, POLIMI_OF

        default_notation = self.policies.get("notation", "scanlan")
        out = []
        for name in names:
            quasi = 1 if name in DAMPING_TERMS else 2
            polimi = POLIMI_OF.get(name)
            power = POLIMI_MAP[polimi][2] if polimi else 0
            if name in self.policies:
                out.append((self.policies[name], 0, quasi))
            elif polimi in self.policies:
                out.append((self.policies[polimi], power, quasi))
            else:
                out.append((self.extrapolation, power if default_notation == "polimi" else 0,
                            quasi))
        return out

    def policy_of(self, name: str) -> str:
        """The extrapolation policy of the Scanlan derivative ``name`` (``"hold"``, or
        ``"hold (polimi)"`` where it acts on the PoliMi value)."""
        policy, power, _ = self._column_policies((name,))[0]
        return policy if not power else f"{policy} (polimi)"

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
    def _table(self) -> _Table:
        """Every derivative as a column of Re/Im c_mn (then the lateral Scanlan values),
        each interpolated on its own points."""
        names = IN_PLANE_ORDER + tuple(self.lateral)
        return _Table(self.reduced_frequency, _stack(self.coefficients, self.lateral), names,
                      {n: self.measured.get(n) for n in names}, self._column_policies(names))

    def _parts(self, k: np.ndarray) -> np.ndarray:
        """Re and Im of Q(k) = k² c(k) (columns Re, Im of c_hh … c_αα) for k ≥ 0, (m, 8)."""
        k = np.asarray(k, dtype=float).ravel()
        if np.any(~(k >= 0)):
            raise ValueError("reduced frequencies must be non-negative numbers")
        return self._table.evaluate(k)[:, :8]

    def lateral_at(self, k: float | np.ndarray) -> dict[str, np.ndarray]:
        """k² X*(k) of every given lateral derivative X (P1* … A6*) at k ≥ 0, interpolated
        and extrapolated by its policy as the in-plane ones are."""
        k = np.atleast_1d(np.asarray(k, dtype=float))
        values = self._table.evaluate(k)
        return {name: values[:, 8 + i] for i, name in enumerate(self.lateral)}

    def transfer3(self, reduced_frequency: float | np.ndarray) -> np.ndarray:
        """Q(k) of the 3 × 3 (h/b, α, p/b) form, shape ``k.shape + (3, 3)``: the in-plane
        and the lateral derivatives (missing ones zero), each interpolated on its own
        points and extrapolated by its own policy, in one evaluation of the table.

        Examples
        --------
        >>> fd = FlutterDerivatives.from_scanlan([0.4, 0.8], H1=[-2.0, -1.0], P1=[1.0, 0.5])
        >>> q = fd.transfer3(np.array([0.3, 0.5]))
        >>> q.shape, bool(np.allclose(q[:, :2, :2], fd.interpolate(np.array([0.3, 0.5]))))
        ((2, 3, 3), True)
        """
        from ersa.rfa.quasisteady import scanlan_to_complex3

        k = np.asarray(reduced_frequency, dtype=float)
        flat = k.ravel()
        if np.any(~(flat >= 0)):
            raise ValueError("reduced frequencies must be non-negative numbers")
        values = self._table.evaluate(flat)  # k² Y of every column
        out = scanlan_to_complex3({name: values[:, 8 + i] for i, name in
                                   enumerate(self.lateral)}, flat.size)
        out[:, :2, :2] = (values[:, 0:8:2] + 1j * values[:, 1:8:2]).reshape(-1, 2, 2)
        return out.reshape(k.shape + (3, 3))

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
        """The PCHIP pieces of ``_table`` as complex c_mn, shape (n−1, 4, 4), where the
        in-plane derivatives share one grid (else none: the general path)."""
        group = self._table.groups[0]
        if list(group.columns[:8]) != list(range(8)):
            return [], np.zeros((0, 4, 4), dtype=complex)
        pieces = group.pieces[..., :8]
        return group.x.tolist(), np.ascontiguousarray(pieces[..., 0::2] + 1j * pieces[..., 1::2])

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
                f"follow the '{self.extrapolation}' extrapolation{self._policy_note()} "
                f"(docs/derivatives.md)")

    def _policy_note(self) -> str:
        """The per-derivative policies and own grids, for :meth:`range_note`."""
        notes = [f"{name}{'*' if name[0].isupper() else '* (PoliMi)'} '{policy}'"
                 for name, policy in self.policies.items() if name != "notation"]
        if self.policies.get("notation") == "polimi":
            notes.insert(0, "on the PoliMi values")
        text = f" ({', '.join(notes)})" if notes else ""
        if self.measured:
            text += (f"; {', '.join(f'{n}*' for n in self.measured)} from the ends of their "
                     f"own points")
        return text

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


IN_PLANE_ORDER = ("H4", "H1", "H3", "H2", "A4", "A1", "A3", "A2")
"""The Scanlan derivative behind each column Re c_hh, Im c_hh, …, Im c_αα."""
DAMPING_TERMS = frozenset({"H1", "H2", "A1", "A2", "H5", "A5", "P1", "P2", "P5"})
"""Derivatives of a rate (ḣ, α̇, ṗ): quasi-steady ∝ V*; the others ∝ V*²."""


def split_policies(extrapolation, policies: Mapping[str, str]
                   ) -> tuple[str, dict[str, str]]:
    """The default policy and the per-derivative ones from ``extrapolation`` (a name, or
    a mapping with ``default``, ``notation`` and derivative names); ValueError names the
    entry that is wrong."""
    from ersa.rfa.notation import POLIMI_COLUMNS

    out = dict(policies)
    if isinstance(extrapolation, Mapping):
        table = dict(extrapolation)
        default = table.pop("default", DEFAULT_EXTRAPOLATION)
        out.update(table)
    else:
        default = extrapolation
    if default not in EXTRAPOLATIONS:
        raise ValueError(f"extrapolation must be one of {', '.join(EXTRAPOLATIONS)}, "
                         f"got {default!r}")
    for name, policy in out.items():
        if name == "notation":
            if policy not in ("scanlan", "polimi"):
                raise ValueError(f"extrapolation notation must be scanlan or polimi, got "
                                 f"{policy!r}")
            continue
        if name not in SCANLAN_ALL and name not in POLIMI_COLUMNS:
            raise ValueError(f"extrapolation: unknown derivative {name!r} (Scanlan H1 … P6 "
                             f"or PoliMi h1 … p6)")
        if policy not in EXTRAPOLATIONS:
            raise ValueError(f"extrapolation of {name} must be one of "
                             f"{', '.join(EXTRAPOLATIONS)}, got {policy!r}")
    return default, out


def _stack(c: np.ndarray, lateral: Mapping[str, np.ndarray]) -> np.ndarray:
    """Columns Re, Im of c_hh … c_αα, then the lateral values, shape (n, 8 + n_lateral)."""
    c = np.asarray(c, dtype=complex).reshape(-1, 4)
    parts = np.stack([c.real, c.imag], axis=-1).reshape(-1, 8)
    return np.column_stack([parts, *lateral.values()]) if lateral else parts


@dataclass(frozen=True, eq=False)
class _Group:
    """Columns measured on one grid: V* ascending, PCHIP pieces (n−1, 4, m), values
    (n, m) and the values next to the two ends (2, m), for the end secants."""

    columns: tuple[int, ...]
    x: np.ndarray
    pieces: np.ndarray
    y: np.ndarray
    slopes: np.ndarray
    policies: tuple[np.ndarray, np.ndarray, np.ndarray]
    """Each column's (policy name, notation power, quasi-steady power), as arrays."""


class _Table:
    """Columns Y_j(V*), each on its own points, evaluated as k² Y_j(k) (Q's parts) with
    the extrapolation policy of each column (docs/derivatives.md).

    A policy acts on a column in a notation: Scanlan's (power p = 0) or PoliMi's, whose
    value is Y V*^−p (p = 1 for the damping terms, 2 for the α-stiffness terms, 0 for the
    displacement terms). ``hold`` keeps that value, ``linear`` continues it along the line
    through its two end points in V*, and ``quasi-steady`` takes Y ∝ V*^q (q = 1 for the
    rate terms, 2 for the others) whatever the notation."""

    def __init__(self, k: np.ndarray, values: np.ndarray, names: tuple[str, ...],
                 masks: Mapping[str, np.ndarray | None], policies) -> None:
        from ersa.numerics import pchip_coefficients  # scipy's PCHIP, without its import

        x_all = (math.pi / np.asarray(k, dtype=float))[::-1]
        y_all = np.asarray(values, dtype=float)[::-1]
        policies = list(policies)
        groups: dict[bytes, list[int]] = {}
        full = np.ones(x_all.size, dtype=bool)
        for j, name in enumerate(names):
            mask = masks.get(name)
            mask = full if mask is None else np.asarray(mask, dtype=bool)[::-1]
            groups.setdefault(mask.tobytes(), []).append(j)
        self.groups: list[_Group] = []
        for key, columns in groups.items():
            mask = np.frombuffer(key, dtype=bool)
            x, y = x_all[mask], y_all[mask][:, columns]
            if x.size == 1:
                pieces, slopes = np.zeros((0, 4, len(columns))), np.zeros((2, len(columns)))
            else:
                # parabolic slopes, limited: exact on quadratics, still never overshooting
                pieces = np.ascontiguousarray(
                    pchip_coefficients(x, y, slopes="parabolic").transpose(1, 0, 2))
                slopes = np.stack([y[1], y[-2]])  # the neighbours of the two ends
            own = tuple(np.array([policies[j][i] for j in columns]) for i in range(3))
            self.groups.append(_Group(tuple(columns), x, pieces, y, slopes, own))
        self.groups.sort(key=lambda g: g.columns[0])
        self.policies = policies
        self.width = len(names)

    def evaluate(self, k: np.ndarray) -> np.ndarray:
        """k² Y_j at k ≥ 0, shape (m, n_columns)."""
        k = np.asarray(k, dtype=float).ravel()
        out = np.empty((k.size, self.width))
        for group in self.groups:
            x, pieces, y, slopes = group.x, group.pieces, group.y, group.slopes
            k_min, k_max = math.pi / x[-1], math.pi / x[0]
            below, above = k < k_min, k > k_max  # V* above, below the data
            inside = ~(below | above)
            cols = list(group.columns)
            if np.any(inside):
                v = math.pi / k[inside]
                if pieces.shape[0]:
                    i = np.clip(np.searchsorted(x, v, side="right") - 1, 0,
                                pieces.shape[0] - 1)
                    d = (v - x[i])[:, None]
                    p = pieces[i]
                    c = ((p[:, 0] * d + p[:, 1]) * d + p[:, 2]) * d + p[:, 3]
                else:
                    c = np.broadcast_to(y[0], (v.size, len(cols)))
                out[np.ix_(inside, cols)] = (k[inside] ** 2)[:, None] * c
            v_next = (x[-2], x[1]) if x.size > 1 else (x[0], x[0])
            for side, end, k_end, next_v, next_y in (
                    (below, -1, k_min, v_next[0], slopes[1]),
                    (above, 0, k_max, v_next[1], slopes[0])):
                if not np.any(side):
                    continue
                y_next = next_y if x.size > 1 else y[end]
                out[np.ix_(side, cols)] = _extrapolate(
                    k[side][:, None], group.policies, (x[end], y[end]), (next_v, y_next),
                    k_end)
        return out


def _extrapolate(k: np.ndarray, policy: tuple[np.ndarray, np.ndarray, np.ndarray],
                 end: tuple[float, np.ndarray], neighbour: tuple[float, np.ndarray],
                 k_end: float) -> np.ndarray:
    """k² Y(k) beyond the data's end point ``end`` = (V*, Y) (``neighbour`` the next point
    inwards, k_end = π/V*_end) by ``policy`` = (name, notation power p, quasi-steady power
    q), written in k so that k = 0 (V* = ∞) is finite wherever the policy's limit is.

    Every argument but V* broadcasts: a group's columns (k of shape (m, 1), the rest per
    column) are extrapolated at once, each by its own policy."""
    name, p, q = policy
    (v_end, y_end), (v_next, y_next) = end, neighbour
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # quasi-steady, Y ∝ V*^q: Re Q held (q = 2), Im Q ∝ k (q = 1)
        quasi = y_end * k_end**q * k ** (2 - q)
        # hold: the notation's value Y V*^−p held
        held = y_end * k_end**p * k ** (2 - p)
        if v_next == v_end:
            linear = held
        else:  # the notation's value Y V*^−p on the line through the two end points
            z_end, z_next = y_end * v_end ** (-p), y_next * v_next ** (-p)
            s = (z_end - z_next) / (v_end - v_next)
            linear = math.pi**p * k ** (2 - p) * (z_end - s * v_end) + s * math.pi ** (
                p + 1) * k ** (1 - p)
        return np.where(name == "quasi-steady", quasi, np.where(name == "hold", held, linear))


def _average_repeats(k: np.ndarray, c: np.ndarray, lateral: dict[str, np.ndarray],
                     given: frozenset[str]):
    """Means, sample standard deviations and counts of rows at the same k (k sorted)."""
    starts = np.flatnonzero(np.r_[True, np.diff(k) > _SAME_K * k[1:]])
    counts = np.diff(np.r_[starts, k.size])
    values = {**complex_to_scanlan(c), **lateral}
    group = np.repeat(np.arange(starts.size), counts)
    means, scatter = {}, {}
    for name, v in values.items():  # empty cells (NaN) count for nothing
        seen = np.isfinite(v)
        n = np.bincount(group, seen, minlength=starts.size)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.bincount(group, np.where(seen, v, 0.0), minlength=starts.size) / n
            squares = np.bincount(group, np.where(seen, v - mean[group], 0.0) ** 2,
                                  minlength=starts.size)
        means[name] = np.where(n > 0, mean, np.nan)
        if name in given or name in lateral:
            scatter[name] = np.where(n > 0, np.sqrt(squares / np.maximum(n - 1, 1)), 0.0)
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


def read_derivatives(path: str | Path | Sequence[str | Path], min_points: int = 1, *,
                     notation: str = "auto",
                     extrapolation: str | Mapping[str, str] = DEFAULT_EXTRAPOLATION
                     ) -> FlutterDerivatives:
    """Read flutter derivatives from a CSV file (or several, one per group of columns); the
    notation is detected from each header.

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
    scatter kept (:class:`FlutterDerivatives`). An empty cell means "not measured here":
    each derivative is interpolated on the points where it was measured, so a table whose
    lift and moment derivatives use one grid of V* and the drag ones another is read as
    published, as one file with empty cells or as one file per group of columns (a
    derivative may not appear in two files).

    Parameters
    ----------
    min_points : int
        Fewest distinct reduced velocities accepted, e.g. the unknowns per element of the
        intended fit.
    notation : {"auto", "scanlan", "polimi", "complex"}
        Force a notation; ``"auto"`` reads the header (and a ``# notation:`` line).
    extrapolation : str or mapping
        Policy outside the data's range, one of :data:`EXTRAPOLATIONS`, or one per
        derivative (see :class:`FlutterDerivatives`).

    Raises
    ------
    ConfigError
        One line naming the file, the row (the file's line number) and the column.
    """
    if notation not in _NOTATIONS:
        raise ValueError(f"notation must be one of {', '.join(_NOTATIONS)}, got {notation!r}")
    paths = [Path(path)] if isinstance(path, str | Path) else [Path(p) for p in path]
    if not paths:
        raise ValueError("no derivative file given")
    files = [_read_file(p, notation) for p in paths]
    owner: dict[str, tuple[str, str]] = {}
    for source, _, _, _, given, header_where in files:
        for name in sorted(given):
            if name in owner:
                raise ConfigError(source, f"{header_where[name]}", f"derivative {name}* is "
                                  f"also given by {owner[name][0]}: give each in one file")
            owner[name] = (source, header_where[name])
    given_all = frozenset(owner)
    k = np.concatenate([f[1] for f in files])
    blocks, lateral_names = [], [n for n in LATERAL_COLUMNS if n in given_all]
    for _source, k_file, c, lateral, given, _ in files:
        if len(files) > 1:  # another file's derivatives are not measured on these rows
            values = {**complex_to_scanlan(c), **lateral}
            values = {n: (values[n] if n in given else np.full(k_file.size, np.nan))
                      for n in (*SCANLAN_COLUMNS, *lateral_names)}
            values = {n: (np.zeros(k_file.size) if n not in given_all else v)
                      for n, v in values.items()}
            c = scanlan_to_complex(values, k_file.size)
            lateral = {n: values[n] for n in lateral_names}
        blocks.append((c, lateral))
    c_all = np.concatenate([b[0] for b in blocks])
    lateral_all = {n: np.concatenate([b[1][n] for b in blocks]) for n in lateral_names}
    sources = " + ".join(f[0] for f in files)
    try:
        result = FlutterDerivatives(k, c_all, sources, given=given_all, lateral=lateral_all,
                                    extrapolation=extrapolation)
    except ValueError as exc:
        raise ConfigError(sources, "", str(exc)) from None
    n = result.k.size
    if n < min_points:
        rows_text = (f"has {n} data rows" if n == k.size else
                     f"has {n} distinct reduced velocities in {k.size} data rows")
        raise ConfigError(sources, "", f"{rows_text}; the fit needs at least {min_points}")
    return result


def _read_file(path: Path, notation: str):
    """One derivative file: (source, k, c (n, 2, 2), lateral values, the given Scanlan
    names, where each was named), NaN where a cell is empty."""
    source = str(path)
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
    for name, raw in zip(names, header[1:], strict=True):
        if np.all(np.isnan(columns[name])):
            raise ConfigError(source, f"row {header_line}, column {raw}", "has no value "
                                                                          "(every cell empty)")
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported per row below
        (k, c), lateral, given = _convert(chosen, k, columns)
    for i, row in enumerate(np.column_stack([c.reshape(-1, 4).view(float),
                                             *lateral.values()])):
        if np.any(np.isinf(row)):
            raise ConfigError(source, f"row {rows[i + 1][0]}", "a derivative overflows on "
                                                               "conversion (value too large)")
    given = frozenset(SCANLAN_COLUMNS) if given is None else given
    where = {}
    for name, raw in zip(names, header[1:], strict=True):
        scanlan = POLIMI_MAP[name][0] if chosen == "polimi" else name
        where[scanlan] = f"row {header_line}, column {raw}"
    for name in given:
        where.setdefault(name, f"row {header_line}")
    return source, k, c, lateral, given, where


def _convert(notation: str, k: np.ndarray, columns: dict[str, np.ndarray]):
    """(k, c), the lateral derivatives and the given names (None: all in-plane ones)."""
    if notation == "complex":
        c = np.empty((k.size, 4), dtype=complex)
        for i, e in enumerate(ELEMENTS):  # parts apart: an empty cell stays in its part
            c.real[:, i], c.imag[:, i] = columns[f"c{e}_re"], columns[f"c{e}_im"]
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
    """The data rows as numbers; an empty derivative cell is NaN (not measured there)."""
    data = np.empty((len(rows), len(header)))
    for i, (number, line) in enumerate(rows):
        cells = [cell.strip().strip('"').strip() for cell in line.split(separator)]
        while len(cells) > len(header) and cells[-1] == "":  # trailing separators
            cells.pop()
        if len(cells) != len(header):
            shown = len(_cells(line, separator))
            raise ConfigError(source, f"row {number}",
                              f"has {shown} values, expected {len(header)}")
        for j, cell in enumerate(cells):
            if cell == "" and j > 0:
                data[i, j] = math.nan
                continue
            value = _number(cell, separator)
            if not math.isfinite(value):
                raise ConfigError(source, f"row {number}, column {header[j]}",
                                  f"must be a finite number, got {cell!r}")
            data[i, j] = value
        if data[i, 0] <= 0:
            raise ConfigError(source, f"row {number}, column {header[0]}",
                              f"must be positive, got {cells[0]}")
        if np.all(np.isnan(data[i, 1:])):
            raise ConfigError(source, f"row {number}", "has no derivative value")
    return data
