"""LMI-based H-infinity synthesis: LTI and polytopic LPV, full-order output feedback.

Public API (imported lazily, so ``import ulmlpv.synthesis`` does not load cvxpy, control
or clarabel):

* :func:`hinfsyn` -- LTI, signature and return shape of ``control.hinfsyn``;
* :func:`hinfsyn_polytopic` -> :class:`PolytopicResult` -- box-polytopic LPV;
* :func:`hinfsyn_grid` -> :class:`GridResult` -- gridded LPV, parameter-dependent Lyapunov
  matrices and bounded rates (Wu et al. 1996);
* :func:`box_vertices`, :func:`multilinear_weights`, :func:`add_input_filter`;
* :func:`hinfnorm` -- independent H-infinity norm (Hamiltonian level sets);
* :class:`PoleRegion`, :class:`SynthesisOptions`, :class:`GammaExcessWarning`,
  :class:`GammaGapWarning`.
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


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return __all__
