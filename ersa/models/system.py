"""Assemble deck, damper and aerodynamics into one CasADi model.

The state is x = (q, q̇, x_ae): the generalised coordinates (``h``, ``alpha`` and the
damper's own), their rates, and the N aerodynamic lag states ``ae1`` … ``aeN``. The
inputs are the wind fluctuation v(t) [m/s] (buffeting, Eq. 21) and, as a parameter, the
mean wind speed v [m/s], so one model serves a whole sweep over v.
"""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ersa.config import Config, Section
from ersa.errors import ConfigError, ErsaError
from ersa.models.actuator import end_stop_forces
from ersa.models.aero import aeroelastic_terms, buffeting_forces, wind_channels
from ersa.models.aerodata import config_rfa
from ersa.models.coordinates import Coordinates, Motion
from ersa.models.damper import Damper
from ersa.models.deck import (
    DECK_COORDINATES,
    deck_damping_forces,
    deck_kinetic_energy,
    deck_potential_energy,
)
from ersa.models.lagrange import EquationsOfMotion, euler_lagrange, solve_mass_matrix
from ersa.numerics import content_key

_KEEP = object()


@dataclass(frozen=True, eq=False)
class BridgeModel:
    """The equations of motion of a deck with (optionally) a damper, as CasADi functions.

    Build one with :func:`build_model`.

    Attributes
    ----------
    rhs : casadi.Function
        Closed loop ``rhs(x, w, v) -> xdot``: state, wind fluctuation v(t) [m/s] and mean
        wind speed v [m/s].
    rhs_open : casadi.Function
        Open loop ``rhs_open(x, u, w, v) -> xdot`` with the control inputs u explicit.
    rhs_forced : casadi.Function
        Closed loop with external generalised forces f = (F_h [N/m], M_α [N m/m]) on the
        deck: ``rhs_forced(x, f, w, v) -> xdot`` (frequency-domain aerodynamics, p-k).
    control : casadi.Function
        The control law ``control(x) -> u``.
    outputs : casadi.Function
        ``outputs(x, w, wdot, v) -> y``, named by :attr:`output_names`: the control
        inputs, the power terms (``power`` is |W_c| of Eq. 29), damper signals, the
        accelerations ``<coordinate>_ddot`` and the wind fluctuation ``wind``.
    energy : casadi.Function
        Mechanical energy ``energy(x) -> T + V`` [J/m] (no aerodynamic energy).
    outputs_open : casadi.Function or None
        ``outputs_open(x, u, w, wdot, v) -> y``, the same outputs with the power terms,
        the damper's signals and the accelerations of the inputs u actually applied (an
        actuator's, docs/actuators.md); the ``<input>`` outputs stay the law at x. None
        without a damper, or when the damper's outputs need the rate of an input (MEMD's
        u̇, ü), which u alone does not give.
    """

    state_names: tuple[str, ...]
    coordinate_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    rhs: ca.Function
    rhs_open: ca.Function
    rhs_forced: ca.Function
    control: ca.Function
    outputs: ca.Function
    energy: ca.Function
    equations: EquationsOfMotion
    section: Section
    damper: Damper | None
    aerodynamics: bool
    source: str = ""
    modal: Any = None
    """:class:`ersa.models.modal.ModalInfo` of a span model (docs/span.md); None for the
    section."""
    wind_names: tuple[str, ...] = ("u",)
    outputs_open: ca.Function | None = None
    """The wind input's channels: ``("u",)`` (Eq. 21), ``("u", "w")`` for the section with a
    vertical gust, or ``q_<mode>`` modal buffeting forces [N] of a span model fed by
    spanwise turbulence (docs/turbulence.md)."""

    @property
    def n_wind(self) -> int:
        """Number of wind input channels."""
        return len(self.wind_names)

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def units(self) -> dict[str, str]:
        """SI units of the states and outputs by name, where known (for labels)."""
        units = {"h": "m", "alpha": "rad", "power": "W/m", "wind": "m/s"}
        if self.damper is not None:
            units.update(self.damper.units)
        units.update({n: "W/m" for n in self.output_names if n.startswith("power_")})
        if self.modal is not None:  # a span model: powers of the whole deck, modal coordinates
            units.update({n: "W" for n in self.output_names if n.startswith("power")})
            units.update({f"q_{m}": "-" for m in self.modal.modes})
        for c in self.coordinate_names:
            if c in units:
                units.setdefault(f"{c}_dot", f"{units[c]}/s")
                units.setdefault(f"{c}_ddot", f"{units[c]}/s^2")
        units.update({n: "-" for n in self.state_names if n not in units
                      and n.startswith("ae") and n[2:].isdigit()})  # RFA lags, x = (h/b, α)
        return units

    @property
    def actuator(self):
        """The damper's :class:`~ersa.actuator.Actuator`, or None (an ideal actuator)."""
        return None if self.damper is None else getattr(self.damper, "actuator", None)

    @property
    def damper_name(self) -> str:
        return "none" if self.damper is None else self.damper.name

    def index(self, name: str) -> int:
        """Position of state ``name`` in the state vector."""
        try:
            return self.state_names.index(name)
        except ValueError:
            raise KeyError(f"no state {name!r}; states are {', '.join(self.state_names)}") \
                from None

    def initial_state(self, **values: float) -> np.ndarray:
        """A state vector, zero but for the named values, e.g. ``initial_state(alpha=0.01)``."""
        x0 = np.zeros(self.n_states)
        for name, value in values.items():
            if self.modal is not None and name in ("h", "alpha") and name not in \
                    self.state_names:
                # a span model: the first mode of that kind, scaled to the value at the
                # reference station (where the outputs h and alpha are taken)
                index, amplitude = self.modal.alias(name)
                x0[index] = value / amplitude
                continue
            x0[self.index(name)] = value
        return x0


