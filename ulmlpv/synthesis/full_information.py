"""The output-feedback problem whose disturbance the measurement recovers exactly.

When ``D21`` is square and invertible and ``A_w = A - B1 D21^-1 C2`` is Hurwitz, the
disturbance is known from y and u: the estimator ``xh' = A xh + B1 wh + B2 u``,
``wh = D21^-1 (y - C2 xh)`` has the error dynamics ``e' = A_w e`` (``e = x - xh``), which
w does not drive. Any full-information law ``u = F xh + L wh`` then gives the closed loop
``w -> z`` of ``u = F x + L w`` exactly, and since every output-feedback controller is a
full-information one, the output-feedback optimum *is* the full-information optimum
(Doyle, Glover, Khargonekar & Francis 1989, the "disturbance feedforward" problem; Zhou,
Doyle & Glover 1996 §16.9). Mixed-sensitivity plants ``augw(G, W_S, ...)`` with a stable G
and stable weights have this structure (``y = e = w - G u``: ``D21 = I``,
``eig(A_w) = eig(A)``).

Why a route of its own: the projected LMIs of :mod:`ulmlpv.synthesis.formulation` need a
Y with ``A_w' Y + Y A_w + Q(gamma) < 0`` (the Y side reduces to this Lyapunov inequality
when ``D21`` is invertible), i.e. ``Y >= Y_min``. With a squared near-integrating weight
(python-control's ``robust_siso.py`` design 2, weight DC gain 1e8, double pole at
1e-3 rad/s) ``Y_min`` has an eigenvalue of 1.1e10, and together with the X side's lower
bound ``gamma X_inf^-1`` every certificate pair has ``eig(X Y) >= 2.5e16`` at *every*
gamma from 1.003 to 1000 times the optimum (measured, and tested in
``tests/synthesis/test_full_information.py``): beyond double precision, so the
interior-point solver stalled at 17-20000 times the optimum. The full-information LMI
has no Y: one Lyapunov matrix X with the bounded-real lemma of the closed loop
``(A + B2 F, B1 + B2 L, C1 + D12 F, D11 + D12 L)``, with ``W = F X``:

``[[A X + X A' + B2 W + (B2 W)', B1 + B2 L, (C1 X + D12 W)'],
[*, -gamma I, (D11 + D12 L)'], [*, *, -gamma I]] < 0``, ``X > 0``.

The controller (order n) is the estimator with that law:
``Ak = A_w + B2 (F - L D21^-1 C2)``, ``Bk = (B1 + B2 L) D21^-1``,
``Ck = F - L D21^-1 C2``, ``Dk = L D21^-1``; its closed-loop poles are
``eig(A + B2 F)`` and ``eig(A_w)``.
"""

from __future__ import annotations

import time
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ulmlpv.errors import NumericalError
from ulmlpv.synthesis.chain import (
    REFINE_MIN_DECREASE,
    STATIC_REGULARISATION,
    Retries,
    Step,
    add_time,
    certificate_ok,
    fallback_steps,
    run_chain,
    scale_plants,
    scale_z,
    similarity,
    solve_recorded,
)
from ulmlpv.synthesis.lmi import LMIProblem, bblock, scalar_eye, transpose
from ulmlpv.synthesis.plant import ControllerMatrices, Plant
from ulmlpv.synthesis.reconstruct import balance_controllers, d22_transform
from ulmlpv.synthesis.verify import check_closed_loop

__all__ = ["applicable", "fi_problem", "observer_controller", "law", "normalising_transform",
           "synthesise_full_information", "D21_MAX_COND", "HURWITZ_RTOL", "X_FLOOR_RTOL",
           "CONDITIONING_CTRL_WEIGHT", "FI_MIN_GAIN", "FI_DISK_FACTORS", "FI_RETRIES"]

