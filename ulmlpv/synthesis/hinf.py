"""LTI H-infinity synthesis by LMIs, with the signature of ``control.hinfsyn``."""

from __future__ import annotations

import numpy as np

from .core import SynthesisOptions, synthesise
from .plant import partition
from .verify import closed_loop

__all__ = ["hinfsyn"]


def hinfsyn(P, nmeas: int, ncon: int, **options):
    """Full-order H-infinity output-feedback controller by LMIs.

    Parameters
    ----------
    P : control.StateSpace
        Continuous-time generalised plant, inputs ``[w; u]``, outputs ``[z; y]``.
    nmeas : int
        Number of measurements (last outputs of P).
    ncon : int
        Number of control inputs (last inputs of P).
    **options
        See :class:`ulmlpv.synthesis.core.SynthesisOptions` (``gamma_backoff``,
        ``alpha_min``, ``r_max``, ``zeta_min``, ``lyap_bound``, ``tolerances``, ...).

    Returns
    -------
    K : control.StateSpace
        Controller, positive feedback ``u = K y`` (python-control's convention).
    CL : control.StateSpace
        Closed loop from w to z.
    gamma : float
        The certified level: ``||CL||_inf <= gamma`` by the LMIs, and checked
        independently (``info["verification"]``). It is ``gamma_backoff`` times the LMI
        optimum ``info["gamma_opt"]`` when the first step of the chain wins.
    info : dict
        ``gamma_opt``, ``step`` (which step of the fallback chain won), ``verified``,
        ``verification`` (LMI margins, closed-loop poles and norm, conditioning),
        ``solves`` (status and iterations of each solver call), ``timings`` (s),
        ``attempts``.

    Raises
    ------
    InfeasibleError
        The LMIs have no solution.
    VerificationError
        No controller of the fallback chain passed the a-posteriori checks.
    """
    import control

    opts = SynthesisOptions.from_kwargs(options)
    plant = partition(P, nmeas, ncon)
    res = synthesise([plant], opts)
    K = res["controllers"][0]
    A, B, C, D = closed_loop(plant, K)
    CL = control.ss(A, B, C, D)
    info = res["info"]
    info["closed_loop_norm"] = info["verification"]["vertices"][0].get("norm", np.inf)
    return K.to_statespace(), CL, float(res["gamma"]), info