def replace_controller(damper: Damper, controller: Any, source: str = "") -> Damper:
    """A copy of ``damper`` with another controller (``None``: no control).

    Parameters
    ----------
    damper : Damper
    controller : controller description or None
        One of ``damper.accepted_controllers``, or a general state-feedback controller
        that fits the damper (:meth:`Damper.controller_problem`).
    source : str
        File named in the error of a refused controller.
    """
    problem = None if controller is None else damper.controller_problem(controller)
    if problem:
        key, text = problem
        if key == "type":
            text = f"{type(damper).__name__} does not take a {type(controller).__name__} " \
                   f"controller ({text})"
        raise ConfigError(source or damper.name, f"controller.{key}", text)
    return dataclasses.replace(damper, controller=controller)


def _resolve_damper(config: Config, damper: str | Damper | None, controller: Any) -> Damper | None:
    damper = config.resolve_damper(damper)
    if controller is not _KEEP and damper is not None:
        damper = replace_controller(damper, controller, config.source)
    return damper


def build_model(config: Config, damper: str | Damper | None = None, *,
                controller: Any = _KEEP, aerodynamics: bool = True,
                structural_damping: bool = True, turbulence: str | tuple[str, ...] = "u",
                parameters: ca.SX | None = None) -> BridgeModel:
    """Derive the closed-loop equations of motion from the Lagrangian.

    Parameters
    ----------
    config : Config
        The description (section, air, RFA, static coefficients).
    damper : str or Damper or None
        A damper of ``config`` by name, a damper description, or ``None`` / ``"none"``
        for the bare deck.
    controller : optional
        Replaces the damper's controller; ``None`` switches control off.
    aerodynamics : bool
        Include the self-excited and buffeting forces (off for structural checks).
    structural_damping : bool
        Include the section's viscous damping.
    turbulence : str or tuple of str
        The wind input: ``"u"`` (Eq. 21, the default), ``("u", "w")`` adds the vertical
        gust to the section's buffeting; for a span model ``"modal"`` makes the input the
        modal buffeting forces of a spanwise field (docs/turbulence.md), ``"u"`` the
        fully coherent Eq. (21) per station.
    parameters : casadi.SX, optional
        Symbols the controller's gains contain (e.g. a general controller whose gain
        entries are expressions of them). They become constant states ``theta1`` …
        (θ̇ = 0) after the others, so that one compiled model serves a whole search over
        gains, each run setting them in its initial state (docs/design.md, "Nonlinear
        stage"). For simulation only: a linearisation sees them as states.

    Returns
    -------
    BridgeModel
        Built once per description: the same content (section, air, aerodynamics, damper,
        options; :func:`ersa.numerics.content_key`) gives the same model object, and with
        it its compiled steps, while it stays among the last :data:`MODEL_CACHE_SIZE`
        used. A description holding code (``parameters``, a plugin with a function field)
        is derived anew each time.

    Examples
    --------
    >>> import ersa
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()), "era")
    >>> model.state_names[:4]
    ('h', 'alpha', 'gamma1', 'gamma2')
    """
    damper = _resolve_damper(config, damper, controller)
    key = None if parameters is not None else content_key(
        config.section, config.air, config.aero, config.static_coefficients, config.structure,
        config.source, config.placement(damper) if config.structure is not None else None,
        damper, aerodynamics, structural_damping,
        (turbulence,) if isinstance(turbulence, str) else tuple(turbulence))  # "u" = ("u",)
    if key is None:
        return _derive_model(config, damper, aerodynamics, structural_damping, turbulence,
                             parameters)
    with _MODELS_LOCK:
        model = _MODELS.pop(key, None)
        if model is None:
            model = _derive_model(config, damper, aerodynamics, structural_damping, turbulence,
                                  None)
        _MODELS[key] = model  # most recently used last
        while len(_MODELS) > MODEL_CACHE_SIZE:
            del _MODELS[next(iter(_MODELS))]
    return model