FloatArray = NDArray[np.float64]
#: ``D21`` worse conditioned than this is not treated as invertible (the estimator would
#: amplify y by ``1 / sigma_min(D21)``).
D21_MAX_COND = 1e8
#: ``A_w`` counts as Hurwitz when ``max Re eig < -HURWITZ_RTOL * max(1, |eig|_max)``: a mode
#: on the axis within rounding is not a stable error mode.
HURWITZ_RTOL = 1e-12
#: :func:`normalising_transform` floors the eigenvalues of X at this fraction of the largest
#: (the gamma-optimal X is singular in the limit).
X_FLOOR_RTOL = 1e-13
#: Weight of the law bound ``||[W L]||_2 <= tK`` in the conditioning objective.
CONDITIONING_CTRL_WEIGHT = 1e-3
#: The re-solves in normalised coordinates stop when one lowers gamma by less than this
#: fraction (as :data:`ulmlpv.synthesis.core.REFINE_MIN_GAIN`).
FI_MIN_GAIN = 1e-5
#: The back-off solves keep the poles of ``A + B2 F`` within ``|s| < f * max |eig(A)|``
#: (the plant's fastest mode) for each factor f in turn, then without a disk. Without it
#: the law ran to closed-loop poles of 2e4-3e4 rad/s at 0.3 % back-off on plants whose
#: fastest mode is 20 rad/s (Skogestad & Postlethwaite Example 2.11, python-control's
#: robust_siso design 2); with it 25-1.5e3 rad/s at the same gamma. Clarabel stopped with
#: NumericalError on some of these solves, on no pattern of the factor (at 300, 1e3, 3e3
#: or 1e4 on one plant or another; dividing the disk LMI by r was worse): hence two
#: factors before none.
FI_DISK_FACTORS = (1e3, 1e4)
#: Regularisation retries of the back-off solves: the polytopic pipeline's, then a static
#: regularisation of 1e-6. The conditioning problems are small (17 variables for a SISO
#: mixed-sensitivity plant of order 5) and their KKT systems ill-conditioned: on the random
#: mixed-sensitivity seed 1 with OpenBLAS's Haswell kernels, 4 of the chain's solves stopped
#: with numerical_error at 1e-7 and reached almost_solved at 1e-6.
FI_RETRIES: Retries = (STATIC_REGULARISATION, {"static_regularization_constant": 1e-6})


def applicable(P: Plant) -> tuple[bool, str]:
    """Whether ``P`` has a recoverable disturbance (module doc), and why not when not.

    Parameters
    ----------
    P : Plant
        The plant (D22 does not matter: the estimator uses the measured u).

    Returns
    -------
    (bool, str)
        The answer and a reason (``"D21 is 2 x 3"``, ``"A - B1 D21^-1 C2 has a pole at
        ..."``, or ``""``).
    """
    n, nw, nu, nz, ny = P.dims
    if n == 0:
        return False, "order 0"
    if ny != nw:
        return False, f"D21 is {ny} x {nw} (not square)"
    cond = float(np.linalg.cond(P.D21))
    if not cond < D21_MAX_COND:
        return False, f"D21 has condition number {cond:.3g}"
    Aw = P.A - P.B1 @ np.linalg.solve(P.D21, P.C2)
    ev = np.linalg.eigvals(Aw)
    worst = float(np.max(ev.real))
    if not worst < -HURWITZ_RTOL * max(1.0, float(np.max(np.abs(ev)))):
        return False, f"A - B1 D21^-1 C2 has a pole with real part {worst:.3g} (not Hurwitz)"
    return True, ""


