"""The extended plant (paper §3, eq. 20), derived from the interconnection the simulator runs.

Eq. 20 as printed has inconsistent block sizes; it is not transcribed here.
Instead the ULM law is written once as ``u = G_x X + G_w w + u_LPV``
(:func:`ulmlpv.ulm.law.ulm_law_rows`) and substituted into

* the design model (docs/method.md §2, item 3) at frozen scheduling values (b, P_d)::

      v' = (F - k_d P_d v) / m + d          a_m = v'  (d: acceleration disturbance)
      F' = (b u - F) / T                    b: pedal-to-force gain, N per % pedal

* the filter states of G (:class:`ulmlpv.ulm.filters.UlmFilter`): g_u (of the applied pedal),
  g_nom (of u_nomref) and, when the acceleration is filtered or estimated, z_a (of a_m, or of
  the speed for G_f) and z_r (of a_ref); one state each for delay/lag, two for the paper's filter.

Two realisations share that one substitution:

:func:`extended_model` with ``discrete=True``: what the run-time code does at sample time h,
the design model discretised by ZOH, G_u exact; with ``discrete=False``: the synthesis model, G
in continuous form with the discrete filter's mean delay (for the lag:
:func:`ulmlpv.ulm.filters.equivalent_tau`).

State X = [v, F, g_u, g_nom (, z_a, z_r) (, p_u, p_n)]; exogenous inputs w = [a_ref, u_nomref, d];
control input u_LPV (% pedal); outputs [v, u, a_m]. With a pedal model (``pedal_tau``,
:mod:`ulmlpv.ulm.pedal`) p_u and p_n are its lags of the applied pedal and of u_nomref, and
g_u, g_nom filter them instead of the pedal itself (at a frozen point one side is in use: the
lag of that side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ulmlpv.ulm.filters import UlmFilter, zoh
from ulmlpv.ulm.law import alpha_pct, ulm_law_rows
from ulmlpv.ulm.pedal import continuous_tau, pedal_gain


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

    def matrices(self, b: float, P_d: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_p, B_u, B_d, C_a, D_a) of the design model at a frozen point.

        Parameters
        ----------
        b : float
            Pedal-to-force gain, N per % pedal.
        P_d : float
            Speed at which the drag is linearised, m/s.

        Returns
        -------
        A_p (2, 2), B_u (2, 1), B_d (2, 1), C_a (1, 2), D_a (1, 1)
            State ``[v, F]``; ``a_m = C_a x + D_a d``.
        """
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


_INPUTS = ("a_ref", "u_nomref", "d")
_OUTPUTS = ("v", "u", "a_m")


def _setup(kind: str, tau: float, T: float, h: float, acceleration: str):
    f = UlmFilter(kind, tau, T, h)
    if acceleration == "estimated" and not f.has_derivative:
        raise ValueError("acceleration 'estimated' needs the paper's filter (kind 'paper'): G_f = s/(T s + 1)^2")
    return f


def _names(q: int, mode: str) -> tuple[str, ...]:
    blocks = ["g_u", "g_nom"] + (["z_a", "z_r"] if mode != "raw" else [])
    return ("v", "F") + tuple(f"{b}{i}" if q > 1 else b for b in blocks for i in range(q))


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


def _assemble(Ap, Bu, Bd, Ca, Da, Gx, Gw, Af, Bf, mode: str, pedal=None):
    """Substitute u = Gx X + Gw w + u_LPV into the plant rows (Ap, Bu, Bd) and the filter rows.

    Every filter block reads ``z_next = Af z + Bf s`` with its input s a row over (X, w, u_LPV):
    derivatives for the continuous model, next samples for the discrete one.
    z_u <- u, z_n <- u_nomref, z_a <- a_m ("filtered") or v ("estimated"), z_r <- a_ref.
    With ``pedal`` = (a_p, b_p), the pedal model's lags (the last two states) p_u <- u and
    p_n <- u_nomref read ``p_next = a_p p + b_p s``, and z_u <- p_u, z_n <- p_n.
    """
    q = Af.shape[0]
    n = Gx.shape[1]
    Ae = np.zeros((n, n))
    Be = np.zeros((n, 3))
    Beu = np.zeros((n, 1))
    Ae[:2, :2] = Ap
    Ae[:2] += Bu @ Gx
    Be[:2] = Bu @ Gw
    Be[:2, 2:3] += Bd
    Beu[:2] = Bu

    def block(i, sx, sw, su):
        blk = slice(2 + i * q, 2 + (i + 1) * q)
        Ae[blk, blk] += Af
        Ae[blk] += np.outer(Bf, sx)
        Be[blk] += np.outer(Bf, sw)
        Beu[blk, 0] += Bf * su

    zx, zw = np.zeros(n), np.zeros(3)
    if pedal is None:
        block(0, Gx[0], Gw[0], 1.0)
        block(1, zx, np.array([0.0, 1.0, 0.0]), 0.0)
    else:
        a_p, b_p = pedal
        iu, i_n = n - 2, n - 1
        for i, sx, sw, su in ((iu, Gx[0], Gw[0], 1.0), (i_n, zx, np.array([0.0, 1.0, 0.0]), 0.0)):
            Ae[i, i] += a_p
            Ae[i] += b_p * sx
            Be[i] += b_p * sw
            Beu[i, 0] += b_p * su
        for j, i in ((0, iu), (1, i_n)):
            unit = zx.copy()
            unit[i] = 1.0
            block(j, unit, zw, 0.0)
    if mode != "raw":
        if mode == "filtered":
            sx = zx.copy()
            sx[:2] = Ca[0]
            block(2, sx, np.array([0.0, 0.0, Da[0, 0]]), 0.0)
        else:
            sx = zx.copy()
            sx[0] = 1.0
            block(2, sx, zw, 0.0)
        block(3, zx, np.array([1.0, 0.0, 0.0]), 0.0)
    return Ae, Be, Beu


