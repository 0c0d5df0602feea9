"""Notations of flutter derivatives and the conversions between them (docs/derivatives.md).

Three notations of the same motion-induced forces on a deck of width B = 2b:

* complex (Starossek, the paper's Eq. 14): c_mn(k), Q = k² c, k = bω/U;
* Scanlan's real derivatives H_j*, A_j*, P_j* (j = 1…6) at K = Bω/U = 2k (Eq. 15, with
  the lateral terms of Simiu and Scanlan), related to c_mn by Eqs. (16)–(17);
* the Politecnico di Milano notation h_j*, a_j*, p_j* (j = 1…6) as the IABSE TG3.1
  benchmark (Diana et al., Struct. Eng. Int. 30(3), 2020) publishes its data, with
  v = U/(ωB) = 1/K: damping terms X* = ∓v x*, the α-stiffness terms v² x*, the
  displacement terms (π/2) x*, heave and lift positive upward, and P1*, P5* named the
  other way round (docs/derivatives.md, "Politecnico di Milano", states the conversion and
  its source).

Reduced velocity: V* = U/(fB) = 2π/K = π/k, which is also the paper's v_red = π/k.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

ELEMENTS = ("hh", "ha", "ah", "aa")
"""Element order of the 2×2 matrices: (h,h), (h,α), (α,h), (α,α)."""
COMPLEX_COLUMNS = ("chh_re", "chh_im", "cha_re", "cha_im", "cah_re", "cah_im", "caa_re",
                   "caa_im")
SCANLAN_COLUMNS = ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4")
"""Scanlan's in-plane derivatives, the ones the 2-DOF (heave, pitch) analyses use."""
LATERAL_COLUMNS = ("P1", "P2", "P3", "P4", "P5", "P6", "H5", "H6", "A5", "A6")
"""Scanlan's derivatives that involve the lateral (along-wind) motion p or the drag."""
SCANLAN_ALL = SCANLAN_COLUMNS + LATERAL_COLUMNS
POLIMI_COLUMNS = ("h1", "h2", "h3", "h4", "a1", "a2", "a3", "a4",
                  "h5", "h6", "a5", "a6", "p1", "p2", "p3", "p4", "p5", "p6")

# Eqs. (16)–(17): c_mn = factor · (real Scanlan + i · imaginary Scanlan)
SCANLAN_MAP = {  # element: (factor, real part, imaginary part)
    (0, 0): (2 / math.pi, "H4", "H1"),
    (0, 1): (4 / math.pi, "H3", "H2"),
    (1, 0): (4 / math.pi, "A4", "A1"),
    (1, 1): (8 / math.pi, "A3", "A2"),
}

# Politecnico di Milano, as the IABSE TG3.1 benchmark's data are read (docs/derivatives.md,
# "Politecnico di Milano"): X* (Scanlan's standard) = sign · c · x* / K^power, with c = π/2
# where power = 0, else 1.
POLIMI_MAP = {  # PoliMi name: (Scanlan name, sign, power of v = 1/K)
    "h1": ("H1", -1.0, 1), "h2": ("H2", 1.0, 1), "h3": ("H3", -1.0, 2), "h4": ("H4", 1.0, 0),
    "a1": ("A1", 1.0, 1), "a2": ("A2", -1.0, 1), "a3": ("A3", 1.0, 2), "a4": ("A4", -1.0, 0),
    "h5": ("H5", 1.0, 1), "h6": ("H6", -1.0, 0), "a5": ("A5", -1.0, 1), "a6": ("A6", 1.0, 0),
    "p1": ("P5", 1.0, 1), "p2": ("P2", -1.0, 1), "p3": ("P3", 1.0, 2), "p4": ("P4", 1.0, 0),
    "p5": ("P1", -1.0, 1), "p6": ("P6", -1.0, 0),
}
POLIMI_OF = {scanlan: name for name, (scanlan, _, _) in POLIMI_MAP.items()}
"""The PoliMi name of each Scanlan derivative (``"P1"`` → ``"p5"``)."""


def polimi_factor(name: str, K: np.ndarray) -> np.ndarray:
    """X*/x* for the PoliMi derivative ``name`` at K = Bω/U: sign · (π/2 or 1) / K^power."""
    _, sign, power = POLIMI_MAP[name]
    return sign * (math.pi / 2 if power == 0 else 1.0) / np.asarray(K, dtype=float) ** power


def scanlan_to_complex(derivatives: Mapping[str, np.ndarray], size: int) -> np.ndarray:
    """c_mn of Eq. (14) from Scanlan's in-plane derivatives (missing ones are zero).

    Examples
    --------
    >>> c = scanlan_to_complex({"H1": [math.pi / 2]}, 1)
    >>> complex(c[0, 0, 0])  # c''_hh = 2/π H1*
    1j
    """
    c = np.zeros((size, 2, 2), dtype=complex)
    zero = np.zeros(size)
    for (m, n), (factor, re, im) in SCANLAN_MAP.items():
        # real and imaginary parts apart: an empty cell (NaN) stays in its own part
        c.real[:, m, n] = factor * np.asarray(derivatives.get(re, zero), dtype=float)
        c.imag[:, m, n] = factor * np.asarray(derivatives.get(im, zero), dtype=float)
    return c