def fi_problem(P: Plant, eps: float, gamma_fixed: float | None = None,
               objective: str = "gamma", x_floor: float = 1.0, r_max: float | None = None
               ) -> LMIProblem:
    """The full-information bounded-real LMI (module doc) in X (named ``Xfi``), W, L.

    The LMIs are named ``hinf_fi`` and ``hinf_fi_X`` (``X > 0``), both part of the
    certificate (:func:`ulmlpv.synthesis.chain.is_certificate`).

    Parameters
    ----------
    P : Plant
        Scaled plant, D22 = 0.
    eps : float
        Strictness margin of the H-inf LMI and of ``X > 0``.
    gamma_fixed : float, optional
        Fix gamma (the objective must then be ``"conditioning"``).
    objective : {"gamma", "conditioning"}
        ``"gamma"``: minimise gamma. ``"conditioning"`` (at ``gamma_fixed``): minimise
        ``tX + CONDITIONING_CTRL_WEIGHT * tK`` with ``x_floor I <= X <= tX I`` and
        ``||[W L]||_2 <= tK``, which bounds cond(X) and the law ``F = W X^-1``.
    x_floor : float
        Lower bound of X in the conditioning objective (coordinates in which the
        near-optimal X is ~I make 1 the natural value).
    r_max : float, optional
        Keep the poles of ``A + B2 F`` in the disk ``|s| < r_max`` (constraint
        ``disk_fi``, not part of the certificate: it shapes the law).

    Raises
    ------
    ValueError
        An objective that does not fit ``gamma_fixed``.
    """
    if (objective == "gamma") != (gamma_fixed is None) or objective not in ("gamma",
                                                                            "conditioning"):
        raise ValueError(f"objective {objective!r} with gamma_fixed={gamma_fixed!r}")
    n, nw, nu, nz, ny = P.dims
    prob = LMIProblem()
    prob.sym("Xfi", n)
    prob.full("W", nu, n)
    prob.full("L", nu, nw)
    gvar = ["g"] if gamma_fixed is None else []
    if gamma_fixed is None:
        prob.scalar("g")
    m = n + nw + nz

    def hinf(Xfi: Any, W: Any, L: Any, g: Any = None) -> FloatArray:
        X = Xfi
        g = gamma_fixed if g is None else g
        p11 = P.A @ X + X @ P.A.T + P.B2 @ W + transpose(P.B2 @ W)
        p21 = transpose(P.B1 + P.B2 @ L)
        p31 = P.C1 @ X + P.D12 @ W
        p32 = P.D11 + P.D12 @ L
        M = bblock([[p11, transpose(p21), transpose(p31)],
                    [p21, -scalar_eye(g, nw), transpose(p32)],
                    [p31, p32, -scalar_eye(g, nz)]])
        return -M - eps * np.eye(m)

    prob.add_lmi("hinf_fi", hinf, ["Xfi", "W", "L"] + gvar)
    In = np.eye(n)
    if objective == "gamma":
        prob.add_lmi("hinf_fi_X", lambda Xfi: Xfi - eps * In, ["Xfi"])
        prob.minimise(prob.selector("g"))
        return prob
    prob.scalar("tX")
    prob.scalar("tK")
    prob.add_lmi("hinf_fi_X", lambda Xfi: Xfi - x_floor * In, ["Xfi"])
    prob.add_lmi("X_t", lambda Xfi, tX: scalar_eye(tX, n) - Xfi, ["Xfi", "tX"])

    def law(W: Any, L: Any, tK: Any) -> FloatArray:
        Th = bblock([[W, L]])
        return bblock([[scalar_eye(tK, nu), Th], [transpose(Th), scalar_eye(tK, n + nw)]])

    prob.add_lmi("law_t", law, ["W", "L", "tK"])
    if r_max is not None:
        r = float(r_max)

        def disk(Xfi: Any, W: Any) -> FloatArray:
            F = P.A @ Xfi + P.B2 @ W
            return bblock([[r * Xfi, F], [transpose(F), r * Xfi]])

        prob.add_lmi("disk_fi", disk, ["Xfi", "W"])
    prob.minimise(prob.selector("tX") + CONDITIONING_CTRL_WEIGHT * prob.selector("tK"))
    return prob


