"""The extended plant (paper §3, eq. 20), derived from the interconnection the simulator runs.

Eq. 20 as printed has inconsistent block sizes; it is not transcribed here.
Instead the ULM law is written once as ``u = G_x X + G_w w + u_LPV``
(:func:`ulmlpv.ulm.law.ulm_law_matrices`) and substituted into

* the design model (DESIGN §2.3) at frozen scheduling values (b, P_d)::

      v' = (F - k_d P_d v) / m + d          a_m = v'  (d: acceleration disturbance)
      F' = (b u - F) / T                    b: pedal-to-force gain, N per % pedal

* the G_u filter states g_u (of the applied pedal) and g_nom (of u_nomref).

Two realisations share that one substitution:

:func:`extended_discrete`   what the run-time code does at sample time h: the
                            design model discretised by ZOH, G_u exact;
:func:`extended_continuous` the synthesis model: G_u as a continuous lag with the
                            equivalent time constant of :func:`ulmlpv.ulm.filters.equivalent_tau`.

State X = [v, F, g_u, g_nom]; exogenous inputs w = [a_ref, u_nomref, d];
control input u_LPV (% pedal); outputs [v, u, a_m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ulmlpv.ulm.filters import equivalent_tau, lag_pole
from ulmlpv.ulm.law import ulm_law_matrices


@dataclass(frozen=True)
class DesignModel:
    """Nominal longitudinal model reduced to what synthesis needs.

    Parameters
    ----------
    mass : float
        kg.
    k_drag : float
        0.5 rho_air c_d A, N/(m/s)^2.
    T : float
        Actuator time constant, s.
    """

    mass: float
    k_drag: float
    T: float

    def matrices(self, b: float, P_d: float):
        """(A_p, B_u, B_d, C_a, D_a) at frozen gain b (N/%) and P_d (m/s)."""
        m, k, T = self.mass, self.k_drag, self.T
        A = np.array([[-k * P_d / m, 1.0 / m], [0.0, -1.0 / T]])
        Bu = np.array([[0.0], [b / T]])
        Bd = np.array([[1.0], [0.0]])
        Ca = np.array([[-k * P_d / m, 1.0 / m]])
        Da = np.array([[1.0]])
        return A, Bu, Bd, Ca, Da


@dataclass(frozen=True)
class LinearModel:
    """x' = A x + B w + B_u u (continuous) or x[k+1] = ... (discrete, ``dt`` set); y = C x + D w + D_u u."""

    A: np.ndarray
    B: np.ndarray
    Bu: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Du: np.ndarray
    dt: float | None = None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of x' = A x + B u over h seconds."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def _law(model: DesignModel, b: float, P_d: float, alpha: float, form: str):
    A, Bu, Bd, Ca, Da = model.matrices(b, P_d)
    Gx, Gw = ulm_law_matrices(Ca, Da, alpha, form)
    return A, Bu, Bd, Ca, Da, Gx, Gw


_STATES = ("v", "F", "g_u", "g_nom")
_INPUTS = ("a_ref", "u_nomref", "d")
_OUTPUTS = ("v", "u", "a_m")


def _outputs(Ca, Da, Gx, Gw):
    n = Gx.shape[1]
    C = np.zeros((3, n))
    D = np.zeros((3, 3))
    Du = np.zeros((3, 1))
    C[0, 0] = 1.0
    C[1] = Gx[0]
    D[1] = Gw[0]
    Du[1, 0] = 1.0
    C[2, :2] = Ca[0]
    D[2, 2] = Da[0, 0]
    return C, D, Du


def _assemble(Ap, Bu, Bd, Gx, Gw, a_self: float, k: float):
    """Substitute u = Gx X + Gw w + u_LPV into the plant rows (Ap, Bu, Bd) and the filter rows.

    The G_u rows read ``g_next = a_self g + k u`` (``g_nom`` the same with u_nomref): for the
    continuous model a_self = -1/tau_eq, k = 1/tau_eq (derivatives); for the discrete one
    a_self = phi, k = 1 - phi (next samples).
    """
    n = 4
    Ae = np.zeros((n, n))
    Be = np.zeros((n, 3))
    Beu = np.zeros((n, 1))
    Ae[:2, :2] = Ap
    Ae[:2] += Bu @ Gx
    Be[:2] = Bu @ Gw
    Be[:2, 2:3] += Bd
    Beu[:2] = Bu
    Ae[2] = k * Gx[0]
    Ae[2, 2] += a_self
    Be[2] = k * Gw[0]
    Beu[2, 0] = k
    Ae[3, 3] = a_self
    Be[3, 1] = k
    return Ae, Be, Beu


def extended_continuous(
    model: DesignModel, b: float, P_d: float, alpha: float, form: str, h: float, kind: str, tau: float
) -> LinearModel:
    """The continuous extended model used for synthesis (original coordinates)."""
    A, Bu, Bd, Ca, Da, Gx, Gw = _law(model, b, P_d, alpha, form)
    te = equivalent_tau(h, kind, tau)
    Ae, Be, Beu = _assemble(A, Bu, Bd, Gx, Gw, -1.0 / te, 1.0 / te)
    C, D, Du = _outputs(Ca, Da, Gx, Gw)
    return LinearModel(Ae, Be, Beu, C, D, Du, None, _STATES, _INPUTS, _OUTPUTS)


def extended_discrete(
    model: DesignModel, b: float, P_d: float, alpha: float, form: str, h: float, kind: str, tau: float
) -> LinearModel:
    """The discrete extended model: exactly what the run-time code computes at sample time h.

    X[k] = [v[k], F[k], g_u[k], g_nom[k]] with g_u[k] = G_u[u_applied][k] (already
    containing u[k-1]); w[k] = [a_ref[k], u_nomref[k], d[k]], d held over the sample.
    """
    A, Bu, Bd, Ca, Da, Gx, Gw = _law(model, b, P_d, alpha, form)
    phi = lag_pole(h, kind, tau)
    Ad, Bud_d = zoh(A, np.hstack([Bu, Bd]), h)
    Ae, Be, Beu = _assemble(Ad, Bud_d[:, :1], Bud_d[:, 1:], Gx, Gw, phi, 1.0 - phi)
    C, D, Du = _outputs(Ca, Da, Gx, Gw)
    return LinearModel(Ae, Be, Beu, C, D, Du, h, _STATES, _INPUTS, _OUTPUTS)


def simulate_linear(sys: LinearModel, w: np.ndarray, u_lpv: np.ndarray, x0: np.ndarray | None = None) -> dict:
    """Step a discrete LinearModel: returns states (N+1, n) and outputs (N, 3)."""
    assert sys.dt is not None, "simulate_linear takes a discrete model"
    N = w.shape[0]
    x = np.zeros(sys.A.shape[0]) if x0 is None else np.array(x0, float)
    X = np.zeros((N + 1, x.size))
    Y = np.zeros((N, sys.C.shape[0]))
    X[0] = x
    for k in range(N):
        Y[k] = sys.C @ x + sys.D @ w[k] + sys.Du[:, 0] * u_lpv[k]
        x = sys.A @ x + sys.B @ w[k] + sys.Bu[:, 0] * u_lpv[k]
        X[k + 1] = x
    return {"x": X, "y": Y}