def complex_to_scanlan(coefficients: np.ndarray) -> dict[str, np.ndarray]:
    """Scanlan's H1*–H4*, A1*–A4* from c_mn (inverse of Eqs. 16–17).

    Examples
    --------
    >>> c = scanlan_to_complex({"A2": [-0.5], "H3": [2.0]}, 1)
    >>> {k: float(v[0]) for k, v in complex_to_scanlan(c).items() if v[0] != 0}
    {'H3': 2.0, 'A2': -0.5}
    """
    c = np.asarray(coefficients, dtype=complex).reshape(-1, 2, 2)
    out: dict[str, np.ndarray] = {}
    for (m, n), (factor, re, im) in SCANLAN_MAP.items():
        out[re] = c[:, m, n].real / factor
        out[im] = c[:, m, n].imag / factor
    return {name: out[name] for name in SCANLAN_COLUMNS}


def polimi_to_scanlan(K: np.ndarray, derivatives: Mapping[str, np.ndarray]
                      ) -> dict[str, np.ndarray]:
    """Scanlan's derivatives at K = Bω/U from the Politecnico di Milano h_j*, a_j*.

    Examples
    --------
    >>> out = polimi_to_scanlan(np.array([0.5]), {"h1": [2.0], "a3": [1.0], "p5": [1.0]})
    >>> float(out["H1"][0]), float(out["A3"][0]), float(out["P1"][0])  # −h1*/K, a3*/K², −p5*/K
    (-4.0, 4.0, -2.0)
    """
    return {POLIMI_MAP[name][0]: polimi_factor(name, K) * np.asarray(v, dtype=float)
            for name, v in derivatives.items() if name in POLIMI_MAP}


def scanlan_to_polimi(K: np.ndarray, derivatives: Mapping[str, np.ndarray]
                      ) -> dict[str, np.ndarray]:
    """The Politecnico di Milano h_j*, a_j* from Scanlan's derivatives at K = Bω/U.

    Examples
    --------
    >>> out = scanlan_to_polimi(np.array([0.5]), {"H1": [-4.0], "A3": [4.0]})
    >>> float(out["h1"][0]), float(out["a3"][0])
    (2.0, 1.0)
    """
    return {name: np.asarray(derivatives[scanlan], dtype=float) / polimi_factor(name, K)
            for name, (scanlan, _, _) in POLIMI_MAP.items() if scanlan in derivatives}


# --------------------------------------------------------------------------- abscissae
ABSCISSAE = {
    "k": "k = bω/U (b = B/2, the half-width)",
    "K": "K = Bω/U = 2k",
    "V*": "V* = U/(fB) = 2π/K = π/k (also written v_red or U/(fB))",
}


def abscissa_kind(name: str) -> str | None:
    """``"k"``, ``"K"`` or ``"V*"`` for a first-column header, ``None`` if unknown.

    ``k`` and ``K`` differ by case (half-width against width); ``V*``, ``v_red`` and
    ``U/(fB)`` name the same reduced velocity.

    Examples
    --------
    >>> [abscissa_kind(n) for n in ("k", "K", "V*", "v_red", "U/(fB)", "U / f B", "x")]
    ['k', 'K', 'V*', 'V*', 'V*', 'V*', None]
    """
    text = name.strip()
    if text in ("k", "K"):
        return text
    squeezed = "".join(text.split()).replace("(", "").replace(")", "")
    if squeezed.lower() in ("v*", "v_red", "vred", "v_r", "vr") or squeezed in (
            "U/fB", "u/fB", "V/fB", "v/fB", "U/FB", "V/FB"):
        return "V*"
    return None


def reduced_frequency_from(kind: str, values: np.ndarray) -> np.ndarray:
    """k = bω/U from the first column's values of the given kind (see :data:`ABSCISSAE`).

    Examples
    --------
    >>> reduced_frequency_from("V*", np.array([math.pi]))  # V* = π/k
    array([1.])
    """
    x = np.asarray(values, dtype=float)
    if kind == "k":
        return x
    if kind == "K":
        return x / 2.0
    if kind == "V*":
        return math.pi / x
    raise ValueError(f"unknown abscissa {kind!r}")


def derivative_name(header: str, notation: str) -> str | None:
    """Canonical name of a derivative column (``H1``, ``P6``, ``h3``, ``cha_im``) or None.

    Scanlan's names may be written in any case, with or without the star; in the
    Politecnico di Milano notation the same letters give ``h1`` … ``a4``.

    Examples
    --------
    >>> derivative_name(" h1* ", "scanlan"), derivative_name("A3", "polimi")
    ('H1', 'a3')
    """
    text = "".join(header.split())
    if notation == "complex":
        low = text.lower()
        return low if low in COMPLEX_COLUMNS else None
    base = text[:-1] if text.endswith("*") else text
    if notation == "polimi":
        low = base.lower()
        return low if low in POLIMI_COLUMNS else None
    up = base.upper()
    return up if up in SCANLAN_ALL else None
