"""The generalised plant of paper Fig. 3 for both designs, at frozen scheduling values.

Exogenous inputs ``w = [w_r, w_n, w_d, w_u, w_a]``:

* ``w_r``  drives the reference model W_ref; v_ref, a_ref = s v_ref, jerk = s^2 v_ref and
  u_nomref (the nominal inverse of the reference, docs/method.md §3) are all generated from
  its state, so they are consistent and never independent worst-case inputs (docs/method.md §5);
* ``w_n``  speed-measurement noise through W_n (m/s);
* ``w_d``  acceleration disturbance through W_d (m/s^2): grade, model error;
* ``w_u``  error of the nominal inverse u_nomref through W_unomref (% pedal);
* ``w_a``  error of the a_ref the ULM uses, through W_ydotref (m/s^2);
* ``w_g``  road grade through W_grade (m/s^2 of g sin(grade)): it enters dv/dt but not a_m,
  because an accelerometer measures specific force and does not see the grade (docs/method.md §3);
  W_d, by contrast, is a force-type disturbance (model error) that the accelerometer sees;
* ``w_na`` accelerometer noise through W_na (m/s^2); it enters only where the LPV
  controller itself measures a_m (the 2-DOF baseline).

Control input ``u_c`` (% pedal): the LPV controller output, through the input filter
1/(tau_in s + 1) that makes B2 parameter-independent; the filter is part of the
controller at run time.

Performance outputs ``z = [W_z1 e, W_z2 u_c]`` with e = v_ref - v (the report says
W_z2 weights u_LPV). Measurement (the same for LPV+ULM and LPV-only) ``y = v_ref - v_m``,
v_m = v + noise; the 2-DOF baseline (``measure_accel=True``) measures in addition the
acceleration error ``a_ref - a_m`` with a_m = (F - k P_d v)/m + W_d w_d + W_na w_na, so it
has the sensor the ULM uses (docs/method.md §7).

Scheduling ``rho = (b, P_d)`` [+ 1/alpha when alpha is scheduled]: b is the
pedal-to-force gain in use (A_t while throttling, A_b while braking; the paper's
box [A_t, A_b, P_d] collapses to this because the merged pedal uses one at a time).
In the ULM design the filter states of G are carried in force units
(gamma = b z_u, psi = b z_nom, and with a filtered or estimated acceleration
chi = (b/alpha_pct) z_a, xi = (b/alpha_pct) z_ref): at frozen b this is an exact similarity transform,
and in these coordinates every matrix entry is multilinear in (b, P_d, 1/alpha), so
the box-vertex plants with multilinear coordinates reproduce the plant inside the
box exactly (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ulmlpv.config.schema import STATIC_WEIGHTS, WeightsConfig
from ulmlpv.design.weights import SSBlock, tf_block
from ulmlpv.synthesis.plant import Plant
from ulmlpv.ulm.extended import DesignModel
from ulmlpv.ulm.filters import UlmFilter
from ulmlpv.ulm.law import FORMS, alpha_pct
from ulmlpv.ulm.pedal import continuous_tau

FORCE_SCALE = 1e-3  # forces carried in kN inside the generalised plant (conditioning)
W_NAMES = ("w_r", "w_n", "w_d", "w_u", "w_a", "w_g", "w_na")


@dataclass(frozen=True)
class Weights:
    """State-space blocks of the six weights (docs/method.md §5)."""

    W_ref: SSBlock
    W_z1: SSBlock
    W_z2: SSBlock
    W_n: SSBlock
    W_d: float
    W_unomref: float
    W_ydotref: float
    W_grade: float = 0.0
    W_na: float = 0.05

    @classmethod
    def from_config(cls, cfg: WeightsConfig) -> Weights:
        """From :class:`ulmlpv.config.schema.WeightsConfig`, after its shape check
        (:meth:`~ulmlpv.config.schema.WeightsConfig.check_shapes`, the one place it is made).

        Parameters
        ----------
        cfg : WeightsConfig
            The scenario's ``design.weights`` (num/den of each weight).

        Raises
        ------
        ConfigError
            W_ref of relative degree < 3, or a static weight given as a dynamic one.
        """
        cfg.check_shapes()
        static = {name: float(tf_block(getattr(cfg, name).num, getattr(cfg, name).den).D[0, 0])
                  for name in STATIC_WEIGHTS}
        return cls(
            W_ref=tf_block(cfg.W_ref.num, cfg.W_ref.den),
            W_z1=tf_block(cfg.W_z1.num, cfg.W_z1.den),
            W_z2=tf_block(cfg.W_z2.num, cfg.W_z2.den),
            W_n=tf_block(cfg.W_n.num, cfg.W_n.den),
            **static,
        )


@dataclass(frozen=True)
class UlmSetup:
    """What the ULM contributes to the plant: alpha (paper units), law form, G_u, sample time.

    ``alpha_gain_ratio`` r: alpha follows the pedal gain, alpha_pct = r b / m at each frozen b
    (``alpha`` is then unused). The ULM terms carry b / alpha_pct = m / r: the loop gain no
    longer depends on b, and the plant stays multilinear in (b, P_d) with no extra parameter.

    ``pedal_tau`` T_p: the ULM's pedal model (:mod:`ulmlpv.ulm.pedal`), a lag 1/(T_p' s + 1) in
    front of G's two pedal inputs, T_p' the continuous equivalent of the run-time discrete lag
    (:func:`ulmlpv.ulm.pedal.continuous_tau`); its states are carried in force units too.
    """

    alpha: float
    form: str = "feedforward"
    kind: str = "lag"
    tau: float = 0.1
    h: float = 0.01
    alpha_gain_ratio: float | None = None
    T: float = 0.05
    acceleration: str = "raw"  # "raw" a_m, "filtered" a_m through G, "estimated" G_f[v_m]
    pedal_tau: float | None = None  # the ULM's pedal model, s (ulmlpv.ulm.pedal); None: G reads the pedal

    @property
    def filter(self) -> UlmFilter:
        return UlmFilter(self.kind, self.tau, self.T, self.h)

    def alpha_pct_at(self, b: float, mass: float) -> float:
        """alpha in m/s^2 per % pedal at the frozen gain b (N/%), for a vehicle of ``mass`` kg."""
        if self.alpha_gain_ratio is not None:
            return self.alpha_gain_ratio * b / mass
        return alpha_pct(self.alpha)


@dataclass(frozen=True)
class GeneralisedPlant(Plant):
    """P(rho) with inputs [w; u_c] and outputs [z; y], plus names for analysis."""

    state_names: tuple[str, ...] = ()
    e_row: np.ndarray | None = None  # tracking error v_ref - v as a row over the state


class _Builder:
    """Index bookkeeping for a hand-assembled state-space model."""

    def __init__(self):
        self.names: list[str] = []
        self.slices: dict[str, slice] = {}

    def add(self, name: str, n: int) -> slice:
        """Append ``n`` states called ``name`` (``name0``, ``name1``, ... when n > 1); their slice."""
        s = slice(len(self.names), len(self.names) + n)
        self.names.extend(f"{name}{i}" if n > 1 else name for i in range(n))
        self.slices[name] = s
        return s


#: Columns of w (:data:`W_NAMES`).
WR, WN, WD, WU, WA, WG, WNA = range(len(W_NAMES))


@dataclass(frozen=True)
class _States:
    """Where each part of the generalised plant's state sits (slices, or an int for one state).

    ``ig``/``ip`` (G_u filters of the applied and the nominal pedal) exist with the ULM,
    ``ia``/``ir`` (filters of a_m or v_m, and of a_ref) with a filtered or estimated ULM
    acceleration, ``iaf`` with the 2-DOF baseline's measurement filter; otherwise None.
    """

    names: tuple[str, ...]
    r: slice
    iv: int
    iF: int
    iu: int
    z1: slice
    xn: slice
    z2: slice
    ig: slice | None = None
    ip: slice | None = None
    ia: slice | None = None
    ir: slice | None = None
    iaf: int | None = None
    iqu: int | None = None  # the pedal model of the applied pedal, b * p_u, kN
    iqn: int | None = None  # the pedal model of u_nomref, b * p_n, kN

    @property
    def n(self) -> int:
        return len(self.names)


def _state_layout(weights: Weights, ulm: UlmSetup | None, q: int, filtered: bool) -> _States:
    """State order: reference model, v, F (kN), the ULM's filter blocks (order q each), input
    filter u_f, W_z1, W_n, W_z2 states, and the 2-DOF measurement filter."""
    sb = _Builder()
    r = sb.add("x_ref", weights.W_ref.n)
    iv = sb.add("v", 1).start
    iF = sb.add("F", 1).start
    ig = ip = ia = ir = iqu = iqn = None
    if ulm is not None:
        ig = sb.add("gamma", q)  # b * z_u, kN
        ip = sb.add("psi", q)  # b * z_n, kN
        if ulm.pedal_tau is not None:
            iqu = sb.add("pi_u", 1).start  # b * p_u, kN: the pedal model's lag of the applied pedal
            iqn = sb.add("pi_n", 1).start  # b * p_n, kN: of u_nomref
        if ulm.acceleration != "raw":
            ia = sb.add("chi", q)  # (b / alpha_pct) * z_a, kN (z_a filters a_m, or v for G_f)
            ir = sb.add("xi", q)  # (b / alpha_pct) * z_r, kN (z_r filters a_ref)
    iu = sb.add("u_f", 1).start
    z1 = sb.add("x_z1", weights.W_z1.n)
    xn = sb.add("x_n", weights.W_n.n)
    z2 = sb.add("x_z2", weights.W_z2.n)
    iaf = sb.add("x_af", 1).start if filtered else None
    return _States(tuple(sb.names), r, iv, iF, iu, z1, xn, z2, ig, ip, ia, ir, iaf, iqu, iqn)


def _reference_signals(Wr: SSBlock, st: _States, model: DesignModel, P_d: float):
    """v_ref, a_ref = s v_ref and F_cmd (N: the force the nominal inverse commands, eq. 15 with
    the actuator lag) as rows over the state, all from the reference model's state."""
    m, k, T = model.mass, model.k_drag, model.T
    v_ref = np.zeros(st.n)
    v_ref[st.r] = Wr.C[0]
    a_ref = np.zeros(st.n)
    a_ref[st.r] = (Wr.C @ Wr.A)[0]
    j_ref = np.zeros(st.n)
    j_ref[st.r] = (Wr.C @ Wr.A @ Wr.A)[0]
    F_cmd = m * a_ref + k * P_d * v_ref + T * (m * j_ref + k * P_d * a_ref)
    return v_ref, a_ref, F_cmd