MODEL_CACHE_SIZE = 64
"""Models kept in memory by :func:`build_model`, least recently used dropped first: a
Monte Carlo study builds a new model per sample and must not hold all of them."""
_MODELS: dict[str, BridgeModel] = {}
_MODELS_LOCK = threading.RLock()


def clear_model_cache() -> None:
    """Forget the models :func:`build_model` keeps (and with them their compiled steps)."""
    with _MODELS_LOCK:
        _MODELS.clear()


def _derive_model(config: Config, damper: Damper | None, aerodynamics: bool,
                  structural_damping: bool, turbulence: str | tuple[str, ...],
                  parameters: ca.SX | None) -> BridgeModel:
    """The equations of :func:`build_model`, derived afresh."""
    if config.structure is not None:
        from ersa.models.modal import build_modal_model

        actuator = None if damper is None else getattr(damper, "actuator", None)
        if parameters is not None or actuator is not None:
            raise ErsaError(f"{config.source}: structure: span models take neither "
                            "symbolic controller parameters nor actuators yet (docs/span.md)")
        parts = build_modal_model(config, damper, aerodynamics=aerodynamics,
                                  structural_damping=structural_damping,
                                  turbulence=turbulence)
        return assemble_model(ModelSymbols(*parts.pop("symbols")), **parts)
    channels = wind_channels(turbulence, ("u",), ("u", "w"))
    # the structural model (p-k) needs no RFA: a table is then never fitted nor hashed
    section, rfa = config.section, config_rfa(config) if aerodynamics else None
    coordinates = DECK_COORDINATES + (() if damper is None else damper.coordinates)
    q = Coordinates(coordinates)
    n = len(q)
    n_inputs = 0 if damper is None else len(damper.inputs)
    inputs = ca.SX.sym("u", n_inputs)
    lags = ca.SX.sym("ae", rfa.n_lags if aerodynamics else 0)
    wind, wind_rate = ca.SX.sym("w", len(channels)), ca.SX.sym("w_dot", len(channels))
    speed = ca.SX.sym("v")
    external = ca.SX.sym("f", 2)

    kinetic = deck_kinetic_energy(q, section)
    potential = deck_potential_energy(q, section)
    forces = ca.vertcat(external, ca.SX.zeros(n - 2))
    if structural_damping:
        _add(forces, q, deck_damping_forces(q, section))
    if damper is not None:
        kinetic += damper.kinetic_energy(q, section)
        potential += damper.potential_energy(q, inputs, section)
        _add(forces, q, damper.generalized_forces(q, inputs, section))
    equations = euler_lagrange(kinetic, potential, q, inputs)  # Eq. (6)
    actuator = None if damper is None else getattr(damper, "actuator", None)
    if actuator is not None and actuator.max_stroke is not None:  # end stops, docs/actuators.md
        _add(forces, q, end_stop_forces(q, damper.coordinates, actuator.max_stroke,
                                        equations.mass_matrix, section))

    mass = ca.SX(equations.mass_matrix)
    lag_rates = ca.SX.zeros(0)
    if aerodynamics:
        aero = aeroelastic_terms(rfa, config.air.density, section.half_width, q.q[:2],
                                 q.qdot[:2], lags, speed)
        mass[:2, :2] += aero.added_mass  # A2 of Eq. (19) on the left: no algebraic loop
        forces[:2] += aero.forces + buffeting_forces(
            config.static_coefficients, config.air.density, section.half_width,
            q["alpha"], speed, wind[0], wind[1] if len(channels) > 1 else None)
        lag_rates = aero.lag_rates
    accelerations = solve_mass_matrix(mass, forces - equations.coriolis - equations.potential)

    theta = ca.SX.zeros(0) if parameters is None else ca.vec(parameters)
    state = ca.vertcat(q.q, q.qdot, lags, theta)
    state_rates = ca.vertcat(q.qdot, accelerations, lag_rates, ca.SX.zeros(theta.numel()))
    law = ca.SX.zeros(0) if damper is None else damper.control_law(q, section)
    forced = ca.substitute(state_rates, inputs, law)
    state_rates = ca.substitute(state_rates, external, ca.DM.zeros(2))
    closed = ca.substitute(forced, external, ca.DM.zeros(2))

    def d_dt(expression: ca.SX) -> ca.SX:
        return ca.jtimes(expression, state, closed) + ca.jtimes(expression, wind, wind_rate)

    output_names, output_values = list(damper.inputs if damper else ()), [law]
    if damper is not None:
        motion = Motion(q, ca.substitute(accelerations, inputs, law), d_dt)
        names, values = _damper_outputs(damper, q, law, motion, section)
        output_names += names
        output_values += values
    else:
        output_names.append("power")
        output_values.append(ca.SX(0))
    output_names += [f"{name}_ddot" for name in coordinates] + ["wind"]
    output_values += [closed[n:2 * n], wind[0]]
    if len(channels) > 1:
        output_names.append("wind_w")
        output_values.append(wind[1])
    open_outputs = None
    if damper is not None:
        # the same outputs along the open-loop motion with the applied u (docs/actuators.md)
        open_rates = ca.substitute(state_rates, external, ca.DM.zeros(2))

        def d_dt_open(expression: ca.SX) -> ca.SX:
            if ca.depends_on(expression, inputs):
                raise _NeedsInputRate
            return ca.jtimes(expression, state, open_rates) + \
                ca.jtimes(expression, wind, wind_rate)

        try:
            _, values = _damper_outputs(damper, q, inputs, Motion(q, accelerations, d_dt_open),
                                        section)
            open_outputs = ca.vertcat(law, *values, open_rates[n:2 * n],
                                      *output_values[len(output_values) - len(channels):])
        except _NeedsInputRate:
            pass

    energy = ca.substitute(kinetic + potential, inputs, law)
    state_names = (coordinates + tuple(f"{c}_dot" for c in coordinates)
                   + tuple(f"ae{i + 1}" for i in range(lags.numel()))
                   + tuple(f"theta{i + 1}" for i in range(theta.numel())))
    return assemble_model(
        ModelSymbols(state, inputs, wind, wind_rate, speed, external),
        closed=closed, open_loop=state_rates, forced=forced, law=law,
        outputs=ca.vertcat(*output_values), energy=energy, outputs_open=open_outputs,
        state_names=state_names,
        coordinate_names=coordinates,
        input_names=tuple(damper.inputs) if damper else (),
        output_names=tuple(output_names),
        equations=equations,
        section=section,
        damper=damper,
        aerodynamics=aerodynamics,
        source=config.source,
        wind_names=channels,
    )