def _mode(acceleration: str, filter_acceleration: bool) -> str:
    """The acceleration mode of :func:`ulmlpv.ulm.law.ulm_law_rows`."""
    if acceleration == "estimated":
        return "estimated"
    return "filtered" if filter_acceleration else "raw"


def extended_model(
    model: DesignModel, b: float, P_d: float, alpha: float, form: str, h: float, kind: str, tau: float,
    *, discrete: bool, T: float = 0.05, acceleration: str = "measured", filter_acceleration: bool = False,
    pedal_tau: float | None = None,
) -> LinearModel:
    """The extended model at a frozen (b, P_d), discrete or continuous.

    ``discrete=True``: exactly what the run-time code computes at sample time h,
    X[k] = [v[k], F[k], z_u[k], z_n[k] (, z_a[k], z_r[k])], each filter state already containing
    its input of sample k-1; w[k] = [a_ref[k], u_nomref[k], d[k]], d held over the sample (ZOH).
    ``discrete=False``: the synthesis model, original coordinates, the filter G in its continuous
    form with the discrete filter's mean delay (:meth:`ulmlpv.ulm.filters.UlmFilter.continuous`).

    Parameters
    ----------
    model : DesignModel
        Nominal mass, drag and actuator time constant.
    b : float
        Frozen pedal-to-force gain, N per % pedal.
    P_d : float
        Frozen speed at which the drag is linearised, m/s.
    alpha : float
        ULM gain in the paper's units, m/s^2 per full pedal.
    form : {"feedforward", "disturbance"}
        Placement of u_nomref in the law (:data:`ulmlpv.ulm.law.FORMS`).
    h : float
        Controller sample time, s.
    kind : {"delay", "lag", "paper"}
        The filter G (:class:`ulmlpv.ulm.filters.UlmFilter`).
    tau : float
        Time constant of the lag, s.
    discrete : bool
        The run-time model at sample time ``h`` (True) or the continuous synthesis model.
    T : float
        Time constant of the paper's filter (eqs. 18-19), s.
    acceleration : {"measured", "estimated"}
        a_m measured, or estimated by G_f on the speed (needs ``kind="paper"``).
    filter_acceleration : bool
        Pass the measured a_m (and a_ref) through G as well.
    pedal_tau : float or None
        The ULM's pedal model: the lag (s) of the pedal side in use in front of G's pedal inputs
        (:mod:`ulmlpv.ulm.pedal`); None: none.

    Returns
    -------
    LinearModel
        ``dt = h`` when discrete, else None.
    """
    return _extended(model, b, P_d, alpha, form, h, _setup(kind, tau, T, h, acceleration),
                     _mode(acceleration, filter_acceleration), discrete=discrete, pedal_tau=pedal_tau)


def _pedal_rows(h: float, pedal_tau: float | None, discrete: bool):
    """(a_p, b_p) of the pedal model's lag, p_next = a_p p + b_p s (:mod:`ulmlpv.ulm.pedal`), or None."""
    if pedal_tau is None:
        return None
    if discrete:
        c = pedal_gain(h, pedal_tau)
        return 1.0 - c, c
    tp = continuous_tau(h, pedal_tau)
    return -1.0 / tp, 1.0 / tp


def _extended(model: DesignModel, b: float, P_d: float, alpha: float, form: str, h: float,
              f: UlmFilter, mode: str, discrete: bool, pedal_tau: float | None = None) -> LinearModel:
    """The one substitution of the law into the plant and filter rows (module doc), with the
    plant and G discretised (ZOH at ``h``) or continuous."""
    A, Bu, Bd, Ca, Da = model.matrices(b, P_d)
    Af, Bf, Clp, Cder = f.discrete() if discrete else f.continuous()
    Gx, Gw = ulm_law_rows(Ca, Da, alpha_pct(alpha), form, Clp, Cder, mode)
    pedal = _pedal_rows(h, pedal_tau, discrete)
    names = _names(f.order, mode)
    if pedal is not None:  # p_u, p_n appended; the law does not read them directly
        Gx = np.hstack([Gx, np.zeros((1, 2))])
        names = names + ("p_u", "p_n")
    if discrete:
        Ad, Bud_d = zoh(A, np.hstack([Bu, Bd]), h)
        A, Bu, Bd = Ad, Bud_d[:, :1], Bud_d[:, 1:]
    Ae, Be, Beu = _assemble(A, Bu, Bd, Ca, Da, Gx, Gw, Af, Bf, mode, pedal)
    C, D, Du = _outputs(Ca, Da, Gx, Gw)
    return LinearModel(Ae, Be, Beu, C, D, Du, h if discrete else None, names, _INPUTS, _OUTPUTS)


def simulate_linear(sys: LinearModel, w: np.ndarray, u_lpv: np.ndarray,
                    x0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Step a discrete LinearModel.

    Parameters
    ----------
    sys : LinearModel
        A discrete model (``dt`` set, e.g. :func:`extended_model` with ``discrete=True``).
    w : ndarray, shape (N, 3)
        Exogenous inputs ``[a_ref, u_nomref, d]`` per sample (m/s^2, %, m/s^2).
    u_lpv : ndarray, shape (N,)
        LPV control input per sample, % pedal.
    x0 : ndarray, shape (n,), optional
        Initial state (default 0).

    Returns
    -------
    dict
        ``x``: states, shape (N + 1, n); ``y``: outputs ``[v, u, a_m]``, shape (N, 3).

    Raises
    ------
    ValueError
        ``sys`` is continuous.
    """
    if sys.dt is None:
        raise ValueError("simulate_linear takes a discrete model")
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
