"""Independent expectations for the golden figures: plain numpy and scipy, no ersa.

Nothing here imports ersa. The example's data are read from its TOML file (the input, not
an output), the equations of motion are typed from the paper (Eqs. 8–12, 27, 28, linearised
by hand) instead of derived from energies by CasADi, and the flutter speed is the root of
the classic flutter determinant

    det(−ω² M + iω C + K − πρv²b² S Q(k) S) = 0,   k = ωb/v,  S = diag(1/b, 1, …),

for real (v, ω), instead of ersa's state-space eigenvalue sweep or its p-k iteration.
Q(k) is Eq. (18) with the matrices of Eq. (25), or a cubic spline through tabulated
derivatives, or Theodorsen's function from ``scipy.special``.
"""

from __future__ import annotations

import functools
import math
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, fsolve
from scipy.special import hankel2

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_TOML = ROOT / "ersa" / "data" / "great_belt_erection.toml"
EXAMPLE_CSV = ROOT / "ersa" / "data" / "great_belt_derivatives.csv"
G = 9.81  # m/s², the value the paper's m_c g e_c = 3492 Nm/m implies (178 * 2 * 9.81)


def example() -> dict:
    """The example's description as plain numbers (the TOML file ersa reads)."""
    return tomllib.loads(EXAMPLE_TOML.read_text())


def rfa_transfer(aero: dict) -> Callable[[float], np.ndarray]:
    """Q(k) = A0 + ik A1 + (ik)² A2 + D (ikI + R)⁻¹ E ik, Eq. (18)."""
    A0, A1, A2, D, E = (np.array(aero[n], dtype=float) for n in ("A0", "A1", "A2", "D", "E"))
    R = np.diag(np.array(aero["R"], dtype=float))

    def Q(k: float) -> np.ndarray:
        ik = 1j * k
        return A0 + ik * A1 + ik**2 * A2 + D @ np.linalg.solve(ik * np.eye(len(R)) + R, E) * ik
    return Q


# Scanlan's derivative -> the part of c_mn it is proportional to (Eqs. 16-17)
SCANLAN = {"H1": ("hh", "im"), "H4": ("hh", "re"), "H2": ("ha", "im"), "H3": ("ha", "re"),
           "A1": ("ah", "im"), "A4": ("ah", "re"), "A2": ("aa", "im"), "A3": ("aa", "re")}


def read_table(path: Path = EXAMPLE_CSV) -> dict[str, np.ndarray]:
    """The columns of a comma-separated table with ``#`` comment lines, by header name."""
    rows = [line.split(",") for line in path.read_text().splitlines()
            if line.strip() and not line.startswith("#")]
    return {name: np.array([float(r[j]) for r in rows[1:]]) for j, name in enumerate(rows[0])}


def table_transfer(path: Path = EXAMPLE_CSV, scale: dict | None = None) -> Callable:
    """Q(k) = k² c(k) by cubic splines in k through a table of complex derivatives (the
    CSV's columns); ``scale`` multiplies Scanlan's derivatives, e.g. ``{"H2": 1.001}``."""
    data = read_table(path)
    k = data["k"]
    names = ("hh", "ha", "ah", "aa")
    splines = {}
    factor = {SCANLAN[name]: f for name, f in (scale or {}).items()}
    for n in names:
        c = (data[f"c{n}_re"] * factor.get((n, "re"), 1.0)
             + 1j * data[f"c{n}_im"] * factor.get((n, "im"), 1.0))
        splines[n] = CubicSpline(k, c)

    def Q(kk: float) -> np.ndarray:
        c = [complex(splines[n](kk)) for n in names]
        return kk**2 * np.array([[c[0], c[1]], [c[2], c[3]]])
    return Q


def theodorsen_transfer() -> Callable[[float], np.ndarray]:
    """Theodorsen's flat plate, pitch axis at mid-chord, in Eq. (14)'s convention
    (reference NOTES §2): C(k) = H₁⁽²⁾(k) / (H₁⁽²⁾(k) + i H₀⁽²⁾(k))."""
    def Q(k: float) -> np.ndarray:
        C = hankel2(1, k) / (hankel2(1, k) + 1j * hankel2(0, k))
        ik = 1j * k
        return np.array([[k**2 - 2 * C * ik, -(2 * C + ik * (1 + C))],
                         [C * ik, k**2 / 8 - ik / 2 + C * (1 + ik / 2)]])
    return Q


