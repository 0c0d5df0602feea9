"""The LMI engine of ersa's design (cvxpy + Clarabel), and nothing else.

* :func:`synthesize_multimodel`: multi-model state feedback on any damper's design models
  (pole region, input bound on a box of initial states, H2), in balanced units
  (:func:`ersa.design.balancing`): the ``lmi`` method of ``ersa design``;
* the ERA preset: :func:`design_gains` solves the vertex LMIs of K1, K2 on ERA's
  normalised model (:mod:`ersa.lmi.model`), :func:`common_lyapunov` proves a common
  quadratic Lyapunov function; ``PRESETS["paper"]`` holds the paper's K1, K2 (Eq. 26);
* :func:`solve_sdp`: the one feasibility rule, only ``"optimal"`` is a solution.

The design models of any damper, the requirements and the independent checks of a design
live in :mod:`ersa.design` (ERA's scheduled law: :mod:`ersa.design.era`), the exception in
:mod:`ersa.errors`; nothing here imports :mod:`ersa.design`.
"""

from ersa.errors import LMIInfeasible, SynthesisInfeasible
from ersa.lmi.model import DesignModel, design_model, era_damper
from ersa.lmi.multimodel import (
    FEASIBLE,
    MultiModelResult,
    solve_sdp,
    synthesize_multimodel,
)
from ersa.lmi.synthesis import (
    LMIDesign,
    LMISettings,
    VertexCertificate,
    common_lyapunov,
    design_gains,
    synthesize_vertex,
)
from ersa.paper import PAPER_GAINS

PRESETS = {"paper": PAPER_GAINS}
"""Named gain sets: ``"paper"`` is Eq. (26)."""


__all__ = ["DesignModel", "FEASIBLE", "LMIDesign", "LMIInfeasible", "LMISettings",
           "MultiModelResult", "PRESETS", "SynthesisInfeasible", "VertexCertificate",
           "common_lyapunov", "design_gains", "design_model", "era_damper", "solve_sdp",
           "synthesize_multimodel", "synthesize_vertex"]
