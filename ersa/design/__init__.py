"""Controller design for any damper: design models, requirements, synthesis, ``ersa design``.

:func:`design_models` linearises the open loop of any damper at its operating points and
design wind speeds; :func:`design_controller` designs (``lmi``: certified multi-model LMIs
of the one engine :mod:`ersa.lmi`; ``tune``: the multi-start tuner of
:mod:`ersa.design.tune`, which needs no start; ``boundary``: the nonlinear stage).
:func:`balancing` is the scaling of states and inputs every SDP and NLP works in;
:class:`SynthesisInfeasible` the one refusal; :mod:`ersa.design.era` ERA's own model and
the checks of its scheduled law (the ERA preset of ``ersa design``). The controller descriptions
are :class:`~ersa.controllers.StateFeedback` and
:class:`~ersa.controllers.ScheduledStateFeedback` (docs/design.md).
"""

from importlib import import_module

# light (the parser's defaults); binding ``requirements`` here also keeps the function, not
# the submodule of the same name, as the package's attribute
from ersa.design.requirements import DesignSettings, Requirements, box_corners, requirements

# Loaded on first use, so that the parser's defaults (ersa.design.requirements) do not pull
# cvxpy, python-control and the verification into every command.
_LAZY = {name: "ersa.controllers" for name in ("ScheduledStateFeedback", "StateFeedback")}
_LAZY.update({name: "ersa.design.api" for name in
              ("DesignResult", "design_controller", "linear_critical_speeds")})
_LAZY.update({name: "ersa.design.lmi" for name in
              ("LMIResult", "check_requirements", "lmi_design", "model_gain")})
_LAZY.update({name: "ersa.design.model" for name in
              ("LinearModel", "default_measurements", "design_models")})
_LAZY.update({name: "ersa.numerics" for name in ("Scaling", "balancing")})
_LAZY.update({name: "ersa.errors" for name in ("LMIInfeasible", "SynthesisInfeasible")})
_LAZY.update({name: "ersa.lmi.model" for name in ("DesignModel", "design_model", "era_damper")})
_LAZY.update({name: "ersa.design.era" for name in
              ("GainVerification", "blended_poles", "certified_range", "verify_gains")})
_LAZY["closed_loop_check"] = "ersa.design.lmi"
_LAZY["NoGainFound"] = "ersa.design.tune"

# light, and imported eagerly: the function `requirements` shares its submodule's name, and
# a lazy lookup would return the submodule once anything imported ersa.design.requirements


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ersa.design' has no attribute {name!r}")


__all__ = ["DesignModel", "DesignResult", "DesignSettings", "GainVerification", "LMIInfeasible",
           "LMIResult", "LinearModel", "NoGainFound", "Requirements", "Scaling",
           "ScheduledStateFeedback",
           "StateFeedback", "SynthesisInfeasible", "balancing", "blended_poles", "box_corners",
           "check_requirements", "closed_loop_check", "default_measurements",
           "design_controller", "design_model", "design_models", "era_damper",
           "certified_range", "linear_critical_speeds", "lmi_design", "model_gain", "requirements",
           "verify_gains"]
