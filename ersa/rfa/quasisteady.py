"""Quasi-steady self-excited forces from the static coefficients (docs/span.md).

The deck sees the relative wind at the angle β = (ḣ + m_θ B α̇)/U from below (h positive
downward, m_θ the rotation lever) and with the speed U − ṗ (p downwind), so its angle of
attack is α_eff = α + β. Drag and lift act along and across the relative wind; to first
order about α = 0 the forces per length are

    F_h = −½ρU²B [C_L' α + (C_L' + C_D) β − 2 C_L ṗ/U]                (downward)
    F_p = ½ρU²B [C_D' α + (C_D' − C_L) β − 2 C_D ṗ/U]                  (downwind)
    M_α = ½ρU²B² [C_M' α + C_M' β − 2 C_M ṗ/U]                          (nose-up)

with the standard B-based coefficients. In Scanlan's notation (K = Bω/U):
H1* = −(C_L' + C_D)/K, H2* = −m_θ (C_L' + C_D)/K, H3* = −C_L'/K², H5* = 2 C_L/K,
A1* = C_M'/K, A2* = m_θ C_M'/K, A3* = C_M'/K², A5* = −2 C_M/K,
P1* = −2 C_D/K, P2* = m_θ (C_D' − C_L)/K, P3* = C_D'/K², P5* = (C_D' − C_L)/K;
H4* = H6* = A4* = A6* = P4* = P6* = 0. Q(k) is then exactly A0 + ik A1: an RFA
without lags or mass term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ersa.rfa.approximation import RationalFunctionApproximation

ROTATION_LEVER = 0.25
"""Default m_θ: the rotation rate acts at a quarter of the width upstream."""

LATERAL_MAP = {  # element of the (h/b, α, p/b) matrix: (factor, real part, imaginary part)
    (0, 0): (2 / math.pi, "H4", "H1"), (0, 1): (4 / math.pi, "H3", "H2"),
    (0, 2): (2 / math.pi, "H6", "H5"),
    (1, 0): (4 / math.pi, "A4", "A1"), (1, 1): (8 / math.pi, "A3", "A2"),
    (1, 2): (4 / math.pi, "A6", "A5"),
    (2, 0): (2 / math.pi, "P6", "P5"), (2, 1): (4 / math.pi, "P3", "P2"),
    (2, 2): (2 / math.pi, "P4", "P1"),
}
"""Eqs. (16)–(17) extended to the lateral motion p (x = (h/b, α, p/b), docs/span.md)."""


def scanlan_to_complex3(derivatives: dict[str, np.ndarray], size: int) -> np.ndarray:
    """c_mn of the 3 × 3 (h/b, α, p/b) form from Scanlan's 18 derivatives (missing: 0).

    Examples
    --------
    >>> c = scanlan_to_complex3({"P1": [math.pi / 2]}, 1)
    >>> complex(c[0, 2, 2])  # c''_pp = 2/π P1*
    1j
    """
    c = np.zeros((size, 3, 3), dtype=complex)
    zero = np.zeros(size)
    for (m, n), (factor, re, im) in LATERAL_MAP.items():
        c.real[:, m, n] = factor * np.asarray(derivatives.get(re, zero), dtype=float)
        c.imag[:, m, n] = factor * np.asarray(derivatives.get(im, zero), dtype=float)
    return c


@dataclass(frozen=True)
class QuasiSteadyCoefficients:
    """Static coefficients at α = 0 (B-based) and their slopes [1/rad], with m_θ."""

    lift: float = 0.0
    lift_slope: float = 0.0
    moment: float = 0.0
    moment_slope: float = 0.0
    drag: float = 0.0
    drag_slope: float = 0.0
    rotation_lever: float = ROTATION_LEVER

    def scanlan(self, K: np.ndarray) -> dict[str, np.ndarray]:
        """Scanlan's derivatives at K = Bω/U (the formulas of the module docstring).

        Examples
        --------
        A flat plate (C_L' = 2π): H1* = −2π/K, H3* = −2π/K².

        >>> d = QuasiSteadyCoefficients(lift_slope=2 * math.pi).scanlan(np.array([2.0]))
        >>> round(float(d["H1"][0]), 4), round(float(d["H3"][0]), 4)
        (-3.1416, -1.5708)
        """
        K = np.asarray(K, dtype=float)
        m = self.rotation_lever
        lift = self.lift_slope + self.drag
        across = self.drag_slope - self.lift
        return {"H1": -lift / K, "H2": -m * lift / K, "H3": -self.lift_slope / K**2,
                "H5": 2 * self.lift / K,
                "A1": self.moment_slope / K, "A2": m * self.moment_slope / K,
                "A3": self.moment_slope / K**2, "A5": -2 * self.moment / K,
                "P1": -2 * self.drag / K, "P2": m * across / K, "P3": self.drag_slope / K**2,
                "P5": across / K}

    def transfer3(self, k: float | np.ndarray) -> np.ndarray:
        """Q(k) = k² c(k) of the 3 × 3 (h/b, α, p/b) form at k = bω/U ≥ 0, shape
        ``k.shape + (3, 3)``."""
        k = np.asarray(k, dtype=float)
        flat = k.ravel()
        K = 2.0 * np.maximum(flat, 1e-12)
        q = (flat**2)[:, None, None] * scanlan_to_complex3(self.scanlan(K), flat.size)
        return q.reshape(k.shape + (3, 3))

    def transfer(self, k: float) -> np.ndarray:
        """Q(k) of the in-plane (h/b, α) forces, shape (2, 2)."""
        return self.transfer3(k)[..., :2, :2]

    def matrices3(self) -> tuple[np.ndarray, np.ndarray]:
        """A0, A1 of Q(k) = A0 + ik A1 (exact: Q is affine in ik), shape (3, 3)."""
        Q = self.transfer3(1.0)
        return Q.real.copy(), Q.imag.copy()

    def rfa(self) -> RationalFunctionApproximation:
        """The exact in-plane RFA: A0, A1, no mass term and no lag."""
        A0, A1 = self.matrices3()
        return RationalFunctionApproximation(A0[:2, :2], A1[:2, :2], np.zeros((2, 2)),
                                             np.zeros((2, 0)), np.zeros((0, 2)),
                                             np.zeros(0), source="quasi-steady")
