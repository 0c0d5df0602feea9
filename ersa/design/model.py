"""Design models for any damper: the open loop linearised by CasADi (docs/design.md).

For each operating point the damper declares (:meth:`Damper.operating_points`: one at
rest, or one per vertex of its scheduling parameter ρ, e.g. γ = 0 and π for ERA) and each
design wind speed (``None``: without air), the Jacobians of ``model.rhs_open`` give

    ẋ = A x + B_u u + B_w w,    y = C x,

with u in the damper input's SI unit, w the wind fluctuation [m/s] and y the chosen
measurements. Nothing is retyped per device. States that only integrate and feed back
nowhere (the free RMD rotor angle, as in :func:`ersa.flutter.statespace.coupled_states`)
are removed, the same way in every model, unless they are measured. On a span model the
design model is written on the signals the damper reads at its station (docs/span.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ersa.config import Config
from ersa.errors import ErsaError
from ersa.flutter.aeromodel import build_model
from ersa.flutter.statespace import coupled_states
from ersa.models.coordinates import Coordinates
from ersa.models.feedback import measurement_problem, signal_names
from ersa.models.linear import control_gain, open_loop
from ersa.models.system import BridgeModel


@dataclass(frozen=True, eq=False)
class LinearModel:
    """ẋ = A x + B_u u + B_w w, y = C_meas x at one operating point and wind speed.

    Attributes
    ----------
    A, B_u, B_w : numpy.ndarray
        (n, n), (n, m) and (n, 1); time in s, u in :attr:`input_units`, w in m/s.
    C_meas : numpy.ndarray
        (p, n): the measurements y (rows named by :attr:`measurement_names`).
    state_names, input_names, measurement_names, input_units : tuple of str
    speed : float or None
        Mean wind speed [m/s]; None for the model without air.
    vertex : float or None
        The scheduling parameter ρ of the operating point (None: not scheduled).
    operating_point : dict
        The coordinates that are not zero at the operating point [rad or m].
    aero : str
        Which aerodynamics the model has: ``""`` the nominal, else the label of a
        perturbed one (``"worst case"``, ``"sample 7"``) of a robust design.
    """

    A: np.ndarray
    B_u: np.ndarray
    B_w: np.ndarray
    C_meas: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    measurement_names: tuple[str, ...]
    input_units: tuple[str, ...]
    speed: float | None
    vertex: float | None
    operating_point: dict
    aero: str = ""

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def label(self) -> str:
        """e.g. ``"v = 45 m/s, rho = +1"`` or ``"worst case: v = 45 m/s"``."""
        air = "no air" if self.speed is None else f"v = {self.speed:g} m/s"
        return ((f"{self.aero}: " if self.aero else "") + air
                + ("" if self.vertex is None else f", rho = {self.vertex:+g}"))


def default_measurements(config: Config, damper) -> tuple[str, ...]:
    """Every coordinate and rate that feeds back in the open loop (no lag states)."""
    return design_models(config, damper, speeds=[None])[0].measurement_names


def _damper(config: Config, damper):
    damper_obj = config.resolve_damper(damper, default=True)
    if damper_obj is None or not damper_obj.inputs:
        raise ErsaError(f"{config.source}: dampers: a design needs a damper with inputs")
    return dataclasses.replace(damper_obj, controller=None)


def _scheduling_signals(damper_obj, coordinate_names: Sequence[str]) -> set[str]:
    """Coordinates (and their rates) the scheduling parameter depends on: a free arm angle
    integrates in the open loop, but the feedback must hold it (ERA's γ_i)."""
    q = Coordinates(tuple(coordinate_names))
    rho = damper_obj.scheduling(q)
    if rho is None:
        return set()
    return {name for name in coordinate_names if ca.depends_on(rho, q[name])} | \
        {f"{name}_dot" for name in coordinate_names if ca.depends_on(rho, q[name])}


def _local_signals(config: Config, damper_obj) -> tuple:
    """A span model's device signals: the names the damper's control law reads at its
    station (``h``, ``alpha``, its own coordinates, their rates) and, per device k, the
    rows C_k (signals × states of the model without air) with y_k = C_k x, found from the
    control law's Jacobian (docs/span.md). Returns (names, C of shape (devices, signals,
    states), inputs per device, the state names of C's columns)."""
    from ersa.controllers import StateFeedback

    names = signal_names(("h", "alpha") + tuple(damper_obj.coordinates))
    n_in = len(damper_obj.inputs)
    rows = []
    for j in range(len(names)):
        gain = tuple(tuple(float(i == j) for i in range(len(names))) for _ in range(n_in))
        probe = build_model(config, dataclasses.replace(
            damper_obj, controller=StateFeedback(names, gain)), aerodynamics=False)
        jac = control_gain(probe)
        rows.append(jac[::n_in, :])  # input 0 of every device
    return names, np.stack(rows, axis=1), n_in, probe.state_names


def _span_form(config: Config, damper_obj, model: BridgeModel, A, B_u, B_w, local):
    """The design model of a span model on the damper's own signals: every device runs
    the same law u_k = K y_k, so the design needs y_k = s_k y_ref (one device, or a
    distributed damper whose shape matches the deck motion it reads); then
    Σ_k B_k u_k = (Σ_k s_k B_k) K y_ref, and the states are changed to z = (y_ref, rest)
    so that the measured signals are states, as on the section (docs/span.md)."""
    names, C_all, n_in, probe_names = local
    C = np.zeros(C_all.shape[:2] + (model.n_states,))  # the lag states are not read
    for i, name in enumerate(probe_names):
        C[:, :, model.index(name)] = C_all[:, :, i]
    ref = int(np.argmax(np.linalg.norm(C, axis=(1, 2))))
    C_ref = C[ref]
    scale = np.einsum("kij,ij->k", C, C_ref) / np.sum(C_ref**2)
    if np.max(np.abs(C - scale[:, None, None] * C_ref)) > 1e-9 * np.max(np.abs(C_ref)):
        raise ErsaError(f"{config.source}: dampers.{damper_obj.name}: its devices read "
                        "signals that are not proportional to one another (several "
                        "stations on several modes): ersa design takes one device, or a "
                        "damper distributed with the shape of the motion it reads "
                        "(docs/span.md)")
    B_eff = sum(s * B_u[:, k * n_in:(k + 1) * n_in] for k, s in enumerate(scale))
    read = [j for j in range(len(names)) if np.any(C_ref[j])]
    T, z_names = [C_ref[j] for j in read], [names[j] for j in read]
    for i, name in enumerate(model.state_names):  # complete T with the model's own states
        row = np.eye(model.n_states)[i]
        if np.linalg.matrix_rank(np.vstack(T + [row])) > len(T):
            T.append(row)
            z_names.append(name)
    T = np.vstack(T)
    T_inv = np.linalg.inv(T)
    return T @ A @ T_inv, T @ B_eff, T @ B_w, tuple(z_names)


def design_models(config: Config, damper, *, speeds: Sequence[float | None],
                  measurements: Sequence[str] | None = None,
                  vertices: Sequence[float | None] | None = None) -> list[LinearModel]:
    """The linear design models of ``damper`` over its vertices × ``speeds``.

    Parameters
    ----------
    config : Config
    damper : str or Damper
        A damper of ``config`` by name (or the file's only one), or a description.
    speeds : sequence of float or None
        Design mean wind speeds [m/s]; ``None`` is the model without air.
    measurements : sequence of str, optional
        Measured signals (coordinates and ``<name>_dot`` rates); by default every
        coordinate and rate that feeds back (:func:`default_measurements`).
    vertices : sequence of float or None, optional
        Which of the damper's operating points (by ρ) to use; all by default.

    Returns
    -------
    list of LinearModel
        Ordered vertex by vertex, speed by speed; every model has the same states, but
        a model without air has no lag states.

    Examples
    --------
    >>> import ersa
    >>> from ersa.design import design_models
    >>> models = design_models(ersa.load_config(ersa.example_path()), "era",
    ...                        speeds=[45.0])
    >>> [m.vertex for m in models], models[0].input_units
    ([1.0, -1.0], ('N m/m', 'N m/m'))
    >>> models[0].state_names[-2:]
    ('ae1', 'ae2')
    """
    if not speeds:
        raise ErsaError("design_models: give at least one design speed (None: no air)")
    damper_obj = _damper(config, damper)
    points = damper_obj.operating_points()
    if vertices is not None:
        wanted = list(vertices)
        points = tuple(p for p in points if p[0] in wanted)
        if not points:
            known = ", ".join(str(p[0]) for p in damper_obj.operating_points())
            raise ErsaError(f"{damper_obj.name}: no operating point with rho in {wanted} "
                            f"(known: {known})")
    built = {aero: build_model(config, damper_obj, aerodynamics=aero)
             for aero in {s is not None for s in speeds}}
    reference = built[True] if True in built else built[False]
    raw = []  # (state names, vertex, point, A, B_u, B_w, speed)
    span = config.structure is not None
    local = _local_signals(config, damper_obj) if span else None
    for rho, point in points:
        for speed in speeds:
            model = built[speed is not None]
            x0 = model.initial_state(**point)
            A, B_u, B_w, f = open_loop(model, speed or 0.0, x0)
            if np.max(np.abs(f)) > 1e-9 * max(1.0, np.max(np.abs(A))):
                raise ErsaError(f"{damper_obj.name}: the operating point {point or 'at rest'} "
                                "is not an equilibrium of the open loop")
            # one fluctuation drives every wind channel (a vertical gust's too)
            B_w = B_w.sum(axis=1, keepdims=True)
            names = model.state_names
            if span:
                A, B_u, B_w, names = _span_form(config, damper_obj, model, A, B_u, B_w, local)
            raw.append((names, rho, point, A, B_u, B_w, speed))
    coordinates = ("h", "alpha") + tuple(damper_obj.coordinates) if span \
        else reference.coordinate_names
    signals = signal_names(coordinates)
    order = max((r[0] for r in raw), key=len)
    if measurements is None:  # the signals that couple, and what ρ depends on
        coupled = {names[i] for names, *_, A, _, _, _ in raw
                   for i in coupled_states(A)} | _scheduling_signals(damper_obj, coordinates)
        measurements = tuple(n for n in order if n in coupled and n in signals)
    measurements = tuple(measurements)
    for name in measurements:
        problem = measurement_problem(name, coordinates)
        if problem:
            raise ErsaError(f"{config.source}: dampers.{damper_obj.name}: {problem}")
    # one state set for all models: a state stays if it couples in any model or is measured
    kept: set[str] = set()
    for names, *_, A, _, _, _ in raw:
        protect = [names.index(n) for n in measurements if n in names]
        kept |= {names[i] for i in coupled_states(A, protect)}
    input_names = tuple(damper_obj.inputs) if span else tuple(reference.input_names)
    models = []
    for all_names, rho, point, A, B_u, B_w, speed in raw:
        idx = [i for i, n in enumerate(all_names) if n in kept]
        names = tuple(all_names[i] for i in idx)
        C = np.zeros((len(measurements), len(idx)))
        for r, name in enumerate(measurements):
            C[r, names.index(name)] = 1.0
        models.append(LinearModel(
            A=A[np.ix_(idx, idx)], B_u=B_u[idx, :], B_w=B_w[idx, :], C_meas=C,
            state_names=names, input_names=input_names,
            measurement_names=measurements,
            input_units=tuple(damper_obj.input_units) or ("-",) * len(input_names),
            speed=None if speed is None else float(speed), vertex=rho,
            operating_point=dict(point)))
    return models

