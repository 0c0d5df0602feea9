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
        per_model[kind] = _forward_jacobians(function, inputs, by, f"{name}_jacobians")
    return per_model[kind]


def _forward_jacobians(function: ca.Function, inputs: tuple[str, ...], by: tuple[str, ...],
                       name: str) -> ca.Function:
    """The Jacobians of ``function``'s (first) output by the inputs ``by``, then its value:
    forward AD mapped over one unit direction per differentiated input component, one
    evaluation. A symbolic ``ca.jacobian`` of the expanded expression cost 1.2-3.5 s to
    build for a 48-mode span (146 states); this about 0.05 s, the same values."""
    sizes = [function.size1_in(i) for i in range(len(inputs))]
    symbols = [ca.MX.sym(n, size) for n, size in zip(inputs, sizes, strict=True)]
    value = function(*symbols)
    value = value[0] if isinstance(value, (list, tuple)) else value
    out = function.name_out(0)
    columns = sum(sizes[inputs.index(n)] for n in by)
    n_out = function.n_out()
    if columns == 0:
        blocks = [ca.MX(function.size1_out(0), 0) for _ in by]
    else:
        seeds, offset = [], 0
        for n, size in zip(inputs, sizes, strict=True):
            seed = np.zeros((size, columns))
            if n in by:
                seed[:, offset:offset + size] = np.eye(size)
                offset += size
            seeds.append(ca.DM(seed))
        nominal = [ca.MX(function.sparsity_out(i)) for i in range(n_out)]
        forward = function.forward(1).map(columns)
        result = forward(*[ca.repmat(s_, 1, columns) for s_ in symbols],
                         *[ca.repmat(v, 1, columns) for v in nominal], *seeds)
        derivative = result[0] if isinstance(result, (list, tuple)) else result
        blocks, offset = [], 0
        for n in by:
            size = sizes[inputs.index(n)]
            blocks.append(derivative[:, offset:offset + size])
            offset += size
    return ca.Function(name, symbols, blocks + [value], list(inputs),
                       [f"d{out}_d{n}" for n in by] + [out])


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