def observer_controller(P: Plant, F: FloatArray, L: FloatArray) -> ControllerMatrices:
    """The estimator-based controller of the law ``u = F xh + L wh`` (module doc).

    Build it from the plant in coordinates as close to the original as possible (the
    pipeline uses the diagonally scaled one, exact in floating point): the estimator's
    cancellation of the error modes is then exact to the rounding of the data. Built in the
    normalised coordinates of the solve (a non-diagonal similarity), the rounding of that
    similarity moved the closed-loop DC gain of a squared near-integrating weight
    (random mixed-sensitivity seed 1: 5.024 against the law's 4.987, 0.7 %).

    Parameters
    ----------
    P : Plant
        The plant (D22 = 0; restore D22 afterwards), in the coordinates of ``F``.
    F : ndarray, shape (nu, n)
        State feedback of the law (``W X^-1`` of :func:`fi_problem`).
    L : ndarray, shape (nu, nw)
        Disturbance feedthrough of the law.

    Raises
    ------
    numpy.linalg.LinAlgError
        D21 singular.
    """
    Di = np.linalg.inv(P.D21)
    DiC = Di @ P.C2
    Ck = F - L @ DiC
    return ControllerMatrices(P.A - P.B1 @ DiC + P.B2 @ Ck, (P.B1 + P.B2 @ L) @ Di, Ck, L @ Di)


def law(X: FloatArray, W: FloatArray) -> FloatArray:
    """``F = W X^-1`` from the variables of :func:`fi_problem`.

    Parameters
    ----------
    X : ndarray, shape (n, n)
        Lyapunov matrix (symmetrised here).
    W : ndarray, shape (nu, n)
        ``F X``.

    Raises
    ------
    numpy.linalg.LinAlgError
        X singular.
    """
    return np.asarray(np.linalg.solve(0.5 * (X + X.T), W.T).T, dtype=np.float64)


def normalising_transform(X: FloatArray) -> FloatArray | None:
    """T with ``T^-1 X T^-T = I`` (eigenvalues floored at :data:`X_FLOOR_RTOL` of the
    largest): the coordinates in which the next solve starts from an X ~ I.

    Parameters
    ----------
    X : ndarray, shape (n, n)
        A Lyapunov matrix (symmetrised here).

    Returns
    -------
    ndarray, shape (n, n), or None
        None when X has no positive eigenvalue or is not finite.
    """
    if not np.all(np.isfinite(X)):
        return None
    w, V = np.linalg.eigh(0.5 * (X + X.T))
    if not w[-1] > 0:
        return None
    return V * np.sqrt(np.maximum(w, w[-1] * X_FLOOR_RTOL))[None, :]


def _conditioning_steps(g_opt: float, opts: Any, g_floor: float,
                        disks: list[float | None]) -> list[Step]:
    """The back-off steps of :func:`ulmlpv.synthesis.chain.fallback_steps`, each tried with
    every disk of ``disks`` in turn (same step name, ``r_max`` in its keywords), then one
    unbounded gamma minimisation (``"optimal"``); the bounded-Lyapunov step has no
    counterpart here.

    A disk is a separate step, not a retry inside one, because a solve can end
    ``almost_solved`` with LMIs that check out to 3e-12 and a closed loop 0.4 % above its
    gamma (random mixed-sensitivity seed 1, disk 1e3): another disk at the same back-off
    can verify where the next back-off would cost 1 %.
    """
    steps = [(name, {**kw, "r_max": r}) for name, kw in fallback_steps(g_opt, opts, g_floor)
             if kw["objective"] == "conditioning" for r in disks]
    return steps + [("optimal", {"objective": "gamma", "r_max": None})]


