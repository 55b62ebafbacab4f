"""Filters of the error-based ultra-local model.

G_u  the one causal filter applied both to the past applied pedal and to
     u_nomref (docs/method.md §3). ``kind="delay"``: a one-sample delay; ``kind="lag"``:
     a first-order lag of time constant tau, discretised exactly (ZOH) and
     *always* including the one-sample delay of paper Fig. 4. Discrete recursion
     at the controller sample time h::

         g[k] = phi * g[k-1] + (1 - phi) * u[k-1],   phi = exp(-h/tau)  (0 for delay)

G_f  the derivative filter of paper eqs. 18-19, for when acceleration is not
     measured: G_f(s) = s / (T^2 s^2 + 2 T s + 1).

:class:`UlmFilter` is the family the scenario chooses from (``ulm.filter.kind``: delay, lag,
paper), in the discrete form the kernel runs and the continuous form synthesis uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


def lag_pole(h: float, kind: str, tau: float) -> float:
    """phi of the discrete G_u recursion (dimensionless, in [0, 1)).

    Parameters
    ----------
    h : float
        Controller sample time, s.
    kind : {"delay", "lag"}
        One-sample delay (phi = 0) or first-order lag with that delay (phi = exp(-h/tau)).
    tau : float
        Time constant of the lag, s (unused for the delay).
    """
    if kind == "delay":
        return 0.0
    if kind == "lag":
        if tau <= 0 or h <= 0:
            raise ValueError("tau and h must be positive")
        return math.exp(-h / tau)
    raise ValueError(f"unknown G_u kind {kind!r}")


def equivalent_tau(h: float, kind: str, tau: float) -> float:
    """Time constant of the continuous lag that has the discrete loop's integral gain.

    In the ULM loop u = G_u[u] + s the discrete filter accumulates
    (1 - phi) * s per sample, a rate (1 - phi)/h; a continuous lag tau_eq gives
    s/tau_eq. Matching: tau_eq = h / (1 - exp(-h/tau)). For tau = h this is
    1.58 h, not h: a continuous model with tau would overstate the gain by 1.58x.

    Parameters
    ----------
    h : float
        Controller sample time, s.
    kind : {"delay", "lag"}
        The discrete filter (see :func:`lag_pole`); the delay gives ``tau_eq = h``.
    tau : float
        Time constant of the discrete lag, s.
    """
    return h / (1.0 - lag_pole(h, kind, tau))


# ------------------------------------------------------------------ the filter family G (order <= 2)
KINDS = ("delay", "lag", "paper")


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u`` over one sample.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Continuous state matrix, 1/s.
    B : ndarray, shape (n, m)
        Continuous input matrix (units of the state per unit input per second).
    h : float
        Sample time, s.

    Returns
    -------
    A_d : ndarray, shape (n, n)
        ``exp(A h)``.
    B_d : ndarray, shape (n, m)
        ``int_0^h exp(A s) ds B``.
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def paper_filter(T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C_lp, C_der) of the paper's filter (eqs. 18-19) with time constant T (s), scaled.

    The state is ``zeta = [T ydot_hat, y_lp]``: the paper's eq. 19 state x (x_1 = ydot_hat,
    x_2 = -y_lp / T^2) after the similarity transform zeta = S x, S = diag(T, -T^2)::

        A = [[-2/T, -1/T], [1/T, 0]],  B = [1/T, 0]^T,  C_der = [1/T, 0],  C_lp = [0, 1]

    C_der zeta = G_f[s] with G_f(s) = s / (T^2 s^2 + 2 T s + 1) (eq. 18, the derivative estimate),
    C_lp zeta = the input's low-passed copy 1 / (T s + 1)^2, the same transfers as eq. 19.
    Why not eq. 19 as printed: its entries span 1/T^2 (B) to T^2 (C_lp), and inside the ULM loop
    of the generalised plant that spread (x 330 at T = 0.05 s) pushed ||[A, B2]|| from ~2e2 to
    ~7e3, so the relative PBH margin of the ULM's integral mode at s = 0 (controllable, the same
    mode as with the lag) fell below the pre-check's tolerance and every synthesis was refused.
    Here every entry is O(1/T), as with the lag's 1/tau.
    """
    if T <= 0:
        raise ValueError("T must be positive")
    A = np.array([[-2.0 / T, -1.0 / T], [1.0 / T, 0.0]])
    B = np.array([[1.0 / T], [0.0]])
    return A, B, np.array([0.0, 1.0]), np.array([1.0 / T, 0.0])


@dataclass(frozen=True)
class UlmFilter:
    """The one filter G of the ULM: G_u on the pedal and u_nomref, and (optionally) on the acceleration.

    Discrete form at the controller sample time h (what the run-time kernel computes; the
    input of sample k-1 reaches the output at sample k, paper Fig. 4's delay)::

        z[k] = A_d z[k-1] + B_d s[k-1],   G[s][k] = C_lp z[k],   G_f[s][k] = C_der z[k]

    * ``delay``: z[k] = s[k-1] (order 1);
    * ``lag``: 1 / (tau s + 1) by ZOH, A_d = exp(-h/tau) (order 1);
    * ``paper``: eqs. 18-19 with T (order 2): low-pass 1/(T s + 1)^2 and derivative
      G_f(s) = s/(T^2 s^2 + 2 T s + 1), both by ZOH of the (scaled) eq. 19 realisation
      (:func:`paper_filter`).

    The continuous form used for synthesis has the same structure with the time constant
    that gives the discrete filter's mean delay (``h C_lp (I - A_d)^-2 B_d``): in the ULM loop
    u = G[u] + ... the integral gain is 1 / (mean delay), so this keeps it exact (for the lag
    it is :func:`equivalent_tau`).
    """

    kind: str = "lag"
    tau: float = 0.1
    T: float = 0.05
    h: float = 0.01

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown filter kind {self.kind!r}; known: {', '.join(KINDS)}")
        if self.h <= 0 or self.tau <= 0 or self.T <= 0:
            raise ValueError("h, tau and T must be positive")

    @property
    def order(self) -> int:
        return 2 if self.kind == "paper" else 1

    @property
    def has_derivative(self) -> bool:
        return self.kind == "paper"

    def discrete(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_d (q, q), B_d (q,), C_lp (q,), C_der (q,)) at sample time h."""
        if self.kind == "paper":
            A, B, Clp, Cder = paper_filter(self.T)
            Ad, Bd = zoh(A, B, self.h)
            return Ad, Bd[:, 0], Clp, Cder
        phi = lag_pole(self.h, self.kind, self.tau)
        return np.array([[phi]]), np.array([1.0 - phi]), np.array([1.0]), np.array([0.0])

    def mean_delay(self) -> float:
        """Mean delay (s) of the discrete low-pass: h C_lp (I - A_d)^-2 B_d (its DC gain is 1)."""
        Ad, Bd, Clp, _ = self.discrete()
        M = np.linalg.inv(np.eye(self.order) - Ad)
        return float(self.h * Clp @ M @ M @ Bd)

    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A (q, q), B (q,), C_lp (q,), C_der (q,)) of the synthesis model (mean delay matched)."""
        D = self.mean_delay()
        if self.kind == "paper":
            A, B, Clp, Cder = paper_filter(D / 2.0)
            return A, B[:, 0], Clp, Cder
        return np.array([[-1.0 / D]]), np.array([1.0 / D]), np.array([1.0]), np.array([0.0])
