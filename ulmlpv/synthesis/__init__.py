"""LMI-based H-infinity synthesis: LTI, polytopic LPV and gridded LPV, full-order output feedback.

Public API (imported lazily, so ``import ulmlpv.synthesis`` does not load cvxpy, control
or clarabel):

* :func:`hinfsyn` -- LTI, signature and return shape of ``control.hinfsyn``;
* :func:`hinfsyn_polytopic` -> :class:`PolytopicResult` -- box-polytopic LPV;
* :func:`hinfsyn_grid` -> :class:`GridResult` -- gridded LPV, parameter-dependent Lyapunov
  matrices and bounded rates (Wu et al. 1996);
* :func:`box_vertices`, :func:`multilinear_weights`, :func:`add_input_filter`,
  :func:`interpolate_plants`;
* :func:`hinfnorm` -- independent H-infinity norm (Hamiltonian level sets);
* :class:`PoleRegion`, :class:`SynthesisOptions`, :class:`GammaExcessWarning`,
  :class:`GammaGapWarning`.

Modules, bottom to top: ``plant`` (the partitioned generalised plant and controller
matrices), ``lmi`` (LMI problems as data) and ``solve`` (Clarabel / cvxpy), ``formulation``
and ``grid_lmi`` (the projected and change-of-variables LMIs), ``scaling``,
``reconstruct`` (controller from the LMI variables), ``norms`` and ``verify`` (checks that
do not trust the solver), ``riccati`` (SB10AD cross-check), ``precheck`` (fixed modes,
region placeability), ``chain`` (the stages both pipelines share), ``core`` (the
polytopic pipeline), ``grid`` (the gridded one), ``hinf`` and ``polytope`` (entry points).
"""

from importlib import import_module

_EXPORTS = {
    "hinfsyn": "ulmlpv.synthesis.hinf",
    "hinfsyn_polytopic": "ulmlpv.synthesis.polytope",
    "PolytopicResult": "ulmlpv.synthesis.polytope",
    "hinfsyn_grid": "ulmlpv.synthesis.grid",
    "GridResult": "ulmlpv.synthesis.grid",
    "box_vertices": "ulmlpv.synthesis.polytope",
    "multilinear_weights": "ulmlpv.synthesis.polytope",
    "add_input_filter": "ulmlpv.synthesis.polytope",
    "interpolate_plants": "ulmlpv.synthesis.polytope",
    "hinfnorm": "ulmlpv.synthesis.norms",
    "PoleRegion": "ulmlpv.synthesis.formulation",
    "SynthesisOptions": "ulmlpv.synthesis.core",
    "GammaExcessWarning": "ulmlpv.synthesis.chain",
    "GammaGapWarning": "ulmlpv.synthesis.core",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> object:
    """Import the public name from its module on first use (see the module doc)."""
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public names, for ``dir()`` and completion."""
    return __all__