def _measured_acceleration(st: _States, model: DesignModel, P_d: float, weights: Weights):
    """a_m = (F - k P_d v)/m + W_d w_d (F in kN) as rows over the state and over w."""
    a_m = np.zeros(st.n)
    a_m[st.iF] = 1.0 / (model.mass * FORCE_SCALE)
    a_m[st.iv] = -model.k_drag * P_d / model.mass
    a_m_w = np.zeros(len(W_NAMES))
    a_m_w[WD] = weights.W_d
    return a_m, a_m_w


def _force_input(st: _States, b: float, ap: float | None, ulm: UlmSetup | None, weights: Weights,
                 F_cmd, a_ref, a_m, a_m_w, Clp, Cder):
    """b u (N) as rows over the state and over w: b u_f alone (LPV-only), or with the ULM law
    u = u_f + c_ff u_nomref + G[u] - G[u_nom] + (a_ref - a_m)/alpha_pct (docs/method.md §3)."""
    fs = FORCE_SCALE
    bu = np.zeros(st.n)
    bu_w = np.zeros(len(W_NAMES))
    if ulm is None:
        bu[st.iu] = b
        return bu, bu_w
    c_ff = FORMS[ulm.form]
    bu += c_ff * F_cmd
    bu_w[WU] += c_ff * b * weights.W_unomref
    if ulm.acceleration == "raw":
        bu += (b / ap) * (a_ref - a_m)
        bu_w[WA] += (b / ap) * weights.W_ydotref
        bu_w -= (b / ap) * a_m_w
    else:
        bu[st.ia] -= (Clp if ulm.acceleration == "filtered" else Cder) / fs
        bu[st.ir] += Clp / fs
    bu[st.ig] += Clp / fs
    bu[st.ip] -= Clp / fs
    bu[st.iu] += b
    return bu, bu_w


