"""Stability margins of a controlled deck through its actuator (docs/actuators.md).

The loop is broken at the plant input. At a wind speed v the linearised plant is
ẋ = A x + B u (the Jacobians of ``model.rhs_open``) and the controller c = K x (the
Jacobian of ``model.control``); between them sits the actuator's linear part: the delay
τ, the lag 1/(T s + 1) and, for a digital controller, the sampling with zero-order hold.
Saturation, rate limits and end stops have no linear part; they make the time-domain
boundary amplitude-dependent (:func:`ersa.boundary.flutter_boundary` simulates them).

* The stability with a delay uses a Padé approximation of order ``pade_order`` (3 by
  default, :func:`control.pade`), the lag is a state per input; a sampled loop is
  discretised exactly (:func:`control.c2d`, ZOH, the delay split into whole samples and a
  fraction) and its stability is |z| < 1.
* The **delay margin** is exact for a continuous controller: a common delay τ on all
  inputs crosses the imaginary axis at s = iω where the return ratio
  G(iω) = K (iωI − A)⁻¹ B / (iωT + 1) has an eigenvalue λ with |λ| = 1, at
  τ = arg λ / ω (mod 2π / ω); the smallest over all crossings is the margin (the
  phase-crossing method). A sampled loop's margin is found by a scan over τ and
  :func:`ersa.numerics.find_root` on the discrete stability.
* The **gain margins** are the ends of the interval of a scalar factor κ on the
  controller (u = κ K x) around κ = 1 that keeps the loop stable, by a scan and
  :func:`~ersa.numerics.find_root` on the growth rate.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from ersa.actuator import Actuator
from ersa.errors import InputError
from ersa.models.linear import jacobians, open_loop
from ersa.models.system import BridgeModel
from ersa.numerics import find_root
from ersa.sim.integrators import MAX_WIND_SPEED

MAX_DELAY_SAMPLES = 500
"""Most samples of delay in a sampled loop (delay / sample_time): the transition matrix
carries the last commands, so its size grows with them (eigenvalues cost its cube)."""

__all__ = ["Loop", "MarginSettings", "Margins", "closed_loop_growth", "compute_margins",
           "discrete_closed_loop", "closed_loop_matrix", "zoh_discretise",
           "delay_margin", "gain_margins", "loop_at", "actuated_critical_speed"]


@dataclass(frozen=True)
class MarginSettings:
    """Settings of :func:`compute_margins` (the CLI's defaults read from here).

    Parameters
    ----------
    v : float, optional
        Wind speed of the margins [m/s]; 90 % of the critical speed with the actuator
        when not given.
    pade_order : int
        Order of the Padé approximation of the delay in the continuous analyses.
    v_range : (float, float)
        Speeds searched for the critical speed [m/s].
    v_step : float
        Step of that sweep [m/s].
    tol : float
        Tolerance of the critical speed [m/s].
    gamma : float, optional
        Arm angle of the linearisation (:func:`ersa.flutter.operating_point`) [rad].
    delay_max : float
        Largest delay searched by the scan of a sampled loop [s].
    gain_max : float
        Largest factor on the controller searched [-].
    curve_points : int
        Speeds of the curve of the critical speed against the delay.
    """

    v: float | None = None
    pade_order: int = 3
    v_range: tuple[float, float] = (1.0, 150.0)
    v_step: float = 0.5
    tol: float = 0.01
    gamma: float | None = None
    delay_max: float = 2.0
    gain_max: float = 100.0
    curve_points: int = 20

    def __post_init__(self) -> None:
        if not (isinstance(self.pade_order, int) and 1 <= self.pade_order <= 20):
            raise InputError(f"the Padé order must be a whole number 1-20, got {self.pade_order}",
                             "pade_order")
        if self.v is not None and not 0 < self.v <= MAX_WIND_SPEED:
            raise InputError(f"the speed of the margins must be positive and at most "
                             f"{MAX_WIND_SPEED:g} m/s, got {self.v}", "v")
        for name in ("delay_max", "gain_max"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise InputError(f"{name} must be positive, got {value}")


@dataclass(frozen=True, eq=False)
class Loop:
    """A linear plant ẋ = A x + B u with the controller c = K x and the actuator's linear
    part between c and u: a common ``delay`` [s], the lag ``time_constant`` [s], the
    ``sample_time`` [s] of a digital controller (ZOH).

    Examples
    --------
    >>> import numpy as np
    >>> from ersa.margins import Loop, delay_margin
    >>> loop = Loop(np.array([[0.5]]), np.array([[1.0]]), np.array([[-2.0]]))
    >>> round(delay_margin(loop), 6)   # arccos(a/(bk)) / sqrt(b²k² − a²)
    0.680672
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    delay: float = 0.0
    time_constant: float | None = None
    sample_time: float | None = None

    def with_actuator(self, actuator: Actuator | None) -> Loop:
        """The loop through ``actuator``'s delay, lag and sampling."""
        if actuator is None:
            return self
        return Loop(self.A, self.B, self.K, actuator.delay or 0.0, actuator.time_constant,
                    actuator.sample_time)

    def replace(self, **changes) -> Loop:
        values = {"A": self.A, "B": self.B, "K": self.K, "delay": self.delay,
                  "time_constant": self.time_constant, "sample_time": self.sample_time}
        values.update(changes)
        return Loop(**values)


def loop_at(model: BridgeModel, wind_speed: float, state: np.ndarray | None = None, *,
            ideal: bool = False) -> Loop:
    """The loop of ``model`` linearised at mean wind speed v [m/s], broken at the plant
    input, with the model's actuator (none with ``ideal``); the states that only
    integrate (a free rotor's angle) are left out, as in
    :func:`ersa.flutter.critical_speed`.

    Parameters
    ----------
    model : BridgeModel
    wind_speed : float
        Mean wind speed v [m/s].
    state : array, optional
        Point of linearisation; :func:`~ersa.flutter.operating_point` by default.
    ideal : bool
        Leave the actuator out.

    Examples
    --------
    >>> import ersa
    >>> from ersa.margins import loop_at
    >>> loop = loop_at(ersa.build_model(ersa.load_config(ersa.example_path()), "memd"), 40.0)
    >>> loop.A.shape, loop.B.shape, loop.K.shape
    ((6, 6), (6, 1), (1, 6))
    """
    if not model.input_names:
        raise InputError("the margins need a damper with control inputs")
    from ersa.flutter.statespace import (  # python-control
        coupled_states,
        free_states,
        operating_point,
    )

    x0 = operating_point(model) if state is None else np.asarray(state, dtype=float)
    A, B, K = _jacobians(model, x0, wind_speed)
    n, m = B.shape
    keep = coupled_states(np.block([[A, B], [K, np.zeros((m, m))]]))
    keep = keep[keep < n]
    A, B, K = A[np.ix_(keep, keep)], B[keep], K[:, keep]
    # first integrals of every loop gain (a free arm's momentum, ersa.flutter.critical_speed)
    # are removed when no input reaches them or there is no feedback at all (a passive
    # damper: the closed loop is block triangular, its roots A's and the actuator's)
    reduction = free_states(model, keep, [A + g * B @ K for g in (0.0, 1.0, 2.0)])[1]
    if reduction.removed.size and (not np.any(K) or np.allclose(
            reduction.left @ B, 0.0, atol=1e-12 * max(float(np.max(np.abs(B))), 1e-300))):
        A, B, K = reduction.apply(A), reduction.P @ B, K @ reduction.Q
    loop = Loop(A, B, K)
    return loop if ideal else loop.with_actuator(model.actuator)


def _jacobians(model: BridgeModel, x0: np.ndarray, wind_speed: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, K): ∂f/∂x and ∂f/∂u of the open loop at u = law(x0), ∂law/∂x."""
    K, u0 = (np.array(m, dtype=float) for m in jacobians(model, "control")(x0))
    A, B, _, _ = open_loop(model, wind_speed, x0, u0.ravel())
    return A, B, K


# --------------------------------------------------------------------------- stability
def _lag_and_delay(loop: Loop, pade_order: int):
    """(Ad, Bd, Cd, Dd) of the per-input delay (Padé) and lag chain from c to u."""
    return _chain(loop.B.shape[1], loop.delay, loop.time_constant, pade_order)


@functools.lru_cache(maxsize=256)
def _chain(m: int, delay: float, time_constant: float | None, pade_order: int):
    blocks = []
    if delay > 0:
        import control  # deferred: ``ersa`` commands that need no margins stay light

        num, den = control.pade(delay, pade_order)
        pade = control.ss(control.tf(num, den))
        blocks.append(tuple(np.asarray(M, dtype=float) for M in (pade.A, pade.B, pade.C,
                                                                  pade.D)))
    if time_constant:
        T = time_constant
        blocks.append((np.array([[-1.0 / T]]), np.array([[1.0 / T]]), np.array([[1.0]]),
                       np.array([[0.0]])))
    Ad, Bd, Cd, Dd = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.eye(1)
    for A2, B2, C2, D2 in blocks:  # series: first block, then the next
        Ad = np.block([[Ad, np.zeros((Ad.shape[0], A2.shape[0]))], [B2 @ Cd, A2]])
        Bd = np.vstack([Bd, B2 @ Dd])
        Cd = np.hstack([D2 @ Cd, C2])
        Dd = D2 @ Dd
    eye = np.eye(m)
    return np.kron(eye, Ad), np.kron(eye, Bd), np.kron(eye, Cd), np.kron(eye, Dd)


def closed_loop_matrix(loop: Loop, gain: float = 1.0, pade_order: int = 3) -> np.ndarray:
    """The continuous closed loop's state matrix: plant, Padé delay states, lag states."""
    A, B, K = loop.A, loop.B, gain * loop.K
    Ad, Bd, Cd, Dd = _lag_and_delay(loop, pade_order)
    return np.block([[A + B @ Dd @ K, B @ Cd], [Bd @ K, Ad]])


def zoh_discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) = (e^{Ah}, ∫₀ʰ e^{Aη} dη B) of a zero-order hold over h [s]: the matrices of
    ``control.c2d(sys, h, "zoh")``, by one exponential of the block matrix [[A, B], [0, 0]]
    (without c2d's system objects, which cost more than the exponential here).

    Examples
    --------
    >>> import numpy as np
    >>> from ersa.margins import zoh_discretise
    >>> Phi, Gamma = zoh_discretise(np.array([[-1.0]]), np.array([[1.0]]), 0.5)
    >>> round(float(Phi[0, 0]), 6), round(float(Gamma[0, 0]), 6)   # e^-0.5, 1 - e^-0.5
    (0.606531, 0.393469)
    """
    n, m = B.shape
    if h <= 0:
        return np.eye(n), np.zeros((n, m))
    E = _expm_block(A.tobytes(), B.tobytes(), n, m, float(h))
    if not np.all(np.isfinite(E)):
        raise InputError(f"over a sample of {h:g} s the plant grows beyond floating point: "
                         "a sample time must be far shorter than the periods of the modes",
                         "sample_time")
    return E[:n, :n], E[:n, n:]


@functools.lru_cache(maxsize=512)
def _expm_block(a: bytes, b: bytes, n: int, m: int, h: float) -> np.ndarray:
    # cached: the gain scans and the delay searches discretise the same plant again
    block = np.zeros((n + m, n + m))
    block[:n, :n] = np.frombuffer(a).reshape(n, n) * h
    block[:n, n:] = np.frombuffer(b).reshape(n, m) * h
    return _expm(block)


def _expm(M: np.ndarray) -> np.ndarray:
    """e^M of a small matrix by scaling and squaring with a degree-14 Taylor polynomial
    (truncation below 1e-16 for ‖M‖/2^s ≤ 0.5). numpy's products, unlike scipy's expm,
    run on one thread at these sizes, which matters on a busy machine."""
    norm = float(np.max(np.sum(np.abs(M), axis=1))) if M.size else 0.0
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = M / 2.0**squarings
    result, term = np.eye(M.shape[0]), np.eye(M.shape[0])
    for k in range(1, 15):
        term = term @ X / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def discrete_closed_loop(loop: Loop, gain: float = 1.0) -> np.ndarray:
    """The sampled closed loop's transition matrix over one sample time Ts.

    The lag joins the plant, which is discretised with ZOH (:func:`zoh_discretise`). The
    delay τ = d Ts + ε splits each sample: the command c[k−d−1] acts for ε, then c[k−d]
    (x[k+1] = Φ x[k] + Γ1 c[k−d−1] + Γ0 c[k−d]); the state carries the last d + 1
    commands.
    """
    Ts = loop.sample_time
    A, B, K = loop.A, loop.B, gain * loop.K
    n, m = B.shape
    if loop.time_constant:
        T = loop.time_constant
        A = np.block([[A, B], [np.zeros((m, n)), -np.eye(m) / T]])
        B = np.vstack([np.zeros((n, m)), np.eye(m) / T])
        K = np.hstack([K, np.zeros((m, m))])
    na = A.shape[0]
    d = int(math.floor(loop.delay / Ts + 1e-12))
    eps = max(0.0, loop.delay - d * Ts)

    def zoh(h: float) -> tuple[np.ndarray, np.ndarray]:
        return zoh_discretise(A, B, h)
    Phi, Gamma = zoh(Ts)
    if eps > 0:
        Phi_late, Gamma0 = zoh(Ts - eps)
        Gamma1 = Phi_late @ zoh(eps)[1]
    else:
        Gamma0, Gamma1 = Gamma, np.zeros_like(Gamma)
    blocks = d + 1  # c[k−1] … c[k−d−1]
    if blocks > MAX_DELAY_SAMPLES:  # checked before the matrix is allocated
        raise InputError(f"a delay of {loop.delay:g} s (the actuator's, or one the delay "
                         f"margin's scan tries) is {d} samples of sample_time "
                         f"{Ts:g} s; the sampled loop's limit is {MAX_DELAY_SAMPLES} samples",
                         "sample_time")
    size = na + m * blocks
    M = np.zeros((size, size))
    M[:na, :na] = Phi

    def command(j: int) -> tuple[slice, np.ndarray]:
        """Where c[k−j] comes from: the state x (j = 0) or the buffer."""
        if j == 0:
            return slice(0, na), K
        return slice(na + m * (j - 1), na + m * j), np.eye(m)
    for j, Gamma in ((d, Gamma0), (d + 1, Gamma1)):
        cols, gain_matrix = command(j)
        M[:na, cols] += Gamma @ gain_matrix
    M[na:na + m, :na] = K
    for i in range(1, blocks):
        M[na + m * i:na + m * (i + 1), na + m * (i - 1):na + m * i] = np.eye(m)
    return M


def closed_loop_growth(loop: Loop, gain: float = 1.0, pade_order: int = 3) -> float:
    """Growth rate of the closed loop [1/s]: max Re λ, or ln max|z| / Ts when sampled
    (negative: stable).

    Parameters
    ----------
    loop : Loop
    gain : float
        Factor on the controller.
    pade_order : int
        Order of the Padé approximation of a continuous loop's delay.

    Examples
    --------
    >>> import numpy as np
    >>> from ersa.margins import Loop, closed_loop_growth
    >>> loop = Loop(np.array([[0.5]]), np.array([[1.0]]), np.array([[-2.0]]))
    >>> closed_loop_growth(loop), round(closed_loop_growth(loop.replace(sample_time=0.1)), 4)
    (-1.5, -1.6702)
    """
    if loop.sample_time:
        radius = float(np.max(np.abs(np.linalg.eigvals(discrete_closed_loop(loop, gain)))))
        return math.log(max(radius, 1e-300)) / loop.sample_time
    return float(np.max(np.linalg.eigvals(closed_loop_matrix(loop, gain, pade_order)).real))


# --------------------------------------------------------------------------- margins
def _return_ratio(loop: Loop):
    """G(s) = K (sI − A)⁻¹ B / (sT + 1) as a function of an array of s, through the
    eigenvectors of A where they are well conditioned (a solve per s otherwise)."""
    values, vectors = np.linalg.eig(loop.A)
    n = loop.A.shape[0]
    lag = loop.time_constant or 0.0
    if n and np.linalg.cond(vectors) < 1e8:
        left, right = loop.K @ vectors, np.linalg.solve(vectors, loop.B)

        def G(s: np.ndarray) -> np.ndarray:
            middle = 1.0 / (s[:, None] - values[None, :])
            return np.einsum("ik,wk,kj->wij", left, middle, right) / (1 + s * lag)[:, None, None]
    else:
        def G(s: np.ndarray) -> np.ndarray:
            M = s[:, None, None] * np.eye(n)[None] - loop.A[None]
            X = np.linalg.solve(M, np.broadcast_to(loop.B.astype(complex), (len(s),)
                                                   + loop.B.shape))
            return (loop.K[None] @ X) / (1 + s * lag)[:, None, None]
    return G


def _return_ratio_eigenvalues(G, omegas: np.ndarray) -> np.ndarray:
    """Eigenvalues (n_ω, m) of the return ratio G(iω), sorted by modulus (so that the j-th
    modulus is a continuous function of ω)."""
    values = np.linalg.eigvals(G(1j * omegas))
    order = np.argsort(np.abs(values), axis=1)
    return np.take_along_axis(values, order, axis=1)


def delay_margin(loop: Loop, *, pade_order: int = 3, delay_max: float = 2.0) -> float:
    """The largest common delay τ [s] on all inputs that keeps the loop stable.

    ``loop.delay`` is ignored (the margin is the total delay). Continuous controllers use
    the exact phase-crossing method; a sampled one a scan of the discrete stability up
    to ``delay_max`` and :func:`~ersa.numerics.find_root`. Returns 0 when the loop is
    unstable without delay and ``inf`` when no delay destabilises it.

    Parameters
    ----------
    loop : Loop
    pade_order : int
        Unused by the exact method; kept for the same signature as the others.
    delay_max : float
        Upper end of the scan of a sampled loop [s].

    Examples
    --------
    >>> import numpy as np
    >>> from ersa.margins import Loop, delay_margin
    >>> loop = Loop(np.array([[0.0]]), np.array([[1.0]]), np.array([[-1.0]]))
    >>> round(delay_margin(loop), 6)  # ẋ = −x(t − τ): π/2
    1.570796
    """
    base = loop.replace(delay=0.0)
    if closed_loop_growth(base, 1.0, pade_order) >= 0:
        return 0.0
    if loop.sample_time:
        return _scanned_delay_margin(base, delay_max)
    return _exact_delay_margin(base)


def _exact_delay_margin(loop: Loop) -> float:
    # crossings lie among the open- and closed-loop poles' frequencies (and the lag's)
    poles = np.abs(np.concatenate([np.linalg.eigvals(loop.A),
                                   np.linalg.eigvals(loop.A + loop.B @ loop.K)]))
    scale = max(float(np.max(poles)) if poles.size else 1.0, 1.0 / (loop.time_constant or 1e9),
                1e-3)
    omegas = np.geomspace(1e-3 * scale, 1e2 * scale, 2000)  # 400 per decade
    G = _return_ratio(loop)
    values = _return_ratio_eigenvalues(G, omegas)
    best = math.inf
    for j in range(values.shape[1]):
        excess = np.abs(values[:, j]) - 1.0
        for i in np.flatnonzero(np.sign(excess[:-1]) * np.sign(excess[1:]) < 0):
            def f(log_w: float, j: int = j) -> float:
                return float(np.abs(_return_ratio_eigenvalues(
                    G, np.array([math.exp(log_w)]))[0, j]) - 1.0)
            found = find_root(f, math.log(omegas[i]), math.log(omegas[i + 1]),
                              f_lo=excess[i], f_hi=excess[i + 1], xtol=1e-13)
            if found.root is None:
                continue
            omega = math.exp(found.root)
            lam = _return_ratio_eigenvalues(G, np.array([omega]))[0]
            lam = lam[np.argmin(np.abs(np.abs(lam) - 1.0))]
            best = min(best, float(np.mod(np.angle(lam), 2 * math.pi)) / omega)
    return best


def _scanned_delay_margin(loop: Loop, delay_max: float) -> float:
    """The sampled loop's margin: whole samples d Ts are stepped from the continuous
    margin less two samples (stepping down first while unstable) until the first unstable
    one, then the fraction of a sample by :func:`~ersa.numerics.find_root`."""
    Ts = loop.sample_time

    def growth(tau: float) -> float:
        return closed_loop_growth(loop.replace(delay=tau))
    guess = _exact_delay_margin(loop.replace(sample_time=None))
    top = int(math.floor(delay_max / Ts))
    d = min(top, max(0, int(guess / Ts) - 2)) if math.isfinite(guess) else 0
    value = growth(d * Ts)
    while d > 0 and value >= 0:
        d -= 1
        value = growth(d * Ts)
    while d < top:
        following = growth((d + 1) * Ts)
        if following >= 0:
            found = find_root(growth, d * Ts, (d + 1) * Ts, f_lo=value, f_hi=following,
                              xtol=1e-9)
            return float(found.root if found.root is not None else d * Ts)
        d, value = d + 1, following
    return math.inf


def gain_margins(loop: Loop, *, pade_order: int = 3, gain_max: float = 100.0
                 ) -> tuple[float, float]:
    """The interval (κ_low, κ_high) of a factor on the controller around κ = 1 keeping the
    loop (with its delay, lag and sampling) stable; κ_low = 0 when the open loop is stable,
    κ_high = inf when no factor up to ``gain_max`` destabilises it; (nan, nan) when κ = 1
    is unstable.

    Parameters
    ----------
    loop : Loop
    pade_order : int
        Order of the Padé approximation of the delay.
    gain_max : float
        Largest factor searched.

    Examples
    --------
    >>> import numpy as np
    >>> from ersa.margins import Loop, gain_margins
    >>> loop = Loop(np.array([[0.5]]), np.array([[1.0]]), np.array([[-2.0]]))
    >>> low, high = gain_margins(loop)   # stable for 2κ > 0.5
    >>> round(low, 6), high
    (0.25, inf)
    """
    def growth(kappa: float) -> float:
        return closed_loop_growth(loop, kappa, pade_order)
    if growth(1.0) >= 0:
        return math.nan, math.nan
    down = np.linspace(1.0, 0.0, 101)
    up = np.geomspace(1.0, gain_max, 121)
    return _first_switch(growth, down, 0.0), _first_switch(growth, up, math.inf)


def _first_switch(growth, grid: np.ndarray, none: float) -> float:
    previous, f_previous = grid[0], growth(grid[0])
    for kappa in grid[1:]:
        value = growth(kappa)
        if value >= 0:
            found = find_root(growth, previous, kappa, f_lo=f_previous, f_hi=value, xtol=1e-10)
            return float(found.root if found.root is not None else kappa)
        previous, f_previous = kappa, value
    return none


# --------------------------------------------------------------------------- bridge
def actuated_critical_speed(model: BridgeModel, settings: MarginSettings = MarginSettings(), *,
                            delay: float | None = None, ideal: bool = False) -> float | None:
    """Linear critical speed [m/s] with the model's actuator (delay by Padé, lag, ZOH).

    Parameters
    ----------
    model : BridgeModel
    settings : MarginSettings
        The sweep, the Padé order and the arm angle of the linearisation.
    delay : float, optional
        Replaces the actuator's own delay [s].
    ideal : bool
        Leave the actuator out (the plain :func:`ersa.flutter.critical_speed` then).

    Examples
    --------
    >>> import ersa
    >>> from ersa.margins import actuated_critical_speed
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()), "memd")
    >>> round(actuated_critical_speed(model), 1), round(actuated_critical_speed(model,
    ...                                                                   delay=0.5), 1)
    (50.0, 50.5)
    """
    from ersa.flutter.modes import first_crossing
    from ersa.flutter.statespace import operating_point, sweep_speeds

    state = operating_point(model, settings.gamma)
    speeds = sweep_speeds(settings.v_range, settings.v_step)

    def growth(v: float) -> float:
        loop = loop_at(model, v, state, ideal=ideal)
        if delay is not None:
            loop = loop.replace(delay=delay)
        return closed_loop_growth(loop, 1.0, settings.pade_order)
    rates = np.array([growth(v) for v in speeds])
    found = first_crossing(rates, speeds, lambda v, _i: growth(v), settings.tol)
    return None if found is None else found.v


@dataclass(frozen=True)
class Margins:
    """The margins of one damper at one wind speed, and the critical speed against delay.

    Attributes
    ----------
    v : float
        Wind speed of the margins [m/s].
    delay_margin : float
        Largest common delay on all inputs that keeps the loop stable at v [s] (inf: none
        destabilises it).
    gain_margin_low, gain_margin_high : float
        Ends of the stable interval of a factor on the controller [-].
    v_crit : float or None
        Linear critical speed with the actuator [m/s].
    v_crit_ideal : float or None
        The same with an ideal actuator [m/s].
    curve : dict
        ``{"v": [...], "delay_margin": [...]}``: the delay margin at each speed, i.e. the
        critical speed as a function of the delay.
    """

    damper: str
    v: float
    delay_margin: float
    gain_margin_low: float
    gain_margin_high: float
    v_crit: float | None
    v_crit_ideal: float | None
    actuator: dict | None
    method: str
    curve: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The figures ``ersa margins --json`` prints."""
        return {"damper": self.damper, "v": self.v, "delay_margin": self.delay_margin,
                "gain_margin_low": self.gain_margin_low,
                "gain_margin_high": self.gain_margin_high, "v_crit": self.v_crit,
                "v_crit_ideal": self.v_crit_ideal, "actuator": self.actuator,
                "method": self.method, "curve": self.curve}


