"""LTI H-infinity synthesis by LMIs, with the signature of ``control.hinfsyn``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ulmlpv.synthesis.core import SynthesisOptions, synthesise
from ulmlpv.synthesis.plant import partition
from ulmlpv.synthesis.verify import closed_loop_matrices

if TYPE_CHECKING:
    import control

__all__ = ["hinfsyn", "HinfInfo"]


class HinfInfo(dict):
    """The ``info`` dict, which also reads as python-control's ``rcond`` 4-vector.

    ``control.hinfsyn`` returns ``rcond``: reciprocal condition estimates of the control
    and measurement transformations and of the X and Y Riccati solutions. The LMI route
    has no Riccati equations; its analogues are the reciprocal condition numbers of the
    factors M, N of ``I - X Y`` (the controller's state transformation) and of the
    Lyapunov pair X, Y (on the full-information route: 1, 1 and twice the reciprocal
    condition number of its one Lyapunov matrix). ``np.asarray(info)`` (and so ``np.testing.assert_allclose``, or
    ``mixsyn``'s ``info[1]``) gives ``info["rcond"]``; everything else is the dict.
    """

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        """``info["rcond"]`` as an array (``copy`` is accepted for numpy 2 and ignored)."""
        return np.asarray(self["rcond"], dtype=dtype)


def hinfsyn(P: control.StateSpace, nmeas: int, ncon: int, **options: Any
            ) -> tuple[control.StateSpace, control.StateSpace, float, HinfInfo]:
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
        ``alpha_min``, ``r_max``, ``zeta_min``, ``lyap_bound``, ``tolerances``, ...);
        ``full_information`` defaults to True here (a plant whose measurement recovers
        the disturbance is solved by :mod:`ulmlpv.synthesis.full_information` first) and
        ``frequency_scaling`` to ``"auto"`` (:mod:`ulmlpv.synthesis.frequency`).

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
    info : HinfInfo (a dict)
        ``gamma_opt``, ``step`` (which step of the fallback chain won), ``verified``,
        ``verification`` (LMI margins, closed-loop poles and norm, conditioning),
        ``solves`` (status and iterations of each solver call), ``timings`` (s),
        ``attempts``, ``closed_loop_norm`` (the achieved norm, beside the certified
        ``gamma``), ``gamma_lower_bound`` (SB10AD's optimum, when slycot is installed),
        ``rcond`` (see :class:`HinfInfo`: as an array, ``info`` is this 4-vector, the one
        place where python-control returns something else).

    Raises
    ------
    InfeasibleError
        The LMIs have no solution.
    VerificationError
        No controller of the fallback chain passed the a-posteriori checks.
    """
    opts = SynthesisOptions.from_kwargs({"full_information": True,
                                         "frequency_scaling": "auto", **options})
    plant = partition(P, nmeas, ncon)
    res = synthesise([plant], opts)
    K = res["controllers"][0]
    A, B, C, D = closed_loop_matrices(plant, K)
    import control  # heavy (1.1 s: matplotlib, scipy.signal), needed only here
    CL = control.ss(A, B, C, D)
    info = HinfInfo(res["info"])
    info["closed_loop_norm"] = info["verification"]["vertices"][0].get("norm", np.inf)
    c = info["verification"].get("conditioning", {})
    # M and N come from the balanced split of I - X Y: cond(N) = cond(M)
    # the full-information route has one Lyapunov matrix and no I - X Y to factor (its
    # controller state is the plant-state estimate: cond_M is 1)
    keys = ("cond_M", "cond_M", "cond_X", "cond_Y" if "cond_Y" in c else "cond_X")
    info["rcond"] = np.array([1.0 / c.get(k, np.inf) for k in keys])
    return K.to_statespace(), CL, float(res["gamma"]), info
