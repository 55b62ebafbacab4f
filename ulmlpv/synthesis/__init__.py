"""LMI-based H-infinity synthesis: LTI, polytopic LPV and gridded LPV, full-order output feedback.

Public API:

* :func:`hinfsyn` -- LTI, signature and return shape of ``control.hinfsyn``;
* :func:`hinfsyn_polytopic` -> :class:`PolytopicResult` -- box-polytopic LPV;
* :func:`hinfsyn_grid` -> :class:`GridResult` -- gridded LPV, parameter-dependent Lyapunov
  matrices and bounded rates (Wu et al. 1996);
* :func:`box_vertices`, :func:`multilinear_weights`, :func:`add_input_filter`,
  :func:`interpolate_plants`;
* :func:`hinfnorm` -- independent H-infinity norm (Hamiltonian level sets);
* :class:`SynthesisSummary` -- the typed figures of every result (``.summary``: gamma, the
  certified lower bound, verified, step, timings);
* :class:`PoleRegion`, :class:`SynthesisOptions`, :class:`GammaExcessWarning`,
  :class:`GammaGapWarning`.

Modules, bottom to top: ``plant`` (the partitioned generalised plant and controller
matrices), ``lmi`` (LMI problems as data) and ``solve`` (Clarabel / cvxpy), ``formulation``
and ``grid_lmi`` (the projected and change-of-variables LMIs), ``scaling``,
``reconstruct`` (controller from the LMI variables), ``result`` (the typed summary),
``norms`` and ``verify`` (checks that do not trust the solver), ``riccati`` (SB10AD
cross-check), ``precheck`` (fixed modes, region placeability), ``chain`` (the stages both
pipelines share), ``core`` (the polytopic pipeline), ``grid`` (the gridded one), ``central``,
``dgkf`` and ``lower_bound`` (the gamma iteration and the certified bounds), ``hinf`` and
``polytope`` (entry points).
"""

from ulmlpv.synthesis.chain import GammaExcessWarning
from ulmlpv.synthesis.core import GammaGapWarning, SynthesisOptions
from ulmlpv.synthesis.formulation import PoleRegion
from ulmlpv.synthesis.grid import GridResult, hinfsyn_grid
from ulmlpv.synthesis.hinf import hinfsyn
from ulmlpv.synthesis.norms import hinfnorm
from ulmlpv.synthesis.polytope import (
    PolytopicResult,
    add_input_filter,
    box_vertices,
    hinfsyn_polytopic,
    interpolate_plants,
    multilinear_weights,
)
from ulmlpv.synthesis.result import SynthesisSummary

__all__ = ["GammaExcessWarning", "GammaGapWarning", "GridResult", "PolytopicResult", "PoleRegion", "SynthesisOptions",
           "SynthesisSummary",
           "add_input_filter", "box_vertices", "hinfnorm", "hinfsyn", "hinfsyn_grid", "hinfsyn_polytopic",
           "interpolate_plants", "multilinear_weights"]