def _refine(P: Plant, X: FloatArray, g: float, opts: Any, timings: dict[str, float],
            info: dict[str, Any]) -> tuple[Plant, FloatArray, float, float]:
    """Re-solve gamma in the coordinates where the last gamma-optimal X is I
    (:func:`normalising_transform`) until a pass gains less than :data:`FI_MIN_GAIN`; a
    pass whose gamma is higher or whose LMIs do not check out is not kept.

    Returns the plant in the coordinates where the last kept X is I (floored), the
    transformation to them (``x = T x_new`` from the plant given), the lowest gamma and the
    floor of the back-off solves: half the smallest eigenvalue of that X in
    those coordinates, so that X itself (feasible at any higher gamma) satisfies
    ``X >= x_floor I`` with room. ``X >= I`` instead was infeasible in the diagonally
    scaled coordinates (the LMI bounds X above in the directions z observes).
    """
    Tc = np.eye(P.A.shape[0])
    for _ in range(max(1, opts.refine)):
        T = normalising_transform(X)
        if T is None:
            break
        Pn = similarity(P, T)
        p2, r2 = solve_recorded(partial(fi_problem, Pn, opts.eps), opts, timings, info,
                                "refine", "fi_refine", "full_information")
        if r2.x is None:
            break
        g2 = float(p2.values(r2.x)["g"])
        ok2, _ = certificate_ok(p2, r2.x, opts.lmi_tol, opts.eps)
        if not ok2 or g2 > g * (1 + REFINE_MIN_DECREASE):
            break
        gain = 1.0 - g2 / g
        P, X, g, Tc = Pn, p2.values(r2.x)["Xfi"], min(g, g2), Tc @ T
        if gain < FI_MIN_GAIN:
            break
    T = normalising_transform(X)
    if T is None:
        return P, Tc, g, 1.0
    Ti = np.linalg.inv(T)
    floor = 0.5 * float(np.linalg.eigvalsh(Ti @ (0.5 * (X + X.T)) @ Ti.T)[0])
    return similarity(P, T), Tc @ T, g, floor if floor > 0 else opts.eps


