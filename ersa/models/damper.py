"""The interface every damper module implements.

A damper states, in its own generalised coordinates and those of the deck (``h``,
``alpha``):

* its kinetic and potential energy, as CasADi expressions (:meth:`Damper.kinetic_energy`,
  :meth:`Damper.potential_energy`);
* the generalised forces its actuators apply (:meth:`Damper.generalized_forces`);
* its control law (:meth:`Damper.control_law`);
* the instantaneous control power W_c of Eq. (29) (:meth:`Damper.power`).

The equations of motion are then derived by :func:`ersa.models.build_model`; nothing of
them is typed in by hand. Register a new damper with :func:`ersa.register_damper` and
its ``[dampers.NAME]`` table loads like the built-in ones.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import casadi as ca

from ersa.config import Section, set_damper_base
from ersa.controllers import GENERAL_CONTROLLERS, ModelPredictive
from ersa.models.coordinates import Coordinates, Motion
from ersa.models.feedback import general_controller_problem, general_law


class Damper(ABC):
    """Base class of the damper descriptions (frozen dataclasses).

    Class attributes
    ----------------
    coordinates : tuple of str
        Names of the damper's own generalised coordinates (may be empty).
    inputs : tuple of str
        Names of the control inputs, in the order :meth:`control_law` returns them.
    accepted_controllers : tuple of type
        Device-specific controller types this damper turns into a law; every damper with
        inputs also takes the general ``state-feedback`` types (docs/design.md).
    units : dict of str to str
        SI units of the coordinates, inputs and :meth:`signals` by name, e.g.
        ``{"z": "m"}``, for plots and tables; the rates of a coordinate follow
        (``z_dot`` in m/s). Names left out are shown without a unit.
    """

    coordinates: ClassVar[tuple[str, ...]] = ()
    inputs: ClassVar[tuple[str, ...]] = ()
    accepted_controllers: ClassVar[tuple[type, ...]] = ()
    units: ClassVar[dict[str, str]] = {}
    name: str
    controller: Any

    @property
    @abstractmethod
    def total_mass(self) -> float:
        """All moving damper mass per unit length [kg/m], for the mass ratio J2."""

    @abstractmethod
    def kinetic_energy(self, q: Coordinates, section: Section) -> ca.SX:
        """Kinetic energy of the damper's parts [J/m] (the deck's own is added apart)."""

    def potential_energy(self, q: Coordinates, inputs: ca.SX, section: Section) -> ca.SX:
        """Potential energy of the damper's parts [J/m]; zero unless overridden.

        Parameters
        ----------
        q : Coordinates
            The generalised coordinates (the deck's ``h``, ``alpha`` and the damper's own)
            and their rates.
        inputs : casadi.SX
            The control inputs, in the order of :attr:`inputs`.
        section : Section
            The deck.
        """
        return ca.SX(0)

    def generalized_forces(self, q: Coordinates, inputs: ca.SX,
                           section: Section) -> dict[str, ca.SX]:
        """Actuator forces by coordinate name [N/m or N m/m]; none unless overridden.

        Parameters
        ----------
        q : Coordinates
            The generalised coordinates (the deck's ``h``, ``alpha`` and the damper's own)
            and their rates.
        inputs : casadi.SX
            The control inputs, in the order of :attr:`inputs`.
        section : Section
            The deck.
        """
        return {}

    def control_law(self, q: Coordinates, section: Section) -> ca.SX:
        """Control inputs as a function of the state; zero without a controller."""
        if self.controller is None:
            return ca.SX.zeros(len(self.inputs))
        if isinstance(self.controller, ModelPredictive):
            # the model's own law is NMPC's fallback (ersa.sim.nmpc solves the rest)
            return dataclasses.replace(self, controller=self.controller.fallback) \
                .control_law(q, section)
        if isinstance(self.controller, GENERAL_CONTROLLERS):
            return general_law(self.controller, q, self.scheduling(q))
        return self.feedback(q, section)

    @classmethod
    def controller_problem(cls, controller: Any) -> tuple[str, str] | None:
        """(key, problem) when this damper cannot take ``controller``, else None."""
        if isinstance(controller, ModelPredictive):
            if not cls.inputs:
                return "type", f"nmpc needs a damper with inputs; {cls.__name__} has none"
            if controller.max_input is not None and len(controller.max_input) not in (
                    1, len(cls.inputs)):
                return "max_input", (f"give one value or {len(cls.inputs)} (one per input), "
                                     f"got {len(controller.max_input)}")
            if controller.fallback is None:
                return None
            problem = cls.controller_problem(controller.fallback)
            return None if problem is None else (f"fallback.{problem[0]}", problem[1])
        if isinstance(controller, GENERAL_CONTROLLERS):
            return general_controller_problem(controller, cls.coordinates, len(cls.inputs),
                                              cls.schedules())
        if cls.accepted_controllers and not isinstance(controller, cls.accepted_controllers):
            from ersa.config import controller_types

            names = [k for k, v in controller_types().items()
                     if v in cls.accepted_controllers + (GENERAL_CONTROLLERS if cls.inputs
                                                         else ())]
            return "type", (f"a {cls.__name__} damper takes a controller of type "
                            f"{' or '.join(names)}")
        return None

    @classmethod
    def schedules(cls) -> bool:
        """Whether the damper declares a scheduling parameter (overrides :meth:`scheduling`)."""
        return cls.scheduling is not Damper.scheduling

    @property
    def input_units(self) -> tuple[str, ...]:
        """SI unit of each input (from :attr:`units`), for design requirements."""
        return tuple(self.units.get(name, "-") for name in self.inputs)

    def scheduling(self, q: Coordinates) -> ca.SX | None:
        """The scheduling parameter ρ ∈ [−1, 1] of each input, or None (no scheduling)."""
        return None

    def operating_points(self) -> tuple[tuple[float | None, dict[str, float]], ...]:
        """Equilibria to linearise about for design: (ρ, coordinate values) pairs.

        One point at rest (ρ = None) unless the damper schedules: then one per vertex of ρ.
        """
        return ((None, {}),)

    def input_limits(self, section: Section) -> tuple[float | None, ...]:
        """Default bound of |u_i| in :attr:`input_units` (None: no stated limit)."""
        return (None,) * len(self.inputs)

    def feedback(self, q: Coordinates, section: Section) -> ca.SX:
        """The law of :attr:`controller`; dampers with inputs override this."""
        raise NotImplementedError(f"{type(self).__name__} has no control law for "
                                  f"{type(self.controller).__name__}")

    @abstractmethod
    def power(self, q: Coordinates, inputs: ca.SX, motion: Motion,
              section: Section) -> dict[str, ca.SX]:
        """Instantaneous power terms [W/m]. Key ``"control"`` is |W_c| of Eq. (29),
        integrated into E_c; other keys are reported beside it.

        Parameters
        ----------
        q : Coordinates
            The generalised coordinates (the deck's ``h``, ``alpha`` and the damper's own)
            and their rates.
        inputs : casadi.SX
            The control inputs, in the order of :attr:`inputs`.
        motion : Motion
            Accelerations and time derivatives d/dt along the closed-loop motion.
        section : Section
            The deck.
        """

    def signals(self, q: Coordinates, inputs: ca.SX, motion: Motion,
                section: Section) -> dict[str, ca.SX]:
        """Extra named outputs, e.g. actuator torques including compensation (give their
        units in :attr:`units`).

        Parameters
        ----------
        q : Coordinates
            The generalised coordinates (the deck's ``h``, ``alpha`` and the damper's own)
            and their rates.
        inputs : casadi.SX
            The control inputs, in the order of :attr:`inputs`.
        motion : Motion
            Accelerations and time derivatives d/dt along the closed-loop motion.
        section : Section
            The deck.
        """
        return {}

    def peak_criteria(self) -> dict[str, tuple[str, ...]]:
        """Outputs whose peak |value| are J11 (force), J12 (rate) and J13 (displacement)."""
        return {}


set_damper_base(Damper)  # plug-in dampers of a description must derive from it
