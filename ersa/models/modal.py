"""A span model from mode shapes: modal coordinates, strip-theory aerodynamics and
dampers at stations (docs/span.md).

The deck's motion is h(x, t) = Σ φh_i(x) q_i(t), likewise α and p. Its energies are
those of the section per length integrated along the span (Simpson on the stations of
the mode-shape file), so Lagrange (:func:`~ersa.models.lagrange.euler_lagrange`) gives the
generalised mass M_ij = ∫ … dx; the modal stiffness and damping are ω_i² M_ii and
2 ζ_i ω_i M_ii. A damper module is used unchanged: at each of its stations it sees the
deck's h and α there, expressed through the q_i, and its energies and forces are
weighted by the length of deck it occupies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ersa.config import Config, QuasiSteadyAero, Section, StaticCoefficients
from ersa.errors import ConfigError, InputError
from ersa.models.aero import static_coefficients, wind_channels
from ersa.models.coordinates import Coordinates, Motion
from ersa.models.damper import Damper
from ersa.rfa.approximation import RationalFunctionApproximation
from ersa.structure import COMPONENTS, ModalStructure, Placement

RANK_TOL = 1e-12
"""Relative singular value below which a lag's strip coupling is dropped (exact zero)."""


def mode_coordinate(name: str) -> str:
    """The modal coordinate of mode ``name``: ``q_NAME``."""
    return f"q_{name}"


class StationCoordinates(Coordinates):
    """The coordinates a damper sees at one station: its own names (``h``, ``alpha``,
    ``gamma`` …) stand for expressions of the model's coordinates.

    :meth:`velocity` differentiates along all of the model's coordinates, so a damper's
    kinematics work unchanged.
    """

    def __init__(self, names: tuple[str, ...], values: ca.SX, rates: ca.SX,
                 model_q: ca.SX, model_qdot: ca.SX) -> None:
        self.names = tuple(names)
        self._values, self._rates = values, rates
        self.q, self.qdot = model_q, model_qdot

    def __getitem__(self, name: str) -> ca.SX:
        return self._values[self.index(name)]

    def rate(self, name: str) -> ca.SX:
        return self._rates[self.index(name)]

    def gradient(self, name: str) -> ca.SX:
        """∂(local coordinate)/∂q of the model: the virtual-work map of a force on it."""
        return ca.gradient(self[name], self.q)


class StationMotion(Motion):
    """:class:`~ersa.models.coordinates.Motion` at a station: accelerations of the local
    coordinates from the model's (the local ones are linear in the model's)."""

    def __init__(self, local: StationCoordinates, accelerations: ca.SX, d_dt) -> None:
        super().__init__(local, accelerations, d_dt)

    def acceleration(self, name: str) -> ca.SX:
        local = self.coordinates
        return ca.jtimes(local[name], local.q, self.accelerations)


@dataclass(frozen=True, eq=False)
class Device:
    """One station of a damper: where, with which weight [m], and its local coordinates."""

    x: float
    weight: float
    coordinates: StationCoordinates
    inputs: ca.SX
    suffix: str