def compute_margins(model: BridgeModel, settings: MarginSettings = MarginSettings()) -> Margins:
    """Delay and gain margins of ``model``'s controller through its actuator at
    ``settings.v``, with the critical speed against the delay.

    Parameters
    ----------
    model : BridgeModel
        A damper with a controller (and optionally an actuator).
    settings : MarginSettings

    Examples
    --------
    >>> import ersa
    >>> from ersa.margins import MarginSettings, compute_margins
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()), "memd")
    >>> m = compute_margins(model, MarginSettings(v=40.0, curve_points=5))
    >>> m.delay_margin > 0, m.gain_margin_low < 1 < m.gain_margin_high
    (True, True)
    """
    try:
        return _compute_margins(model, settings)
    except InputError as exc:  # the sample time is the actuator table's key
        if exc.parameter == "sample_time" and model.actuator is not None:
            raise model.actuator.error("sample_time", str(exc)) from None
        raise


def _compute_margins(model: BridgeModel, settings: MarginSettings) -> Margins:
    from ersa.flutter.statespace import operating_point

    state = operating_point(model, settings.gamma)
    v_crit = actuated_critical_speed(model, settings)
    v_crit_ideal = v_crit if model.actuator is None else \
        actuated_critical_speed(model, settings, ideal=True)
    v = settings.v
    if v is None:
        if v_crit is None:
            raise InputError(f"no flutter between {settings.v_range[0]:g} and "
                             f"{settings.v_range[1]:g} m/s: give the speed of the margins "
                             "(--v)")
        v = 0.9 * v_crit
    loop = loop_at(model, v, state)
    tau = delay_margin(loop, pade_order=settings.pade_order, delay_max=settings.delay_max)
    low, high = gain_margins(loop, pade_order=settings.pade_order, gain_max=settings.gain_max)
    top = v_crit_ideal if v_crit_ideal is not None else settings.v_range[1]
    speeds = np.linspace(settings.v_range[0], top, settings.curve_points + 1)[1:]
    curve = {"v": speeds.tolist(),
             "delay_margin": [delay_margin(loop_at(model, s, state),
                                           pade_order=settings.pade_order,
                                           delay_max=settings.delay_max) for s in speeds]}
    method = ("discrete scan, sampled loop (c2d ZOH)" if loop.sample_time
              else "exact phase crossing") + f"; gains and v_crit with Padé order " \
                                             f"{settings.pade_order}"
    actuator = None if model.actuator is None else model.actuator.summary()
    return Margins(model.damper_name, float(v), tau, low, high, v_crit, v_crit_ideal,
                   actuator, method, curve)
