"""ersa: bridge-deck flutter analysis and active flutter control with mass dampers.

The public API is flat, in the manner of python-control: descriptions, models and the
analyses are functions of ``ersa``.

>>> import ersa
>>> config = ersa.load_config(ersa.example_path())
>>> model = ersa.build_model(config, "era")
>>> result = ersa.simulate(model, wind_speed=35.0, duration=10.0, x0={"alpha": 0.01})
>>> result.diverged
False
>>> round(ersa.critical_speed(ersa.build_model(config, None)).v_crit, 1)
39.1

The analyses that need scipy.optimize, cvxpy, python-control or matplotlib are loaded on
first use, so that ``import ersa`` stays quick.
"""

from __future__ import annotations

from importlib import import_module, resources
from pathlib import Path

from ersa import controllers as _controllers  # noqa: F401  (registers controller types)
from ersa.config import (
    GRAVITY,
    Air,
    Config,
    Section,
    StaticCoefficients,
    controller_types,
    damper_types,
    load_config,
    load_controller,
    param,
    parse_config,
    register_controller,
    register_damper,
)
from ersa.controllers import (
    GainScheduled,
    ProportionalDerivative,
    RateFeedback,
    ScheduledStateFeedback,
    StateFeedback,
)
from ersa.dampers import ERA, MEMD, RMD, Damper
from ersa.errors import (
    ConfigError,
    ErsaError,
    InputError,
    LMIInfeasible,
    SimulationError,
    SolverError,
    SynthesisInfeasible,
)
from ersa.models import BridgeModel, Coordinates, euler_lagrange
from ersa.paper import PAPER_GAINS
from ersa.rfa.approximation import RationalFunctionApproximation

__version__ = "0.1.0"


def example_path(name: str = "great_belt_erection.toml") -> Path:
    """Path of a description shipped with ersa (the paper's example by default)."""
    return Path(str(resources.files("ersa") / "data" / name))


# Loaded on first use (module-level __getattr__, PEP 562): name -> module.
_LAZY = {
    **dict.fromkeys(("critical_speed", "pk_critical_speed", "calibrate"), "ersa.flutter"),
    **dict.fromkeys(("fit_rfa", "flat_plate_derivatives", "read_derivatives"), "ersa.rfa"),
    **dict.fromkeys(("generate_wind", "WindRecord"), "ersa.wind"),
    **dict.fromkeys(("SimulationResult", "SimulationSettings", "simulate", "simulate_batch"),
                   "ersa.sim"),
    **dict.fromkeys(("run_scenario", "run_scenarios", "compare_dampers", "Scenario"),
                   "ersa.scenarios"),
    **dict.fromkeys(("flutter_boundary", "BoundarySettings"), "ersa.boundary"),
    **dict.fromkeys(("robustness", "RobustnessSettings"), "ersa.robustness"),
    **dict.fromkeys(("design_gains", "LMISettings", "design_model"), "ersa.lmi"),
    **dict.fromkeys(("verify_gains", "design_models", "LinearModel"), "ersa.design"),
    "tune_gains": "ersa.design.nonlinear",
    "design_controller": "ersa.design",
    "design_and_verify": "ersa.workflows",
    "verify_design": "ersa.verification",
    "preliminary_design": "ersa.device",
    "placement_study": "ersa.placement",
    "classify_response": "ersa.analysis",
    **dict.fromkeys(("compute_margins", "MarginSettings"), "ersa.margins"),
    "Actuator": "ersa.actuator",
    # the checked aerodynamics of a description, and the model built on them
    **dict.fromkeys(("aero_model", "build_model"), "ersa.flutter.aeromodel"),
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module 'ersa' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "GRAVITY", "Air", "BridgeModel", "Config", "ConfigError", "Coordinates", "Damper", "ERA",
    "ErsaError", "GainScheduled", "InputError", "LMIInfeasible", "MEMD", "PAPER_GAINS",
    "ProportionalDerivative",
    "RMD", "RateFeedback", "RationalFunctionApproximation", "ScheduledStateFeedback", "Section",
    "SimulationError", "SolverError", "StateFeedback", "SynthesisInfeasible",
    "SimulationResult", "SimulationSettings", "StaticCoefficients", "aero_model", "build_model",
    "controller_types", "damper_types", "euler_lagrange", "example_path", "load_config",
    "load_controller", "param", "parse_config", "register_controller", "register_damper",
    "simulate", "simulate_batch", *_LAZY,
]