@dataclass(frozen=True, eq=False)
class ModalInfo:
    """What a span model adds to :class:`~ersa.models.system.BridgeModel`.

    Attributes
    ----------
    structure : ModalStructure
    modes : tuple of str
        Mode names, in the order of the modal coordinates ``q_NAME``.
    reference : float
        The station [m] where the outputs ``h`` and ``alpha`` are taken (the largest α of
        the first torsional mode), and where ``initial_state(alpha=…)`` sets α.
    stations : tuple of float
        The damper's stations [m] (quadrature points of a distributed damper).
    lag_ranks : tuple of int
        Lag states per RFA lag (docs/span.md: the rank of that lag's strip coupling).
    placement : Placement or None
    shape : numpy.ndarray or None
        A distributed damper's coordinate shape ψ at its stations.
    mass_ratio : float or None
        The damper's total moving mass over the deck's, Σ ℓ m_c / ∫ m dx (J2).
    """

    structure: ModalStructure
    modes: tuple[str, ...]
    reference: float
    stations: tuple[float, ...] = ()
    lag_ranks: tuple[int, ...] = ()
    placement: Placement | None = None
    shape: np.ndarray | None = None
    mass_ratio: float | None = None

    def alias(self, name: str) -> tuple[int, float]:
        """State index and reference-station amplitude of the first torsional (``alpha``)
        or vertical (``h``) mode, for ``initial_state(alpha=…)``."""
        component = 1 if name == "alpha" else 0
        j = self.structure.dominant(COMPONENTS[component])
        if j is None:
            raise InputError(f"the span model has no {'torsional' if component else 'vertical'}"
                             f" mode (modes {', '.join(self.modes)}) to set an initial {name} "
                             "with", "x0")
        amplitude = float(self.structure.shape_at(self.reference)[component, j])
        if amplitude == 0:
            raise InputError(f"mode {self.modes[j]} has no {name} at the reference station "
                             f"{self.reference:g} m to set an initial {name} with", "x0")
        return j, amplitude

    def deck_at(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(h, α, p) at stations x [m] for modal coordinates q (..., n_modes):
        shape (..., len(x), 3)."""
        phi = self.structure.shape_at(np.atleast_1d(np.asarray(x, dtype=float)))
        return np.einsum("xcm,...m->...xc", phi, np.asarray(q, dtype=float))


def reference_station(structure: ModalStructure) -> float:
    """The station of the largest |α| of the first torsional mode (else |h| of the first
    vertical), where a span model reports ``h`` and ``alpha``."""
    j = structure.dominant("alpha")
    component = 1
    if j is None:
        j, component = structure.dominant("h") or 0, 0
    return float(structure.x[int(np.argmax(np.abs(structure.shapes[:, component, j])))])


def modal_aero_matrices(structure: ModalStructure, rfa: RationalFunctionApproximation,
                        half_width: float, lateral: tuple[np.ndarray, np.ndarray] | None = None
                        ) -> dict[str, object]:
    """Strip-theory integrals of the RFA, Eq. (18), against the mode shapes.

    With Φ_s(x) = diag(1/b, 1) (φh, φα)(x), the modal matrices are
    K_n = ∫ Φ_sᵀ A_n Φ_s dx (n = 0, 1, 2) [m], and each lag j, whose state obeys
    ẋ_j(x) = −(v/b) R_j x_j(x) + E_j Φ_s(x) q̇ at every x, couples the modes through
    G_j = ∫ (Φ_sᵀ D_j)(E_j Φ_s) dx. Writing G_j = P_j Σ_j Q_jᵀ (SVD, rank r_j), the lag
    states s_j = Σ_j Q_jᵀ z_j with ṡ_j = −(v/b) R_j s_j + Σ_j Q_jᵀ q̇ give the modal force
    P_j s_j exactly: r_j ≤ n_modes states per lag, r_j = 1 when all modes share one shape
    (the section). The lateral component p takes part only through ``lateral``: the
    3 × 3 (h/b, α, p/b) matrices A0, A1, A2 (:func:`lateral_matrices`, lag-free in the
    lateral entries), which then replace the RFA's A0, A1, A2.

    Returns
    -------
    dict with ``K0``, ``K1``, ``K2`` (n, n) and ``lags``: a list of (R_j, P_j, ΣQᵀ_j).
    """
    scale = np.array([1.0 / half_width, 1.0])
    phi = structure.shapes[:, :2, :] * scale[None, :, None]  # (n_x, 2, n)
    w = structure.weights

    def integral(matrix: np.ndarray) -> np.ndarray:
        return np.einsum("s,sam,ab,sbn->mn", w, phi, matrix, phi)

    out: dict[str, object] = {f"K{i}": integral(getattr(rfa, f"A{i}")) for i in range(3)}
    if lateral is not None:
        phi3 = structure.shapes * np.array([1.0 / half_width, 1.0, 1.0 / half_width]
                                           )[None, :, None]
        for i, matrix in enumerate(lateral):
            out[f"K{i}"] = np.einsum("s,sam,ab,sbn->mn", w, phi3, matrix, phi3)
    lags = []
    for j in range(rfa.n_lags):
        G = integral(np.outer(rfa.D[:, j], rfa.E[j, :]))
        U, sigma, Vt = np.linalg.svd(G)
        rank = int(np.sum(sigma > RANK_TOL * max(sigma.max(initial=0.0), 1e-300)))
        lags.append((float(rfa.lags[j]), U[:, :rank], sigma[:rank, None] * Vt[:rank]))
    out["lags"] = lags
    return out


def _distributed_points(structure: ModalStructure, placement: Placement
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature stations and Simpson weights [m] of a damper over ``extent``: the
    file's stations inside it, with the ends added."""
    from ersa.structure import span_weights

    x0, x1 = placement.extent or (0.0, structure.span)
    inside = structure.x[(structure.x > x0) & (structure.x < x1)]
    if inside.size + 2 > MAX_DAMPER_POINTS:  # each point is a device of the model
        return _resampled(x0, x1)
    x = np.concatenate([[x0], inside, [x1]])
    return x, span_weights(x)


MAX_DAMPER_POINTS = 201
"""Most quadrature points of a distributed damper: each is a device (with its own input)
of the model. A file with more stations inside the extent is sampled at this many equally
spaced points instead (the shapes are splines), which Simpson's rule integrates to far
better than the file's precision."""


def _resampled(x0: float, x1: float) -> tuple[np.ndarray, np.ndarray]:
    from ersa.structure import span_weights

    x = np.linspace(x0, x1, MAX_DAMPER_POINTS)
    return x, span_weights(x)


def _coordinate_shape(structure: ModalStructure, placement: Placement,
                      x: np.ndarray, source: str, damper: str) -> np.ndarray:
    """ψ(x) of distributed damper ``damper``'s own coordinates, scaled to max |ψ| = 1."""
    if placement.shape is not None:
        name, _, component = placement.shape.partition(".")
        j, c = structure.names.index(name), COMPONENTS.index(component)
    else:
        j, c = structure.dominant("alpha"), 1
        if j is None:
            j, c = structure.dominant("h"), 0
        if j is None:
            raise ConfigError(source, f"dampers.{damper}.shape", "no torsional or vertical mode "
                                                           "to shape a distributed damper: "
                                                           "give shape")
    psi = structure.shape_at(x)[:, c, j]
    peak = np.max(np.abs(structure.shapes[:, c, j]))
    if peak == 0:
        raise ConfigError(source, f"dampers.{damper}.shape",
                          f"{structure.names[j]}.{COMPONENTS[c]} is zero everywhere: choose a "
                          "component the mode has")
    return psi / peak


def _devices(damper: Damper, placement: Placement, structure: ModalStructure,
             q_modes: ca.SX, qd_modes: ca.SX, own: ca.SX, own_rates: ca.SX,
             model_q: ca.SX, model_qdot: ca.SX, source: str
             ) -> tuple[list[Device], np.ndarray | None]:
    """The damper's stations with the local coordinates its module sees there."""
    names = ("h", "alpha") + tuple(damper.coordinates)
    n_own, n_in = len(damper.coordinates), len(damper.inputs)
    devices: list[Device] = []
    if placement.distributed:
        x, weights = _distributed_points(structure, placement)
        psi = _coordinate_shape(structure, placement, x, source, damper.name)
        if not np.any(np.abs(psi) > 1e-9):
            raise ConfigError(source, f"dampers.{damper.name}.extent",
                              f"the damper's shape is zero over the extent {x[0]:g} to "
                              f"{x[-1]:g} m: it would not move")
        stations = [(xs, ws, psi[s] * own, psi[s] * own_rates)
                    for s, (xs, ws) in enumerate(zip(x, weights, strict=True))]
    else:
        psi = None
        stations = [(xs, placement.length, own[k * n_own:(k + 1) * n_own],
                     own_rates[k * n_own:(k + 1) * n_own])
                    for k, xs in enumerate(placement.positions)]
    phi = structure.shape_at(np.array([s[0] for s in stations]))
    keep = [k for k, s in enumerate(stations)
            if s[1] > 0 and (np.any(phi[k, :2]) or (psi is not None and psi[k] != 0))]
    if not keep or (psi is None and len(keep) < len(stations)):
        nodes = [f"{stations[k][0]:g}" for k in range(len(stations)) if k not in keep]
        raise ConfigError(source, f"dampers.{damper.name}.position"
                                  + ("s" if len(placement.positions) > 1 else ""),
                          f"x = {', '.join(nodes)} m is a node of every mode (h and alpha "
                          "are zero there): the damper would not move with the deck")
    for number, k in enumerate(keep):
        xs, weight, values, rates = stations[k]
        deck = ca.mtimes(ca.DM(phi[k, :2]), q_modes)
        deck_rates = ca.mtimes(ca.DM(phi[k, :2]), qd_modes)
        local = StationCoordinates(names, ca.vertcat(deck, values), ca.vertcat(deck_rates, rates),
                                   model_q, model_qdot)
        suffix = "" if len(keep) == 1 else f"_{number + 1}"
        devices.append(Device(float(xs), float(weight), local,
                              ca.SX.sym(f"u{suffix}", n_in), suffix))
    return devices, psi


def device_coordinates(config: Config, damper: Damper | None, q: Coordinates
                       ) -> tuple[list[Device], np.ndarray | None]:
    """The damper's devices on the span of ``config``, placed as its table says, with the
    local coordinates each sees in the span model's coordinates ``q`` (the modes' ``q_*``
    first, then the damper's own), and the damper's shape over its extent (or None)."""
    if damper is None:
        return [], None
    n_m = config.structure.n_modes
    return _devices(damper, config.placement(damper), config.structure, q.q[:n_m],
                    q.qdot[:n_m], q.q[n_m:], q.qdot[n_m:], q.q, q.qdot, config.source)


def device_power(damper: Damper, devices: list[Device], laws: list[ca.SX],
                 accelerations: ca.SX, d_dt, section: Section) -> dict[str, ca.SX]:
    """The damper's power terms summed over its devices, each weighted by its length ℓ
    [W: the whole deck's], with ``accelerations`` the span model's q̈ and ``d_dt`` the
    time derivative along the motion (Eq. 29 at each station)."""
    totals: dict[str, ca.SX] = {}
    for device, u in zip(devices, laws, strict=True):
        motion = StationMotion(device.coordinates, accelerations, d_dt)
        terms = damper.power(device.coordinates, u, motion, section)
        if "control" not in terms:
            raise ValueError(f"{type(damper).__name__}.power must return a 'control' term")
        for key, value in terms.items():
            totals[key] = totals.get(key, 0) + device.weight * value
    return totals


def _reference_device(devices: list[Device], reference: float) -> Device:
    return min(devices, key=lambda d: abs(d.x - reference))


def build_modal_model(config: Config, damper: Damper | None, *, aerodynamics: bool = True,
                      structural_damping: bool = True,
                      turbulence: str | tuple[str, ...] = "u") -> dict:
    """The expressions of the span model of ``config.structure`` with ``damper`` placed as
    its table says, for :func:`ersa.models.system.assemble_model` (the symbols first).

    Called by :func:`ersa.models.build_model` for a modal description; see there.
    """
    from ersa.models.aerodata import config_rfa
    from ersa.models.lagrange import euler_lagrange, solve_mass_matrix

    structure = config.structure
    section: Section = config.section
    modes = structure.names
    n_m = len(modes)
    mode_names = tuple(mode_coordinate(m) for m in modes)
    placement = config.placement(damper) if damper is not None else None
    if damper is None:
        own_names: tuple[str, ...] = ()
    elif placement.distributed:
        own_names = tuple(damper.coordinates)
    else:
        own_names = tuple(f"{c}_{k + 1}" if len(placement.positions) > 1 else c
                          for k in range(len(placement.positions)) for c in damper.coordinates)
    coordinates = mode_names + own_names
    q = Coordinates(coordinates)
    n = len(q)
    q_modes, qd_modes = q.q[:n_m], q.qdot[:n_m]
    devices, psi = device_coordinates(config, damper, q)
    inputs = ca.vertcat(*[d.inputs for d in devices]) if devices else ca.SX.zeros(0)
    rfa = config_rfa(config) if aerodynamics else None  # p-k needs no fit
    lateral = None
    if aerodynamics and np.any(structure.shapes[:, 2, :]):
        lateral = lateral_matrices(config, rfa)
    aero_mats = (modal_aero_matrices(structure, rfa, section.half_width, lateral)
                 if aerodynamics else None)
    ranks = tuple(P.shape[1] for _, P, _ in aero_mats["lags"]) if aero_mats else ()
    lags = ca.SX.sym("ae", sum(ranks))
    # "u": Eq. (21) fully coherent; "modal": the modal buffeting forces Q(t) [N] of a
    # spanwise field (ersa.models.aero.spanwise_buffeting) are the input
    loads = wind_channels(turbulence, ("u",), ("modal",)) == ("modal",)
    channels = mode_names if loads else ("u",)
    wind, wind_rate = ca.SX.sym("w", len(channels)), ca.SX.sym("w_dot", len(channels))
    speed = ca.SX.sym("v")
    external = ca.SX.sym("f", n_m)

    # the deck: ∫ (½ m ḣ² + S ḣ α̇ + ½ I α̇² + ½ m ṗ²) dx = ½ q̇ᵀ M q̇
    M = structure.generalized_mass(section.mass, section.inertia, section.static_unbalance)
    omega = np.array([m.omega for m in structure.modes])
    zeta = np.array([m.damping_ratio for m in structure.modes])
    kinetic = 0.5 * ca.mtimes([qd_modes.T, ca.DM(M), qd_modes])
    potential = 0.5 * ca.sumsqr(ca.DM(np.sqrt(omega**2 * np.diag(M))) * q_modes)
    forces = ca.vertcat(external, ca.SX.zeros(n - n_m))
    if structural_damping:
        forces[:n_m] -= ca.DM(2 * zeta * omega * np.diag(M)) * qd_modes
    laws = []
    for device in devices:
        local, u, ell = device.coordinates, device.inputs, device.weight
        kinetic += ell * damper.kinetic_energy(local, section)
        potential += ell * damper.potential_energy(local, u, section)
        for name, value in damper.generalized_forces(local, u, section).items():
            forces += ell * value * local.gradient(name)  # virtual work at the station
        laws.append(damper.control_law(local, section))
    law = ca.vertcat(*laws) if laws else ca.SX.zeros(0)
    equations = euler_lagrange(kinetic, potential, q, inputs)  # Eq. (6)

    mass = ca.SX(equations.mass_matrix)
    lag_rates = ca.SX.zeros(0)
    b, rho = section.half_width, config.air.density
    if aerodynamics:
        pref = math.pi * rho * b**2
        mass[:n_m, :n_m] += -pref * b**2 * aero_mats["K2"]  # A2 of Eq. (19), strip-integrated
        aero = pref * (speed**2 * ca.mtimes(ca.DM(aero_mats["K0"]), q_modes)
                       + speed * b * ca.mtimes(ca.DM(aero_mats["K1"]), qd_modes))
        rates, start = [], 0
        for (root, P, SQ), r in zip(aero_mats["lags"], ranks, strict=True):
            s = lags[start:start + r]
            aero += pref * speed**2 * ca.mtimes(ca.DM(P), s)
            rates.append(-(speed / b) * root * s + ca.mtimes(ca.DM(SQ), qd_modes))
            start += r
        lag_rates = ca.vertcat(*rates) if rates else ca.SX.zeros(0)
        forces[:n_m] += aero + (wind if loads else modal_buffeting(
            structure, config.static_coefficients, rho, b, q_modes, speed, wind))
    rhs_forces = forces - equations.coriolis - equations.potential
    if mass.is_constant():  # no damper kinematics in M: invert it once, numerically
        accelerations = ca.mtimes(ca.DM(np.linalg.inv(np.array(ca.evalf(mass)))), rhs_forces)
    else:
        accelerations = solve_mass_matrix(mass, rhs_forces)

    state = ca.vertcat(q.q, q.qdot, lags)
    state_rates = ca.vertcat(q.qdot, accelerations, lag_rates)
    forced = ca.substitute(state_rates, inputs, law)
    state_rates = ca.substitute(state_rates, external, ca.DM.zeros(n_m))
    closed = ca.substitute(forced, external, ca.DM.zeros(n_m))

    def d_dt(expression: ca.SX) -> ca.SX:
        return ca.jtimes(expression, state, closed) + ca.jtimes(expression, wind, wind_rate)

    reference = reference_station(structure)
    phi_ref = structure.shape_at(reference)
    output_names: list[str] = []
    output_values: list[ca.SX] = []
    input_names = tuple(f"{i}{d.suffix}" for d in devices for i in damper.inputs) \
        if damper is not None else ()
    if damper is not None and devices:
        n_in = len(damper.inputs)
        if placement.distributed:  # the inputs at the reference station, as in the section
            k = devices.index(_reference_device(devices, reference))
            output_names += list(damper.inputs)
            output_values.append(law[k * n_in:(k + 1) * n_in])
        else:
            output_names += list(input_names)
            output_values.append(law)
        solved = ca.substitute(accelerations, inputs, law)
        report = [d for d in devices if not placement.distributed] or \
            [_reference_device(devices, reference)]
        laws_of = [law[k * len(damper.inputs):(k + 1) * len(damper.inputs)]
                   for k in range(len(devices))]
        totals = device_power(damper, devices, laws_of, solved, d_dt, section)
        for device, u in zip(devices, laws_of, strict=True):
            motion = StationMotion(device.coordinates, solved, d_dt)
            if device in report:
                suffix = "" if placement.distributed else device.suffix
                for key, value in damper.signals(device.coordinates, u, motion, section).items():
                    output_names.append(f"{key}{suffix}")
                    output_values.append(value)
        for key, value in totals.items():
            output_names.append("power" if key == "control" else f"power_{key}")
            output_values.append(value)
    else:
        output_names.append("power")
        output_values.append(ca.SX(0))
    # the deck at the reference station, for the analyses that read h and alpha
    reference_map = ca.DM(phi_ref[:2])
    output_names += ["h", "alpha", "h_dot", "alpha_dot", "h_ddot", "alpha_ddot"]
    output_values += [ca.mtimes(reference_map, q_modes), ca.mtimes(reference_map, qd_modes),
                      ca.mtimes(reference_map, closed[n:n + n_m])]
    output_names += [f"{name}_ddot" for name in coordinates]
    output_names += [f"load_{c}" for c in channels] if loads else ["wind"]
    output_values += [closed[n:2 * n], wind]

    energy = ca.substitute(kinetic + potential, inputs, law)
    state_names = (coordinates + tuple(f"{c}_dot" for c in coordinates)
                   + tuple(f"ae{i + 1}" for i in range(lags.numel())))
    deck_mass = float(structure.weights @ structure.per_length(section.mass,
                                                               section.inertia)[0])
    ratio = None
    if damper is not None:  # deck occupied: the extent, or ℓ per device
        x0, x1 = placement.extent or (0.0, structure.span)
        occupied = x1 - x0 if placement.distributed else \
            placement.length * len(placement.positions)
        ratio = occupied * damper.total_mass / deck_mass
    info = ModalInfo(structure, modes, reference, tuple(d.x for d in devices), ranks,
                     placement, psi, ratio)
    return {"symbols": (state, inputs, wind, wind_rate, speed, external),
            "closed": closed, "open_loop": state_rates, "forced": forced, "law": law,
            "outputs": ca.vertcat(*output_values), "energy": energy,
            "state_names": state_names, "coordinate_names": coordinates,
            "input_names": input_names, "output_names": tuple(output_names),
            "equations": equations, "section": section, "damper": damper,
            "aerodynamics": aerodynamics, "source": config.source, "modal": info,
            "wind_names": channels}


def modal_buffeting(structure: ModalStructure, static: StaticCoefficients | None,
                    density: float, half_width: float, q_modes: ca.SX, wind_speed: ca.SX,
                    fluctuation: ca.SX) -> ca.SX:
    """Eq. (21) per station for a fully coherent v(t), integrated against the modes
    (spanwise turbulence: :meth:`ModalStructure.modal_forces` on per-station loads)."""
    if static is None:
        return ca.SX.zeros(q_modes.numel())
    b, w = half_width, structure.weights
    alpha = ca.mtimes(ca.DM(structure.shapes[:, 1, :]), q_modes)  # α at the stations
    if static.tabulated:  # casadi.pw_lin takes one angle at a time
        pairs = [static_coefficients(static, alpha[s]) for s in range(alpha.numel())]
        lift, moment = ca.vertcat(*[p[0] for p in pairs]), ca.vertcat(*[p[1] for p in pairs])
    else:
        lift, moment = static_coefficients(static, alpha)
    prefactor = math.pi * density * wind_speed * b**2 * fluctuation
    f_h = -2 * prefactor / b * lift
    f_a = 4 * prefactor * moment
    return (ca.mtimes(ca.DM((w[:, None] * structure.shapes[:, 0, :]).T), f_h)
            + ca.mtimes(ca.DM((w[:, None] * structure.shapes[:, 1, :]).T), f_a))


def station_response(model, states: np.ndarray, stations) -> dict[str, np.ndarray]:
    """h [m], α [rad] (and p [m] where the modes have it) at stations x [m] from the states
    of a span model (n_t, n_states), and the coordinates of a distributed damper there
    (ψ(x) times its generalised ones): named ``h@x``, ``alpha@x``, ``gamma@x`` …"""
    info = model.modal
    if info is None:
        raise ConfigError(model.source, "structure", "stations need a span model "
                                                     '([structure] model = "modal")')
    xs = np.atleast_1d(np.asarray(stations, dtype=float))
    span = info.structure.span
    if np.any(xs < 0) or np.any(xs > span):
        raise ConfigError(model.source, "stations", f"must lie on the span, 0 to {span:g} m")
    q = states[:, [model.index(mode_coordinate(m)) for m in info.modes]]
    deck = info.deck_at(xs, q)  # (n_t, n_x, 3)
    lateral = np.any(info.structure.shapes[:, 2, :])
    out: dict[str, np.ndarray] = {}
    psi = None
    damper = model.damper
    if damper is not None and info.placement is not None and info.placement.distributed:
        psi = _coordinate_shape(info.structure, info.placement, xs, model.source,
                                model.damper_name)
        inside = (xs >= (info.placement.extent or (0, span))[0]) & \
            (xs <= (info.placement.extent or (0, span))[1])
        psi = np.where(inside, psi, 0.0)
    for k, x in enumerate(xs):
        out[f"h@{x:g}"] = deck[:, k, 0]
        out[f"alpha@{x:g}"] = deck[:, k, 1]
        if lateral:
            out[f"p@{x:g}"] = deck[:, k, 2]
        if psi is not None:
            for c in damper.coordinates:
                out[f"{c}@{x:g}"] = psi[k] * states[:, model.index(c)]
    return out


def with_stations(model, result, stations):
    """A :class:`~ersa.sim.result.SimulationResult` with the outputs of
    :func:`station_response` appended (CSV columns, ``result["alpha@812"]``)."""
    import dataclasses

    extra = station_response(model, result.states, stations)
    names = tuple(extra)
    values = np.column_stack([extra[n] for n in names])
    units = dict(result.units)
    units.update({n: {"h": "m", "alpha": "rad", "p": "m"}.get(n.split("@")[0],
                                                               units.get(n.split("@")[0], ""))
                  for n in names})
    return dataclasses.replace(result, outputs=np.column_stack([result.outputs, values]),
                               output_names=result.output_names + names, units=units)


def lateral_transfer(config: Config):
    """Q(k) of the (h/b, α, p/b) forces, shape (3, 3), or None when the description has no
    lateral data: the quasi-steady model's closed form, or measured lateral derivatives
    (P*, H5*, H6*, A5*, A6*) beside the in-plane ones, interpolated in V* and extrapolated
    by their policies as the in-plane ones are (docs/derivatives.md)."""
    from ersa.models.aerodata import aero_derivatives

    aero = config.aero
    if isinstance(aero, QuasiSteadyAero):
        return aero.coefficients.transfer3
    data = aero_derivatives(aero)
    if not data.lateral:
        return None
    return data.transfer3  # one evaluation per call, vectorised in k (p-k's many calls)


def lateral_matrices(config: Config, rfa: RationalFunctionApproximation
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A0, A1, A2 (3 × 3, x = (h/b, α, p/b)) for the state space of a span model whose
    modes move laterally: the quasi-steady model's exact ones, or, for measured lateral
    derivatives, the RFA's in-plane matrices with the lateral entries fitted lag-free,
    Q ≈ A0 + ik A1 + (ik)² A2 by least squares on the data's k (exact for quasi-steady
    data); None without lateral data (the lateral motion then has no aerodynamic force)."""
    if isinstance(config.aero, QuasiSteadyAero):
        A0, A1 = config.aero.coefficients.matrices3()
        return A0, A1, np.zeros((3, 3))
    transfer = lateral_transfer(config)
    if transfer is None:
        return None
    from ersa.models.aerodata import aero_derivatives

    k = aero_derivatives(config.aero).k
    Q = transfer(k)
    A = [np.zeros((3, 3)) for _ in range(3)]
    for n in range(3):
        A[n][:2, :2] = getattr(rfa, f"A{n}")
    design_re = np.column_stack([np.ones_like(k), -k**2])
    for r in range(3):
        for c in range(3):
            if r < 2 and c < 2:
                continue
            (a0, a2), *_ = np.linalg.lstsq(design_re, Q[:, r, c].real, rcond=None)
            a1 = float(np.linalg.lstsq(k[:, None], Q[:, r, c].imag, rcond=None)[0][0])
            A[0][r, c], A[1][r, c], A[2][r, c] = a0, a1, a2
    return A[0], A[1], A[2]
