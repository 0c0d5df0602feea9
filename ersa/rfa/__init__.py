"""Flutter derivatives and their rational function approximation (Eqs. 14–20).

>>> from ersa.rfa import flat_plate_derivatives, fit_rfa
>>> fit = fit_rfa(flat_plate_derivatives(), lags=2)
>>> fit.max_rel_error < 0.03
True
"""

from importlib import import_module

from ersa.rfa.approximation import RationalFunctionApproximation
from ersa.rfa.constraints import FitConstraints
from ersa.rfa.derivatives import FlutterDerivatives, check_convention, read_derivatives

# Loaded on first use: Theodorsen's plate (scipy.special, slow to import) and the fitting
# (cvxpy). Turning an ``[aero]`` description into an RFA is ersa.models.aerodata's job.
_LAZY = {name: "ersa.rfa.fitting" for name in
         ("PointwiseError", "RFAFit", "fit_error_at", "fit_errors", "fit_minimum_state",
          "fit_rfa", "fit_roger", "pointwise_errors")}
_LAZY.update({name: "ersa.rfa.theodorsen" for name in
              ("flat_plate_derivatives", "flat_plate_transfer", "theodorsen_function")})


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ersa.rfa' has no attribute {name!r}")


__all__ = ["FitConstraints", "FlutterDerivatives", "RationalFunctionApproximation",
           "check_convention", "read_derivatives", *_LAZY]