def synthesise_full_information(plant: Plant, opts: Any, timings: dict[str, float],
                                info: dict[str, Any]
                                ) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """The pipeline of this route on one plant with a recoverable disturbance.

    Stages: scale (:func:`ulmlpv.synthesis.chain.scale_plants`), minimise gamma on
    :func:`fi_problem`, scale z so that gamma ~ 1, re-solve in the coordinates where X ~ I
    (:func:`_refine`, ``opts.refine`` passes at most), then the chain of back-off steps with
    the conditioning objective (and the disks of :data:`FI_DISK_FACTORS`, dropped when it
    makes the step infeasible) (``gamma_backoff``, ``widened_backoff``,
    ``larger_backoff``; then minimal gamma), each step's controller
    (:func:`observer_controller`, unscaled, D22 restored) verified on the original plant
    (:func:`ulmlpv.synthesis.verify.check_closed_loop`) and its LMIs checked from their
    own functions.

    Parameters
    ----------
    plant : Plant
        The plant, original coordinates (D22 allowed); :func:`applicable` must hold.
    opts : SynthesisOptions
        Back-offs, margins, tolerances, ``refine``, ``max_gamma_ratio``.
    timings : dict
        Seconds per stage, updated in place.
    info : dict
        Gets ``solves``, ``scaling``, ``gamma_first``, ``gamma_projected`` and
        ``gamma_opt`` (both the full-information optimum), ``first_gamma_solve``.

    Returns
    -------
    (result, attempts)
        As :func:`ulmlpv.synthesis.chain.run_chain`; ``(None, [])`` when the first
        solve failed (``info["full_information_failed"]`` says why).
    """
    P0, sc, Ps = scale_plants([plant], opts, timings)
    info.setdefault("solves", [])
    info["scaling"] = {"state": sc.T.tolist(), "u": sc.Su.tolist(), "y": sc.Sy.tolist()}
    prob, r = solve_recorded(partial(fi_problem, Ps[0], opts.eps), opts, timings, info,
                             "gamma", "fi_gamma", "full_information")
    if r.x is None:
        info["full_information_failed"] = f"gamma solve: solver status {r.status}"
        return None, []
    v = prob.values(r.x)
    sc, Ps, g = scale_z(sc, P0, Ps, float(v["g"]), opts, info)
    # X of the first solve is in the units before the z scaling: only its shape is used
    P, Tc, g, x_floor = _refine(Ps[0], v["Xfi"], g, opts, timings, info)
    Tc_inv = np.linalg.inv(Tc)
    info["full_information_x_floor"] = x_floor
    info.update(gamma_projected=sc.unscale_gamma(g), gamma_opt=sc.unscale_gamma(g),
                first_gamma_solve="full_information")
    D22 = plant.D22

    ev = np.abs(np.linalg.eigvals(plant.A))
    fastest = float(np.max(ev)) if ev.size else 0.0
    disks: list[float | None] = [f * fastest for f in FI_DISK_FACTORS] if fastest > 0 else []

    def solve_one(name: str, kw: dict[str, Any], att: dict[str, Any]
                  ) -> tuple[LMIProblem, Any]:
        build = partial(fi_problem, P, opts.eps, kw.get("gamma_fixed"), kw["objective"],
                        x_floor, kw["r_max"])
        p, res = solve_recorded(build, opts, timings, info, "controller",
                                f"controller:{name}", "full_information", FI_RETRIES,
                                r_max=kw["r_max"])
        att.update(status=res.status, iterations=res.iterations, disk=kw["r_max"])
        return p, res

    def evaluate(name: str, kw: dict[str, Any], p: LMIProblem, x: FloatArray,
                 att: dict[str, Any]) -> tuple[bool, float, dict[str, Any]] | None:
        t0 = time.perf_counter()
        vals = p.values(x)
        lmi_ok, lmi_info = certificate_ok(p, x, opts.lmi_tol, opts.eps)
        att["lmi"] = {k: lmi_info[k] for k in ("worst_rel_margin", "worst_lmi")}
        att["conditioning"] = {"cond_M": 1.0, "cond_X": float(np.linalg.cond(vals["Xfi"]))}
        try:
            # the law back in the diagonally scaled coordinates (x_s = Tc x_n)
            K = observer_controller(Ps[0], law(vals["Xfi"], vals["W"]) @ Tc_inv, vals["L"])
            K0 = balance_controllers([sc.unscale_controller(K)])[0]
            Kd = d22_transform(K0, D22)
        except (NumericalError, np.linalg.LinAlgError) as exc:
            att["failed"] = f"controller: {exc}"
            add_time(timings, "verify", t0)
            return None
        gamma = sc.unscale_gamma(float(kw.get("gamma_fixed", vals.get("g", np.nan))))
        chk = check_closed_loop(plant, Kd, gamma, rtol=opts.verify_rtol)
        att["vertices"] = [chk.record()]
        att["controller_poles_max_modulus"] = Kd.max_pole_modulus()
        add_time(timings, "verify", t0)
        return lmi_ok and chk.ok, gamma, {"controllers": [Kd], "controllers0": [K0]}

    def diagnose(att: dict[str, Any]) -> str:
        c = (att.get("vertices") or [{}])[0]
        if c and not c.get("stable", True):
            return f"closed loop unstable (max Re pole {c['max_real_pole']:.3g})"
        if c and not c.get("norm_ok", True):
            return f"closed-loop norm {c['norm']:.6g} > gamma {c['gamma']:.6g}"
        lm = att.get("lmi", {})
        return f"LMI {lm.get('worst_lmi')} relative margin {lm.get('worst_rel_margin', 0):.3g}"

    steps = _conditioning_steps(g, opts, opts.gamma_atol / sc.cz, disks + [None])
    return run_chain(steps, solve_one, evaluate, diagnose, sc.unscale_gamma(g), opts)