def section_matrices(data: dict, damper: str | None = None,
                     gains: tuple[list[float], list[float]] | None = None):
    """(M, C, K, n) of the linearised structure with ``damper`` (Eqs. 8–12, 27, 28), in
    the coordinates (h, α, damper…): SI units, per metre of deck."""
    s = data["section"]
    m, inertia = s["mass"], s["inertia"]
    k_h = m * (2 * math.pi * s["frequency_vertical"]) ** 2       # bare-deck frequencies
    k_a = inertia * (2 * math.pi * s["frequency_torsional"]) ** 2
    if damper is None:
        return np.diag([m, inertia]), np.zeros((2, 2)), np.diag([k_h, k_a])
    d = data["dampers"][damper]
    mc = d["mass"]
    if damper == "rmd":  # Eq. (27): M_c = I_c γ̈ = gain I_c α̇ reacts on the deck
        ic = 0.5 * mc * d["radius"] ** 2
        gain = d["controller"]["gain"]
        return (np.diag([m + mc, inertia]), np.diag([0.0, gain * ic]), np.diag([k_h, k_a]))
    if damper == "memd":  # Eq. (28): m_c g u with u = P α + D α̇, I_c = 0
        ctl = d["controller"]
        return (np.diag([m + mc, inertia]), np.diag([0.0, -mc * G * ctl["derivative"]]),
                np.diag([k_h, k_a - mc * G * ctl["proportional"]]))
    if damper == "era":  # Eqs. (8)-(11) at γ1 = γ2 = 0, Eq. (12) with cos γ = 1 (gain K1)
        e, bc, ic = d["arm_length"], d["eccentricity"], d["arm_inertia"]
        J, Jc = inertia + 2 * mc * bc**2, ic + mc * e**2
        tau, beta = math.sqrt(J / k_a), math.sqrt(J / (2 * Jc))
        K1 = np.array(gains[0] if gains else d["controller"]["K1"], dtype=float)
        M = np.array([[m + 2 * mc, 0, -mc * e, mc * e],
                      [0, J, mc * e * bc, mc * e * bc],
                      [-mc * e, mc * e * bc, Jc, 0],
                      [mc * e, mc * e * bc, 0, Jc]])
        K = np.diag([k_h, k_a, 0.0, 0.0])
        C = np.zeros((4, 4))
        # M_i = k_α J_c / J · K1 (β α, β τ α̇, γ_i, τ γ̇_i): +M_i on γ_i, −M_i on α
        gain = k_a * Jc / J
        for arm in (2, 3):
            stiff = gain * np.array([0, K1[0] * beta, 0, 0], dtype=float)
            damp = gain * np.array([0, K1[1] * beta * tau, 0, 0], dtype=float)
            stiff[arm], damp[arm] = gain * K1[2], gain * K1[3] * tau
            # generalised force Q = -(K_c q + C_c q̇) moved to the left-hand side
            K[arm] -= stiff
            C[arm] -= damp
            K[1] += stiff
            C[1] += damp
        return M, C, K
    raise ValueError(damper)


def determinant(data: dict, Q: Callable, damper: str | None = None, gains=None):
    """D(v, ω) of the flutter determinant; returns a function of (v [m/s], ω [rad/s])."""
    M, C, K = section_matrices(data, damper, gains)
    b, rho = data["section"]["half_width"], data["air"]["density"]
    n = len(M)
    S = np.diag([1 / b, 1.0])

    def D(v: float, w: float) -> complex:
        aero = np.zeros((n, n), dtype=complex)
        aero[:2, :2] = math.pi * rho * v**2 * b**2 * S @ Q(w * b / v) @ S
        return np.linalg.det(-w**2 * M + 1j * w * C + K - aero)
    return D


def flutter_speed(data: dict, Q: Callable, damper: str | None = None, guess=(40.0, 1.1),
                  gains=None) -> tuple[float, float]:
    """(v [m/s], f [Hz]) at which the determinant vanishes for real ω, from ``guess``
    (v, ω); the root is checked to be one (|D| small against its scale)."""
    D = determinant(data, Q, damper, gains)
    scale = abs(D(guess[0], 0.0)) or 1.0

    def eqs(z):
        d = D(*z) / scale
        return [d.real, d.imag]
    (v, w), info, ok, msg = fsolve(eqs, guess, xtol=1e-13, full_output=True)
    assert ok == 1 and abs(D(v, w)) < 1e-9 * scale, msg
    return float(v), float(w / (2 * math.pi))


def calibrate_torsional_frequency(data: dict, Q: Callable, v_target: float,
                                  bracket=(0.17, 0.21)) -> float:
    """f_α [Hz] that puts the bare deck's flutter speed at ``v_target`` (bisection)."""
    def miss(f: float) -> float:
        trial = {**data, "section": {**data["section"], "frequency_torsional": f}}
        return flutter_speed(trial, Q, guess=(v_target, 2 * math.pi * 0.15))[0] - v_target
    return brentq(miss, *bracket, xtol=1e-10)


GUESSES = {"none": (39.0, 1.0), "rmd": (50.0, 0.9), "memd": (50.0, 0.9), "era": (54.0, 0.8)}