def _ulm_filter_rows(A, B1, st: _States, ulm: UlmSetup, b: float, ap: float, weights: Weights,
                     Af, Bf, bu, bu_w, F_cmd, a_ref, a_m, a_m_w) -> None:
    """The ULM's filter states (in A and B1, in place): z' = Af z + Bf s for s = b u (gamma),
    F_cmd (psi) and, with a filtered or estimated acceleration, a_m or v_m (chi) and a_ref (xi)."""
    fs = FORCE_SCALE

    def filter_rows(blk, sx, sw):
        A[blk, blk] += Af
        A[blk] += np.outer(Bf, sx)
        B1[blk] += np.outer(Bf, sw)

    u_nom_w = np.zeros(len(W_NAMES))
    u_nom_w[WU] = b * weights.W_unomref
    if ulm.pedal_tau is None:
        filter_rows(st.ig, fs * bu, fs * bu_w)
        filter_rows(st.ip, fs * F_cmd, fs * u_nom_w)
    else:  # G reads the pedal model's lags, which read b u and F_cmd = b u_nomref
        tp = continuous_tau(ulm.h, ulm.pedal_tau)
        for iq, blk, sx, sw in ((st.iqu, st.ig, bu, bu_w), (st.iqn, st.ip, F_cmd, u_nom_w)):
            A[iq] += fs * sx / tp
            A[iq, iq] -= 1.0 / tp
            B1[iq] += fs * sw / tp
            unit = np.zeros(st.n)
            unit[iq] = 1.0
            filter_rows(blk, unit, np.zeros(len(W_NAMES)))
    if ulm.acceleration == "raw":
        return
    Wn = weights.W_n
    if ulm.acceleration == "filtered":
        sa, sa_w = a_m, a_m_w
    else:  # G_f on the measured speed v_m = v + n (the noise of W_n)
        sa = np.zeros(st.n)
        sa[st.iv] = 1.0
        sa[st.xn] = Wn.C[0]
        sa_w = np.zeros(len(W_NAMES))
        sa_w[WN] = Wn.D[0, 0]
    filter_rows(st.ia, fs * (b / ap) * sa, fs * (b / ap) * sa_w)
    ar_w = np.zeros(len(W_NAMES))
    ar_w[WA] = weights.W_ydotref
    filter_rows(st.ir, fs * (b / ap) * a_ref, fs * (b / ap) * ar_w)


