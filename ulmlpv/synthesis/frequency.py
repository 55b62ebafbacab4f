"""Frequency scaling ``s -> w0 s`` of the generalised plant, undone exactly on the controller.

``P_s(s) = P(w0 s)`` has the realisation ``(A / w0, B / w0, C, D)`` and the same H-inf norm
problem: a controller ``K_s`` for ``P_s`` gives ``K(s) = K_s(s / w0)``, realised as
``(w0 Ak, w0 Bk, Ck, Dk)``, with the same closed-loop norm. With ``w0`` a power of two both
maps are exact in floating point.

It matters when the plant's poles sit far from 1 rad/s: the LMIs have an absolute
strictness margin and the solver absolute tolerances, and a diagonal state scaling cannot
move eigenvalues. The LPVTools spinning disk (poles up to 4e4 rad/s) stopped with
NumericalError at the first iteration in its own time unit.

``w0`` (:func:`auto_frequency`) is the power of two nearest ``max |pole| /
TARGET_POLE``, applied when it is at least ``2**MIN_LOG2_SHIFT``: only plants with poles
beyond ~8e3 rad/s are touched (the fastest pole of the LTI benchmarks is 150 rad/s). On the
spinning disk (vertices' poles 0.04-4e4 rad/s; polytopic, 4 vertices) the chain failed
in the given time unit and with w0 = 32 (the geometric centre of the pole spread) and
4096, and verified at w0 = 256 (gamma 1.166, ``larger_backoff``) and 1024 (1.173,
``bounded_lyapunov``); auto gives 256.
"""

from __future__ import annotations

import numpy as np

from ulmlpv.synthesis.plant import ControllerMatrices, Plant

__all__ = ["auto_frequency", "time_scale", "unscale_controller", "MIN_LOG2_SHIFT",
           "TARGET_POLE"]

#: :func:`auto_frequency` scales only by ``w0 >= 2**MIN_LOG2_SHIFT`` (64).
MIN_LOG2_SHIFT = 6
#: :func:`auto_frequency` moves the fastest pole to about this modulus, rad/s.
TARGET_POLE = 128.0


def auto_frequency(plants: list[Plant]) -> float:
    """The scaling frequency ``w0`` (rad/s, a power of two; 1.0 when none is needed).

    Parameters
    ----------
    plants : list of Plant
        One plant or the vertices (their poles are pooled).
    """
    mods = [float(np.max(np.abs(np.linalg.eigvals(p.A)))) for p in plants if p.A.size]
    if not mods or not max(mods) > 0:
        return 1.0
    k = int(np.round(np.log2(max(mods) / TARGET_POLE)))
    return float(2.0 ** k) if k >= MIN_LOG2_SHIFT else 1.0


def time_scale(P: Plant, w0: float) -> Plant:
    """``P(w0 s)``: A and the input matrices divided by ``w0``.

    Parameters
    ----------
    P : Plant
        The plant.
    w0 : float
        Scaling frequency, rad/s.
    """
    return P.replace(A=P.A / w0, B1=P.B1 / w0, B2=P.B2 / w0)


def unscale_controller(K: ControllerMatrices, w0: float) -> ControllerMatrices:
    """``K(s) = K_s(s / w0)`` for the original plant from ``K_s`` designed for ``P(w0 s)``.

    Parameters
    ----------
    K : ControllerMatrices
        Controller of the time-scaled plant.
    w0 : float
        The scaling frequency used, rad/s.
    """
    return ControllerMatrices(K.A * w0, K.B * w0, K.C, K.D)