@functools.cache
def example_flutter_speeds() -> dict[str, tuple[float, float]]:
    """(v [m/s], f [Hz]) of the example's bare deck ("none") and each of its dampers by
    the flutter determinant on Eq. (25), from guesses near the paper's speeds."""
    data = example()
    Q = rfa_transfer(data["aero"])
    return {d: flutter_speed(data, Q, None if d == "none" else d, guess)
            for d, guess in GUESSES.items()}


def normalised_closed_loop(data: dict, K1, K2, rho: float, damper: str = "era") -> np.ndarray:
    """z' = A z of the ERA's normalised (TORA-like) model with the blended law frozen at
    ρ = cos γ: [1 ερ; ερ 1] (α̃'', γ'') = (−α̃ − u/β_c, u), u = ½((1+ρ)K1 + (1−ρ)K2) z,
    z = (β_c α, β_c τ α̇, γ, τ γ̇), ε = 2 m_c e_c b_c β_c / J (docs/theory.md §7)."""
    s, era = data["section"], data["dampers"][damper]
    J = s["inertia"] + 2 * era["mass"] * era["eccentricity"] ** 2
    beta = math.sqrt(J / (2 * (era["arm_inertia"] + era["mass"] * era["arm_length"] ** 2)))
    eps = 2 * era["mass"] * era["arm_length"] * era["eccentricity"] * beta / J
    K = 0.5 * ((1 + rho) * np.asarray(K1, dtype=float) + (1 - rho) * np.asarray(K2, dtype=float))
    rhs = np.array([[-1.0, 0, 0, 0], [0, 0, 0, 0]]) + np.outer([-1 / beta, 1.0], K)
    acc = np.linalg.solve(np.array([[1, eps * rho], [eps * rho, 1]]), rhs)
    return np.array([[0, 1, 0, 0], acc[0], [0, 0, 0, 1], acc[1]])


def common_lyapunov_exists(matrices, margin: float = 1e-6) -> bool:
    """Whether one P ≻ 0 has Aᵢᵀ P + P Aᵢ ⪯ −margin·I for all the Aᵢ (an SDP, Clarabel;
    "optimal" or "infeasible" only: an inaccurate answer fails)."""
    import cvxpy as cp

    n = matrices[0].shape[0]
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> 1e-9 * np.eye(n)]
    for a in matrices:
        lhs = a.T @ P + P @ a + margin * np.eye(n)
        cons.append(0.5 * (lhs + lhs.T) << 0)
    problem = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    problem.solve(solver=cp.CLARABEL)
    assert problem.status in ("optimal", "infeasible"), problem.status
    return problem.status == "optimal"