def _performance_outputs(st: _States, W1: SSBlock, W2: SSBlock, e):
    """z = [W_z1 e, W_z2 u_c]: C1, D11, D12."""
    C1 = np.zeros((2, st.n))
    D11 = np.zeros((2, len(W_NAMES)))
    D12 = np.zeros((2, 1))
    C1[0] = W1.D[0, 0] * e
    C1[0, st.z1] += W1.C[0]
    C1[1, st.z2] = W2.C[0]
    D12[1, 0] = W2.D[0, 0]
    return C1, D11, D12


def _measurements(A, B1, st: _States, weights: Weights, e, a_ref, a_m, a_m_w, measure_accel: bool,
                  accel_filter_tau: float | None):
    """y = v_ref - v_m, and for the 2-DOF baseline a_ref - a_m (raw, or through the measurement
    filter whose rows are written into A and B1 here): C2, D21."""
    Wn = weights.W_n
    C2 = e.copy()[None, :]
    C2[0, st.xn] -= Wn.C[0]
    D21 = np.zeros((1, len(W_NAMES)))
    D21[0, WN] = -Wn.D[0, 0]
    if not measure_accel:
        return C2, D21
    y_a = a_ref - a_m
    y_a_w = -a_m_w
    if st.iaf is not None:
        A[st.iaf] = y_a / accel_filter_tau
        A[st.iaf, st.iaf] -= 1.0 / accel_filter_tau
        B1[st.iaf] = y_a_w / accel_filter_tau
        y_a = np.zeros(st.n)
        y_a[st.iaf] = 1.0
        y_a_w = np.zeros(len(W_NAMES))
    y_a_w[WNA] = -weights.W_na
    return np.vstack([C2, y_a]), np.vstack([D21, y_a_w])


