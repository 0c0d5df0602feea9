"""Linear flutter analysis: state-space eigenvalues and the p-k method, with labelled
modes, flutter told apart from static divergence."""

from ersa.flutter.calibrate import CALIBRATABLE, calibrate
from ersa.flutter.pk import (
    aero_transfer,
    derivative_check,
    pk_critical_speed,
    structural_matrices,
)
from ersa.flutter.statespace import (
    FlutterResult,
    coupled_states,
    critical_speed,
    linearize,
    operating_point,
    state_matrices,
)
from ersa.flutter.tracking import track_modes

__all__ = ["CALIBRATABLE", "FlutterResult", "aero_transfer", "calibrate",
           "coupled_states", "critical_speed", "derivative_check",
           "linearize", "operating_point", "pk_critical_speed", "state_matrices",
           "structural_matrices", "track_modes"]
