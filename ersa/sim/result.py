"""The result of a time-domain simulation: time, named states and outputs."""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ersa.io import atomic_write_text


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of one simulation.

    Index it by name: ``result["alpha"]`` gives α(t) [rad], ``result["power"]`` the
    control power |W_c| [W/m]. States come first, then the model's outputs (control
    inputs, power terms, damper signals, accelerations, ``wind``).

    Attributes
    ----------
    time : numpy.ndarray
        Sample times [s], shape (n,).
    states, outputs : numpy.ndarray
        Shape (n, n_states) and (n, n_outputs).
    diverged : bool
        True when the run left the divergence bounds (or became non-finite); it then
        ends at ``t_diverged``, its first sample outside them (the last finite one).
    """

    time: np.ndarray
    states: np.ndarray
    state_names: tuple[str, ...]
    outputs: np.ndarray
    output_names: tuple[str, ...]
    wind_speed: float
    diverged: bool = False
    t_diverged: float | None = None
    integrator: str = "rk4"
    damper: str = "none"
    units: Mapping[str, str] = field(default_factory=dict)
    """SI units by signal name, where the model knows them (for labels)."""
    actuator: Mapping | None = None
    """The actuator's figures (saturated fraction, peak rate, end-stop hits) of a damper
    with an actuator (:func:`ersa.sim.actuated.actuator_figures`), else None."""
    controller: Mapping | None = None
    """The figures of a controller that runs as a loop (NMPC, :mod:`ersa.sim.nmpc`: samples,
    fallbacks, solve times against the sample time, hardware), else None."""

    @property
    def names(self) -> tuple[str, ...]:
        return self.state_names + self.output_names

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.state_names:
            return self.states[:, self.state_names.index(name)]
        if name in self.output_names:
            return self.outputs[:, self.output_names.index(name)]
        raise KeyError(f"no signal {name!r}; available: {', '.join(self.names)}")

    @property
    def t_final(self) -> float:
        return float(self.time[-1])

    def to_numpy(self) -> np.ndarray:
        """All signals as one array (n, 1 + n_states + n_outputs), time first."""
        return np.column_stack([self.time, self.states, self.outputs])

    def to_dict(self) -> dict[str, np.ndarray]:
        """Signals by name, ``t`` included."""
        return {"t": self.time, **{name: self[name] for name in self.names}}

    def to_csv(self, path: str | Path | None = None) -> str:
        """CSV with a header ``t,<names>``; written atomically when ``path`` is given."""
        buffer = io.StringIO()
        np.savetxt(buffer, self.to_numpy(), delimiter=",", fmt="%.9g",
                   header=",".join(("t",) + self.names), comments="")
        text = buffer.getvalue()
        if path is not None:
            atomic_write_text(path, text)
        return text

    def energy(self, term: str = "power") -> float:
        """∫ |W| dt [J/m] of a power output; E_c of Eq. (29) by default."""
        if len(self.time) < 2:
            return 0.0
        return float(np.trapezoid(np.abs(self[term]), self.time))

    def peak(self, name: str) -> float:
        """max |signal| over the run."""
        return float(np.max(np.abs(self[name])))

    def max_abs(self, last_fraction: float | None = None) -> dict[str, float]:
        """Peak |value| of every state, over the run or its last fraction."""
        start = 0
        if last_fraction is not None:
            start = int(np.searchsorted(self.time,
                                        self.time[-1] - last_fraction * (self.time[-1]
                                                                         - self.time[0])))
        window = np.abs(self.states[start:])
        return {name: float(window[:, i].max()) for i, name in enumerate(self.state_names)}

    def summary(self) -> dict:
        """The figures ``ersa simulate --json`` prints."""
        return {
            "damper": self.damper,
            "wind_speed": self.wind_speed,
            "integrator": self.integrator,
            "diverged": self.diverged,
            "t_diverged": self.t_diverged,
            "t_final": self.t_final,
            "max_abs": self.max_abs(),
            "max_abs_last_tenth": self.max_abs(0.1),
            "energy": self.energy(),
            "peak_power": self.peak("power"),
            **({} if self.actuator is None else {"actuator": dict(self.actuator)}),
            **({} if self.controller is None else {"controller": dict(self.controller)}),
        }
