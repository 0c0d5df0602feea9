"""The one linearisation of a model: the Jacobians of its CasADi functions.

Every analysis that linearises a :class:`~ersa.models.system.BridgeModel` (the flutter
eigenvalues, p-k's structural matrices, the design models, H2, margins, robustness, RK4's
step check) takes its matrices from here, so that they are derived once per model, the
same way, and cached as CasADi Functions:

=========== ==================================== ======================================
kind        function of the model                outputs
=========== ==================================== ======================================
``closed``  ``rhs(x, w, v)``                     A = ∂ẋ/∂x, B_w = ∂ẋ/∂w, ẋ
``open``    ``rhs_open(x, u, w, v)``             A = ∂ẋ/∂x, B_u = ∂ẋ/∂u, B_w = ∂ẋ/∂w, ẋ
``forced``  ``rhs_forced(x, f, w, v)``           A = ∂ẋ/∂x, B_f = ∂ẋ/∂f, ẋ
``control`` ``control(x)``                       K = ∂u/∂x, u
``outputs`` ``outputs(x, w, wdot, v)``           C = ∂y/∂x, D_w = ∂y/∂w, y
=========== ==================================== ======================================

Units are the model's: x in SI per state (``model.units``), u in the inputs' SI units,
w the wind fluctuation [m/s] (or a span model's modal buffeting forces [N]), f the
generalised forces on the deck [N/m, N m/m] (modal [N] on a span), v the mean wind speed
[m/s], time in s. The equations themselves are derived from the energies in
:mod:`ersa.models.lagrange` and :mod:`ersa.models.aero`; this module only differentiates
what they built.
"""

from __future__ import annotations

import weakref

import casadi as ca
import numpy as np

from ersa.models.system import BridgeModel

KINDS: dict[str, tuple[str, tuple[str, ...], tuple[str, ...]]] = {
    # kind: (the model's function, its inputs, the inputs differentiated by)
    "closed": ("rhs", ("x", "w", "v"), ("x", "w")),
    "open": ("rhs_open", ("x", "u", "w", "v"), ("x", "u", "w")),
    "forced": ("rhs_forced", ("x", "f", "w", "v"), ("x", "f")),
    "control": ("control", ("x",), ("x",)),
    "outputs": ("outputs", ("x", "w", "wdot", "v"), ("x", "w")),
}
"""What each kind of linearisation differentiates."""

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def jacobians(model: BridgeModel, kind: str) -> ca.Function:
    """The Jacobians of one of the model's functions, built once per model.

    Parameters
    ----------
    model : BridgeModel
    kind : str
        One of :data:`KINDS`: ``"closed"``, ``"open"``, ``"forced"``, ``"control"`` or
        ``"outputs"``.

    Returns
    -------
    casadi.Function
        Takes the inputs of the model's function (e.g. ``(x, u, w, v)`` for ``"open"``)
        and returns the Jacobian by each differentiated input, in :data:`KINDS`' order,
        then the function's value.

    Examples
    --------
    >>> import ersa
    >>> from ersa.models.linear import jacobians
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()), "era")
    >>> jacobians(model, "open").name_out()
    ['dxdot_dx', 'dxdot_du', 'dxdot_dw', 'xdot']
    """
    if kind not in KINDS:
        raise ValueError(f"no linearisation {kind!r}; kinds are {', '.join(KINDS)}")
    per_model = _CACHE.setdefault(model, {})
    if kind not in per_model:
        name, inputs, by = KINDS[kind]
        function: ca.Function = getattr(model, name)
        symbols = {n: ca.SX.sym(n, function.size1_in(i)) for i, n in enumerate(inputs)}
        value = function(*symbols.values())
        out = function.name_out(0)
        per_model[kind] = ca.Function(
            f"{name}_jacobians", list(symbols.values()),
            [ca.jacobian(value, symbols[n]) for n in by] + [value], list(inputs),
            [f"d{out}_d{n}" for n in by] + [out])
    return per_model[kind]


def _state(model: BridgeModel, state: np.ndarray | None) -> np.ndarray:
    return model.initial_state() if state is None else np.asarray(state, dtype=float)


def _arrays(values) -> tuple[np.ndarray, ...]:
    return tuple(np.array(m, dtype=float) for m in values)


def closed_loop(model: BridgeModel, wind_speed: float, state: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A = ∂f/∂x, B_w = ∂f/∂w (n × n_wind) and the residual f of the closed loop at the
    state (at rest by default), no wind fluctuation, mean wind speed ``wind_speed`` [m/s]."""
    A, B_w, f = _arrays(jacobians(model, "closed")(_state(model, state),
                                                   np.zeros(model.n_wind), wind_speed))
    return A, B_w, f.ravel()


def open_loop(model: BridgeModel, wind_speed: float, state: np.ndarray | None = None,
              inputs: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A = ∂f/∂x, B_u = ∂f/∂u, B_w = ∂f/∂w and the residual f of the open loop at the
    state, the control inputs (zero by default, in their SI units) and no wind
    fluctuation, at mean wind speed ``wind_speed`` [m/s]."""
    u = np.zeros(len(model.input_names)) if inputs is None else inputs
    A, B_u, B_w, f = _arrays(jacobians(model, "open")(_state(model, state), u,
                                                      np.zeros(model.n_wind), wind_speed))
    return A, B_u, B_w, f.ravel()


def forced(model: BridgeModel, wind_speed: float, state: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A = ∂f/∂x, B_f = ∂f/∂F by the generalised forces F on the deck (h, α; a span
    model's modal forces) and the residual, at F = 0 and no wind fluctuation."""
    n_f = model.rhs_forced.size1_in(1)
    A, B_f, f = _arrays(jacobians(model, "forced")(_state(model, state), np.zeros(n_f),
                                                   np.zeros(model.n_wind), wind_speed))
    return A, B_f, f.ravel()


def control_gain(model: BridgeModel, state: np.ndarray | None = None) -> np.ndarray:
    """K = ∂u/∂x of the control law at the state (inputs in their SI units)."""
    return _arrays(jacobians(model, "control")(_state(model, state)))[0]