def era_free_vibration(data: dict, speeds, alpha0, duration: float = 300.0,
                       dt: float = 0.02, gains=None) -> tuple[np.ndarray, np.ndarray]:
    """Free vibrations of the deck with ERA and the RFA's aerodynamics, one per wind speed
    and initial rotation (integrated side by side), from α = ``alpha0`` [rad] (one, or one
    per speed) with every other state at rest:
    classic RK4 of the nonlinear Eqs. (8)–(12) with the lag states of Eqs. (19)–(20).

    The arms' masses sit at (reference notes §3, y up, h down, γ absolute)
    x1 = −e cos γ1 − b_c cos α, y1 = e sin γ1 + b_c sin α − h and
    x2 = e cos γ2 + b_c cos α, y2 = −e sin γ2 − b_c sin α − h; the motors carry the
    gravity compensation of Eq. (7), which cancels the arms' weight in the γ equations and
    reacts on the deck. Returns (t [s], α [rad] of shape (speeds, steps + 1)).
    """
    s, d, aero = data["section"], data["dampers"]["era"], data["aero"]
    m, inertia, b = s["mass"], s["inertia"], s["half_width"]
    k_h = m * (2 * math.pi * s["frequency_vertical"]) ** 2
    k_a = inertia * (2 * math.pi * s["frequency_torsional"]) ** 2
    mc, e, bc, ic = d["mass"], d["arm_length"], d["eccentricity"], d["arm_inertia"]
    K1, K2 = (np.array(g, dtype=float) for g in (gains or (d["controller"]["K1"],
                                                           d["controller"]["K2"])))
    J, Jc = inertia + 2 * mc * bc**2, ic + mc * e**2
    tau, beta = math.sqrt(J / k_a), math.sqrt(J / (2 * Jc))
    rho_air = data["air"]["density"]
    A0, A1, A2, D, E = (np.array(aero[n], dtype=float) for n in ("A0", "A1", "A2", "D", "E"))
    R = np.array(aero["R"], dtype=float)
    v = np.asarray(speeds, dtype=float)
    n = v.size
    S = np.diag([1 / b, 1.0])
    added = -math.pi * rho_air * b**4 * S @ A2 @ S       # (ik)² A2 moved to the masses
    q_air = math.pi * rho_air * v**2 * b**2              # (n,)

    def rates(z):
        q, qd, lag = z[:, :4], z[:, 4:8], z[:, 8:]
        h, al, g1, g2 = q.T
        hd, ald, g1d, g2d = qd.T
        zeros, ones = np.zeros(n), np.ones(n)
        # Jacobians of the two arm masses [x; y] with respect to (h, α, γ1, γ2)
        J1 = np.stack([np.stack([zeros, bc * np.sin(al), e * np.sin(g1), zeros], -1),
                       np.stack([-ones, bc * np.cos(al), e * np.cos(g1), zeros], -1)], 1)
        J2 = np.stack([np.stack([zeros, -bc * np.sin(al), zeros, -e * np.sin(g2)], -1),
                       np.stack([-ones, -bc * np.cos(al), zeros, -e * np.cos(g2)], -1)], 1)
        c1 = np.stack([bc * np.cos(al) * ald**2 + e * np.cos(g1) * g1d**2,
                       -bc * np.sin(al) * ald**2 - e * np.sin(g1) * g1d**2], -1)
        c2 = np.stack([-bc * np.cos(al) * ald**2 - e * np.cos(g2) * g2d**2,
                       bc * np.sin(al) * ald**2 + e * np.sin(g2) * g2d**2], -1)
        M = mc * (np.swapaxes(J1, 1, 2) @ J1 + np.swapaxes(J2, 1, 2) @ J2)
        M[:, 0, 0] += m
        M[:, 1, 1] += inertia
        M[:, 2, 2] += ic
        M[:, 3, 3] += ic
        M[:, :2, :2] += added
        rhs = -mc * (np.einsum("nji,nj->ni", J1, c1) + np.einsum("nji,nj->ni", J2, c2))
        rhs[:, 0] -= k_h * h
        rhs[:, 1] -= k_a * al
        x = np.stack([h / b, al], -1)
        xd = np.stack([hd / b, ald], -1)
        force = q_air[:, None] * (x @ A0.T + (b / v)[:, None] * xd @ A1.T + lag @ D.T)
        rhs[:, 0] += force[:, 0] / b
        rhs[:, 1] += force[:, 1]
        for arm, g, gd in ((2, g1, g1d), (3, g2, g2d)):  # Eq. (12); the weight cancels
            gain = k_a * Jc / (2 * J)  # the prefactor of Eq. (12)
            law = (1 + np.cos(g))[:, None] * K1 + (1 - np.cos(g))[:, None] * K2
            state = np.stack([beta * al, beta * tau * ald, g, tau * gd], -1)
            torque = gain * (law * state).sum(-1)
            rhs[:, arm] += torque
            rhs[:, 1] -= torque
        qdd = np.linalg.solve(M, rhs[..., None])[..., 0]
        lag_rate = -(v / b)[:, None] * R * lag + xd @ E.T
        return np.concatenate([qd, qdd, lag_rate], 1)

    steps = int(round(duration / dt))
    z = np.zeros((n, 8 + R.size))
    z[:, 1] = alpha0
    alpha = np.empty((n, steps + 1))
    alpha[:, 0] = z[:, 1]
    with np.errstate(all="ignore"):  # a run that flutters may overflow: it reads as inf
        for i in range(steps):
            k1 = rates(z)
            k2 = rates(z + 0.5 * dt * k1)
            k3 = rates(z + 0.5 * dt * k2)
            k4 = rates(z + dt * k3)
            z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            alpha[:, i + 1] = z[:, 1]
    alpha[~np.isfinite(alpha)] = np.inf
    return np.arange(steps + 1) * dt, alpha


def first_flutter_crossing(roots: Callable[[float], np.ndarray], half_width: float,
                           xtol: float = 1e-10) -> float:
    """The lowest flutter speed [m/s] of a flutter determinant given as ``roots(k)``: the
    roots ω (Re ω > 0) of its polynomial in ω of e^{iωt} at reduced frequency k = ωb/v.

    From k = 3 down to 0.05 (400 steps), the first Im ω of each k passing from > 0 (all
    decaying) to ≤ 0 is a crossing, refined by ``brentq``; v = ω b / k there.
    """
    def growth(k: float) -> float:  # Im ω < 0: the motion e^{iωt} grows
        return float(np.min(roots(k).imag))

    ks = np.geomspace(3.0, 0.05, 400)
    g = [growth(k) for k in ks]
    speeds = []
    for i in range(len(ks) - 1):
        if g[i] > 0 >= g[i + 1]:
            k = brentq(growth, ks[i + 1], ks[i], xtol=xtol)
            w = roots(k)[np.argmin(np.abs(roots(k).imag))].real
            speeds.append(w * half_width / k)
    return min(speeds)