@dataclass(frozen=True)
class ModelSymbols:
    """The symbols a model's functions take: state x, control inputs u, wind fluctuation w
    and its rate, mean wind speed v and the external generalised forces f."""

    state: ca.SX
    inputs: ca.SX
    wind: ca.SX
    wind_rate: ca.SX
    speed: ca.SX
    external: ca.SX


def assemble_model(symbols: ModelSymbols, *, closed: ca.SX, open_loop: ca.SX, forced: ca.SX,
                   law: ca.SX, outputs: ca.SX, energy: ca.SX, outputs_open: ca.SX | None = None,
                   **fields: Any) -> BridgeModel:
    """The CasADi functions of a :class:`BridgeModel` from its expressions (shared by the
    section and the span models); ``fields`` are the other attributes."""
    x, u, w, v, f = symbols.state, symbols.inputs, symbols.wind, symbols.speed, symbols.external
    if outputs_open is not None:
        fields["outputs_open"] = ca.Function(
            "outputs_open", [x, u, w, symbols.wind_rate, v], [outputs_open],
            ["x", "u", "w", "wdot", "v"], ["y"])
    return BridgeModel(
        rhs=ca.Function("rhs", [x, w, v], [closed], ["x", "w", "v"], ["xdot"]),
        rhs_open=ca.Function("rhs_open", [x, u, w, v], [open_loop], ["x", "u", "w", "v"],
                             ["xdot"]),
        rhs_forced=ca.Function("rhs_forced", [x, f, w, v], [forced], ["x", "f", "w", "v"],
                               ["xdot"]),
        control=ca.Function("control", [x], [law], ["x"], ["u"]),
        outputs=ca.Function("outputs", [x, w, symbols.wind_rate, v], [outputs],
                            ["x", "w", "wdot", "v"], ["y"]),
        energy=ca.Function("energy", [x], [energy], ["x"], ["E"]),
        **fields)


class _NeedsInputRate(Exception):
    """A damper output needs the time derivative of an input, which u alone lacks."""


def _damper_outputs(damper: Damper, q: Coordinates, inputs: ca.SX, motion: Motion,
                    section: Section) -> tuple[list[str], list[ca.SX]]:
    """Names and values of the damper's power terms (Eq. 29) and signals at ``inputs``."""
    names, values = [], []
    terms = damper.power(q, inputs, motion, section)
    if "control" not in terms:
        raise ValueError(f"{type(damper).__name__}.power must return a 'control' term")
    for key, value in terms.items():
        names.append("power" if key == "control" else f"power_{key}")
        values.append(value)
    for key, value in damper.signals(q, inputs, motion, section).items():
        names.append(key)
        values.append(value)
    return names, values


def _add(forces: ca.SX, q: Coordinates, by_name: dict[str, ca.SX]) -> None:
    for name, value in by_name.items():
        forces[q.index(name)] += value