def generalised_plant(
    model: DesignModel,
    weights: Weights,
    tau_in: float,
    b: float,
    P_d: float,
    ulm: UlmSetup | None,
    measure_accel: bool = False,
    accel_filter_tau: float | None = None,
) -> GeneralisedPlant:
    """P(b, P_d) for the LPV+ULM design (``ulm`` given), the LPV-only design (``ulm=None``) or
    the 2-DOF baseline (``ulm=None, measure_accel=True``: y = [v_ref - v_m, a_ref - a_m]).

    Built in named steps: the state layout, the reference signals, the measured acceleration,
    the force input b u (with the ULM law substituted), the plant rows dv/dt and dF/dt, the
    ULM's filter rows, the input filter, the weights, and the outputs z and y.

    Parameters
    ----------
    model : DesignModel
        mass (kg), k_drag (N s^2/m^2), actuator T (s).
    weights : Weights
        The weights' state-space blocks and static gains (:meth:`Weights.from_config`).
    tau_in : float
        Input-filter time constant, s.
    b : float
        Pedal-to-force gain, N per % pedal (> 0).
    P_d : float
        Drag scheduling parameter = speed, m/s.
    ulm : UlmSetup or None
        The ULM of the LPV+ULM design; None for the LPV-only and 2-DOF structures.
    measure_accel : bool
        Add the acceleration error a_ref - a_m (m/s^2) as a second measurement (LPV-only only).
    accel_filter_tau : float or None
        With ``measure_accel``: the second measurement is x_af, x_af' = (a_ref - a_m - x_af)/tau
        (s), plus W_na w_na. a_m depends on P_d, so this measurement filter (dual of the input
        filter; it runs inside the controller) is what makes C2 parameter-independent for the
        polytopic LMIs. None: the raw a_ref - a_m - W_na w_na (for analysis with a controller
        that contains the filter).
    """
    if measure_accel and ulm is not None:
        raise ValueError("measure_accel is for the LPV-only structure (the ULM already uses a_m)")
    fs, T = FORCE_SCALE, model.T
    Wr, W1, W2, Wn = weights.W_ref, weights.W_z1, weights.W_z2, weights.W_n
    Af, Bf, Clp, Cder = ulm.filter.continuous() if ulm is not None else (None, None, None, None)
    st = _state_layout(weights, ulm, 0 if Af is None else Af.shape[0], measure_accel and accel_filter_tau is not None)
    n = st.n
    A = np.zeros((n, n))
    B1 = np.zeros((n, len(W_NAMES)))
    B2 = np.zeros((n, 1))

    A[st.r, st.r] = Wr.A
    B1[st.r, WR] = Wr.B[:, 0]
    v_ref, a_ref, F_cmd = _reference_signals(Wr, st, model, P_d)
    a_m, a_m_w = _measured_acceleration(st, model, P_d, weights)
    ap = ulm.alpha_pct_at(b, model.mass) if ulm is not None else None  # alpha, m/s^2 per % pedal
    bu, bu_w = _force_input(st, b, ap, ulm, weights, F_cmd, a_ref, a_m, a_m_w, Clp, Cder)

    # plant: dv/dt = a_m - g sin(grade) (the accelerometer does not see the grade); F' = (b u - F)/T
    A[st.iv] = a_m
    B1[st.iv] = a_m_w
    B1[st.iv, WG] = -weights.W_grade
    A[st.iF] = fs * bu / T
    A[st.iF, st.iF] -= 1.0 / T
    B1[st.iF] = fs * bu_w / T
    if ulm is not None:
        _ulm_filter_rows(A, B1, st, ulm, b, ap, weights, Af, Bf, bu, bu_w, F_cmd, a_ref, a_m, a_m_w)
    # input filter: the only place u_c enters (B2 constant)
    A[st.iu, st.iu] = -1.0 / tau_in
    B2[st.iu, 0] = 1.0 / tau_in

    # tracking error e = v_ref - v, its weight, noise weight, control weight
    e = v_ref.copy()
    e[st.iv] -= 1.0
    A[st.z1, st.z1] = W1.A
    A[st.z1, :] += W1.B @ e[None, :]
    A[st.xn, st.xn] = Wn.A
    B1[st.xn, WN] = Wn.B[:, 0]
    A[st.z2, st.z2] = W2.A
    B2[st.z2, 0] = W2.B[:, 0]

    C1, D11, D12 = _performance_outputs(st, W1, W2, e)
    C2, D21 = _measurements(A, B1, st, weights, e, a_ref, a_m, a_m_w, measure_accel, accel_filter_tau)
    D22 = np.zeros((C2.shape[0], 1))
    return GeneralisedPlant(A, B1, B2, C1, C2, D11, D12, D21, D22, st.names, e)
