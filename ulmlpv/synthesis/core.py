"""The synthesis pipeline shared by the LTI and the polytopic entry points.

Stages (timings and figures of each go to ``info``):

1. **scale** the plant(s) (:mod:`.scaling`), drop D22 (restored at the end, see
   :func:`.reconstruct.d22_transform`);
2. **gamma**: minimise gamma on the projected LMIs (X, Y, gamma only). On badly scaled
   plants the gamma-optimal Lyapunov pair runs off to infinity in some directions (the
   infimum is not attained), the interior-point iterates stall and the gamma returned is
   several per cent high (SP Example 2.11: 1.418 against 1.3659).
3. **refine**, on the projected LMIs: solve the bounded problem ``min t, X <= tI, Y <= tI``
   at a gamma slightly above the estimate, move to the state coordinates in which that X
   and Y are equal and diagonal (``T^-1 X T^-T = T^T Y T = Sigma``, the "balanced"
   coordinates of the Lyapunov pair), and minimise gamma again there. Keep the lower of
   the values whose LMIs check out; stop when a pass gains less than 1e-5.
   **With a pole region** the projected optimum is only a lower bound (the region couples
   the controller variables); gamma is then minimised once on the full LMIs, in the
   balanced coordinates, where it no longer stalls: on the vehicle designs this one solve
   lands within 0.05 % of what two full-LMI refinement passes reached, at a quarter of
   the cost (``info["solves"]`` records the ``form`` of every solve).
4. **controller**, a fallback chain, first step that verifies wins (``info["step"]``):
   ``"backoff"``: full LMIs at ``gamma_backoff * gamma_opt`` minimising the conditioning
   objective of :func:`.formulation.full_problem`, with the scale-free coupling target
   ``eig(X Y) >= c**2`` of :func:`_coupling_target` (half the margin that gamma allows;
   ``info["verification"]["margin"]``). Without it the pair sat on ``eig(X Y) = 1`` at
   0.3 % back-off and the controller poles reached 1e7-1e10 rad/s;
   ``"widened_backoff"``: the same at ``widened_backoff * gamma_opt`` (only when that
   lies between the two back-offs: the default starts at 0.3 % and widens on failure);
   ``"larger_backoff"``: the same at ``larger_backoff * gamma_opt``;
   ``"bounded_lyapunov"``: minimise gamma with ``X, Y <= lyap_bound I`` and bounded
   controller variables;
   ``"optimal"``: minimise gamma on the full LMIs, no bounds; accepted only if it verifies.
5. **verify** (:mod:`.verify`): LMI eigenvalues at the point, closed-loop stability and
   H-inf norm at every vertex (and on the grid, for a polytope), pole region.
6. **cross-check** (:mod:`.riccati`): SB10AD's Riccati optimum of every vertex, started in
   a subprocess before stage 2 and collected here, gives an independent lower bound
   (``info["gamma_lower_bound"]``). For one plant without a pole region the LMI optimum
   must equal it: a gap above ``gap_rtol`` raises a :class:`GammaGapWarning` and sets
   ``info["gamma_gap"]``; for a polytope or a region the ratio is reported only (the
   quadratic Lyapunov function and the region make the LMI optimum legitimately higher).

Input is checked before any solve: NaN/Inf anywhere, no disturbance (nw = 0) or no
performance output (nz = 0) are a :class:`~ulmlpv.errors.UsageError`. An optimum of 0
(a closed loop that can be made exactly zero) is handled with the absolute floor
``gamma_atol``: the back-off targets ``max(b gamma_opt, gamma_atol)``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ulmlpv.errors import InfeasibleError, NumericalError, UsageError, VerificationError
from ulmlpv.synthesis import riccati
from ulmlpv.synthesis.formulation import PoleRegion, full_problem, projected_problem
from ulmlpv.synthesis.plant import Plant
from ulmlpv.synthesis.reconstruct import balance_controllers, d22_transform, reconstruct, split_mn
from ulmlpv.synthesis.scaling import Scaling, compute_scaling, identity_scaling
from ulmlpv.synthesis.solve import solve
from ulmlpv.synthesis.verify import check_closed_loop

__all__ = ["SynthesisOptions", "synthesise", "check_common", "check_finite",
           "GammaExcessWarning", "GammaGapWarning"]


class GammaExcessWarning(UserWarning):
    """The controller that verified certifies a gamma well above the LMI optimum."""


class GammaGapWarning(UserWarning):
    """The LMI optimum is above an independent (Riccati) optimum of the same problem."""


@dataclass
class SynthesisOptions:
    """Options of :func:`ulmlpv.synthesis.hinfsyn` and ``hinfsyn_polytopic``.

    Parameters
    ----------
    gamma_backoff : float
        The controller is computed at ``gamma_backoff * gamma_opt`` with a conditioning
        objective. Larger values give better-conditioned, slower controllers; the returned
        ``gamma`` is this backed-off level (the certified bound).
    widened_backoff : float
        Back-off of the second step, used when ``gamma_backoff < widened_backoff <
        larger_backoff``.
    larger_backoff : float
        Back-off of the third step of the fallback chain.
    lyap_bound : float
        ``X, Y <= lyap_bound I`` (and ``||Theta|| <= lyap_bound**1.5``) in the
        ``"bounded_lyapunov"`` step, in the scaled, balanced coordinates.
    alpha_min, r_max, zeta_min : float, optional
        Closed-loop pole region (see :class:`.formulation.PoleRegion`), rad/s.
    eps : float
        Strictness margin on every LMI (scaled coordinates).
    scale : bool
        State/input/output scaling of the plant before the LMIs.
    refine : int
        Passes of stage 3 (re-solve gamma on the projected LMIs in the Lyapunov-balanced
        coordinates); 0 skips.
    ctrl_weight : float
        Weight of the controller-variable bound in the conditioning objective.
    margin_weight : float
        Weight of the coupling margin ``[[X, I], [I, Y]] >= d I`` in the conditioning
        objective (see :func:`.formulation.full_problem`); used only when the scale-free
        coupling target below cannot be computed.
    margin_fraction : float
        The conditioning solves require ``eig(X Y) >= c**2`` with
        ``c = 1 + margin_fraction * (c_max - 1)``, ``c_max`` the largest level allowed at
        that gamma with ``X, Y <= margin_bound * t_ref`` (``t_ref``: smallest bound on the
        Lyapunov pair at that gamma); see :func:`._coupling_target`. 0 disables.
    margin_bound : float
        See ``margin_fraction``.
    tolerances : dict
        Clarabel settings (see :data:`.solve.DEFAULT_TOLERANCES`).
    backend : {"clarabel", "cvxpy"}
    verify_rtol : float
        A closed loop passes if its H-inf norm is ``<= gamma (1 + verify_rtol)``.
    lmi_tol : float
        An LMI ``F >= 0`` passes if ``min eig(F) >= -lmi_tol * max(1, ||F||)``.
    raise_on_failure : bool
        Raise :class:`VerificationError` when no step of the chain verifies (else return
        the last attempt with ``info["verified"] = False``).
    max_gamma_ratio : float
        A step whose certified gamma exceeds ``max_gamma_ratio * gamma_opt`` is not
        accepted (the chain goes on; a bounded Lyapunov pair once "verified" a gamma 1735x
        the optimum). A winning gamma above ``larger_backoff * gamma_opt`` (by 1 %) is
        accepted with a :class:`GammaExcessWarning` and ``info["gamma_excess"]``.
    gamma_atol : float
        Absolute floor of the certified level (units of the w -> z gain): the back-off
        steps target ``max(b * gamma_opt, gamma_atol)`` and a step is accepted if its
        gamma is below ``max(max_gamma_ratio * gamma_opt, larger_backoff * gamma_atol)``.
        Without it an optimum of 0 (found as ~1e-8 by the solver) made every relative
        rule refuse a verified controller.
    cross_check : bool or None
        Compute SB10AD's Riccati optimum of each vertex (slycot, in a subprocess) as an
        independent lower bound on gamma; skipped when slycot is not installed
        (``info["riccati"]["reason"]``). None (default): for one plant only; SB10AD hung
        until its timeout on the vehicle vertex plants, holding a core the LMI solves
        needed, and for a polytope the bound is only reported.
    cross_check_timeout : float
        Seconds after which the SB10AD subprocess is abandoned.
    gap_rtol : float
        One plant, no pole region: warn when ``gamma_opt > (1 + gap_rtol) * gamma_riccati``.
    """

    gamma_backoff: float = 1.003
    widened_backoff: float = 1.01
    larger_backoff: float = 1.05
    lyap_bound: float = 1e6
    alpha_min: float | None = None
    r_max: float | None = None
    zeta_min: float | None = None
    eps: float = 1e-8
    scale: bool = True
    refine: int = 2
    ctrl_weight: float = 1e-3
    margin_weight: float = 1000.0
    margin_fraction: float = 0.5
    margin_bound: float = 10.0
    tolerances: dict = field(default_factory=dict)
    backend: str = "clarabel"
    verify_rtol: float = 1e-3
    lmi_tol: float = 1e-7
    raise_on_failure: bool = True
    max_gamma_ratio: float = 2.0
    gamma_atol: float = 1e-4
    cross_check: bool | None = None
    cross_check_timeout: float = 20.0
    gap_rtol: float = 0.01

    @classmethod
    def from_kwargs(cls, kw: dict) -> SynthesisOptions:
        known = set(cls.__dataclass_fields__)
        bad = sorted(set(kw) - known)
        if bad:
            raise UsageError(f"unknown synthesis option(s): {', '.join(bad)}",
                             hint=f"known options: {', '.join(sorted(known))}")
        o = cls(**kw)
        if o.gamma_backoff < 1.0 or o.larger_backoff < o.gamma_backoff:
            raise UsageError("need 1 <= gamma_backoff <= larger_backoff")
        return o

    @property
    def region(self) -> PoleRegion:
        return PoleRegion(self.alpha_min, self.r_max, self.zeta_min)


_COMMON = ("B2", "C2", "D12", "D21", "D22")
_FILTER_HINT = {
    "B2": "put an input filter in front of the plant (ulmlpv.synthesis.add_input_filter)",
    "D12": "put an input filter in front of the plant (ulmlpv.synthesis.add_input_filter)",
    "C2": "put an output (measurement) filter after the plant",
    "D21": "put an output (measurement) filter after the plant",
    "D22": "put an input filter in front of the plant (it moves D22 into C2)",
}


def check_common(plants: list[Plant], rtol: float = 1e-10) -> None:
    """Refuse vertices that differ in B2, C2, D12, D21 or D22 (UsageError)."""
    dims = plants[0].dims
    for i, p in enumerate(plants):
        if p.dims != dims:
            raise UsageError(f"vertex {i} has dimensions (n, nw, nu, nz, ny) = {p.dims}, "
                             f"vertex 0 has {dims}")
    for name in _COMMON:
        ref = getattr(plants[0], name)
        scale = max(1.0, float(np.max(np.abs(ref))) if ref.size else 1.0)
        for i, p in enumerate(plants[1:], start=1):
            diff = float(np.max(np.abs(getattr(p, name) - ref))) if ref.size else 0.0
            if diff > rtol * scale:
                raise UsageError(
                    f"vertex plants differ in {name} (vertex {i} vs vertex 0, max difference "
                    f"{diff:.3g}); the polytopic LMIs with one controller per vertex need "
                    f"{', '.join(_COMMON)} independent of the parameters",
                    hint=_FILTER_HINT[name])


def check_finite(plants: list[Plant]) -> None:
    """Refuse NaN/Inf in any block and empty performance channels (UsageError), before any
    solve: a NaN made the solver report "no solution", which is a different diagnosis."""
    for i, p in enumerate(plants):
        for name in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22"):
            M = getattr(p, name)
            bad = ~np.isfinite(M)
            if np.any(bad):
                r, c = (int(k) for k in np.argwhere(bad)[0])
                where = f" of vertex {i}" if len(plants) > 1 else ""
                raise UsageError(f"plant block {name}{where} has a non-finite entry "
                                 f"({M[r, c]}) at ({r}, {c}); {int(bad.sum())} in all",
                                 hint="check the model data (a division by zero, an "
                                 "unset parameter)")
    n, nw, nu, nz, ny = plants[0].dims
    if nw == 0 or nz == 0:
        what = "no disturbance input w (nw = 0)" if nw == 0 else \
            "no performance output z (nz = 0)"
        raise UsageError(f"the plant has {what}: the closed-loop w -> z map is empty, its "
                         f"H-infinity norm is 0 for any stabilising controller, so there is "
                         f"nothing to optimise", hint="check nmeas/ncon against the plant's "
                         "outputs/inputs; for stabilisation alone use a pole-placement or "
                         "H2 design")


def _similarity(P: Plant, T: np.ndarray) -> Plant:
    Ti = np.linalg.inv(T)
    return P.replace(A=Ti @ P.A @ T, B1=Ti @ P.B1, B2=Ti @ P.B2, C1=P.C1 @ T, C2=P.C2 @ T)


def _xy_balance(X, Y):
    """T with ``T^-1 X T^-T = T^T Y T = diag(sigma)``; None if X or Y is not PD."""
    try:
        Lx = np.linalg.cholesky(0.5 * (X + X.T))
        Ly = np.linalg.cholesky(0.5 * (Y + Y.T))
    except np.linalg.LinAlgError:
        return None, None
    U, s, Vt = np.linalg.svd(Ly.T @ Lx)
    T = (Lx @ Vt.T) / np.sqrt(s)[None, :]
    if not np.all(np.isfinite(T)) or np.linalg.cond(T) > 1e12:
        return None, None
    return T, s


#: LMIs of the certificate: H-inf at each vertex, coupling, pole region. The others
#: (bounds, conditioning targets and margins) only shape which certificate is returned.
def _is_certificate(name: str) -> bool:
    return name == "coupling" or name.startswith(("hinf", "decay[", "disk[", "sector["))


def _lmis_ok(prob, x, tol, eps: float = 0.0) -> tuple[bool, dict]:
    """Check the certificate's LMIs at ``x`` from their own functions (not the solver's
    slacks). When the problem carries a stronger coupling requirement in place of the
    plain ``[[X, I], [I, Y]] > 0`` (margin ``d`` or target ``c``), the plain one is
    evaluated here; bounds and conditioning constraints are reported, not required."""
    eigs = prob.lmi_eigs(x)
    if "coupling" not in eigs and "X" in prob.variables and prob.variables["X"].shape[0] > 0:
        v = prob.values(x)
        n = v["X"].shape[0]
        F = np.block([[v["X"], np.eye(n)], [np.eye(n), v["Y"]]]) - eps * np.eye(2 * n)
        ev = np.linalg.eigvalsh(0.5 * (F + F.T))
        eigs["coupling"] = {"min_eig": float(ev[0]),
                            "rel_margin": float(ev[0] / max(1.0, float(np.max(np.abs(ev)))))}
    cert = {k: e for k, e in eigs.items() if _is_certificate(k)}
    worst_name = min(cert, key=lambda k: cert[k]["rel_margin"]) if cert else None
    worst = cert[worst_name]["rel_margin"] if cert else 0.0
    return worst >= -tol, {"worst_rel_margin": worst, "worst_lmi": worst_name, "lmis": eigs}


def _timed_solve(prob, opts, timings, key):
    r = solve(prob, backend=opts.backend, tolerances=opts.tolerances)
    if r.x is None and r.status in ("NumericalError", "InsufficientProgress"):
        # one retry with stronger static regularisation of the KKT system
        tol = dict(opts.tolerances)
        tol.setdefault("static_regularization_constant", 1e-7)
        r2 = solve(prob, backend=opts.backend, tolerances=tol)
        r2.solve_time += r.solve_time
        r2.setup_time += r.setup_time
        r2.extra["retried_after"] = r.status
        r = r2
    timings.setdefault(key + "_solver", 0.0)
    timings[key + "_solver"] += r.solve_time
    timings.setdefault(key + "_setup", 0.0)
    timings[key + "_setup"] += r.setup_time
    return r


def synthesise(plants: list[Plant], opts: SynthesisOptions, grid=None) -> dict:
    """Run the pipeline on vertex plants (unscaled, possibly D22 != 0).

    Parameters
    ----------
    plants : list of Plant
        One (LTI) or more (polytope vertices) generalised plants.
    opts : SynthesisOptions
    grid : callable, optional
        ``grid(controllers0, controller_transform) -> dict`` extra verification (the
        polytopic entry point passes the interior grid check); must return a dict with
        ``ok``.

    Returns
    -------
    dict with ``gamma``, ``controllers`` (list of Controller, original coordinates, D22
    restored), ``controllers0`` (before the D22 transformation; the ones to interpolate),
    ``info``.
    """
    check_finite(plants)
    check_common(plants)
    on = opts.cross_check if opts.cross_check is not None else len(plants) == 1
    job = riccati.start(plants, timeout=opts.cross_check_timeout) if on else None
    try:
        return _synthesise(plants, opts, grid, job)
    except (InfeasibleError, VerificationError) as exc:
        if job is not None:  # the independent optimum belongs beside the failure
            exc.details["riccati"] = riccati.collect(job)
        raise
    finally:
        riccati.cancel(job)  # never leave the subprocess behind


def _synthesise(plants, opts, grid, ric_job) -> dict:
    """:func:`synthesise` after the input checks, with the SB10AD job running."""
    t_start = time.perf_counter()
    timings: dict = {}
    D22 = plants[0].D22.copy()
    P0 = [p.replace(D22=np.zeros_like(p.D22)) for p in plants]
    region = opts.region
    t0 = time.perf_counter()
    sc = compute_scaling(P0) if opts.scale else identity_scaling(P0[0])
    Ps = [sc.apply(p) for p in P0]
    timings["scaling"] = time.perf_counter() - t0
    info: dict = {"n_vertices": len(plants), "dims": dict(zip(("n", "nw", "nu", "nz", "ny"),
                                                              plants[0].dims)),
                  "scaling": {"state": sc.T.tolist(), "u": sc.Su.tolist(), "y": sc.Sy.tolist()},
                  "solves": []}

    # -- stage 2: gamma on the projected LMIs (no controller variables) -------------------
    r1 = None
    for bound in (None, 1e4, 1e6):
        # a bound makes the problem compact when the unbounded one stalls (singular plants)
        t0 = time.perf_counter()
        prob1 = projected_problem(Ps, eps=opts.eps, lyap_bound=bound)
        timings["build"] = timings.get("build", 0.0) + time.perf_counter() - t0
        r1 = _timed_solve(prob1, opts, timings, "gamma")
        info["solves"].append({"stage": "gamma", "form": "projected", "lyap_bound": bound,
                               "status": r1.status,
                               "iterations": r1.iterations, "seconds": r1.solve_time})
        if r1.x is not None:
            break
    if r1.x is None:
        raise InfeasibleError(f"the H-infinity LMIs have no solution (solver status "
                              f"{r1.status})", hint="check stabilisability/detectability of "
                              "the plant and, for a polytope, that one quadratic Lyapunov "
                              "function can exist",
                              details={"status": r1.status, "info": info})
    g_opt = prob1.values(r1.x)["g"]
    info["gamma_first"] = sc.unscale_gamma(g_opt)
    if opts.scale and g_opt > 0:
        # one common factor on z so that gamma ~ 1: the -gamma I blocks then have the size
        # of the identity in the coupling LMI (a gamma of 1e3 made the margin invisible)
        cz = float(2.0 ** np.round(np.log2(max(sc.unscale_gamma(g_opt), opts.gamma_atol))))
        sc = Scaling(sc.T, sc.Su, sc.Sy, cz)
        Ps = [sc.apply(p) for p in P0]
        g_opt = info["gamma_first"] / cz
        info["scaling"]["z"] = cz
    Tcoord = np.eye(Ps[0].A.shape[0])

    # -- stage 3: refine in Lyapunov-balanced coordinates (projected LMIs: cheap) ---------
    Ps, Tcoord, g_opt = _refine(Ps, Tcoord, g_opt, opts, timings, info)
    g_proj = g_opt
    info["gamma_projected"] = sc.unscale_gamma(g_proj)

    # -- stage 3b: with a pole region, gamma on the full LMIs, in those coordinates -------
    if region.active:
        info["first_gamma_solve"] = "full"
        rf = None
        for bound in (None, 1e4, 1e6):
            t0 = time.perf_counter()
            pf = full_problem(Ps, eps=opts.eps, region=region, lyap_bound=bound)
            timings["build"] += time.perf_counter() - t0
            rf = _timed_solve(pf, opts, timings, "gamma_region")
            info["solves"].append({"stage": "gamma_region", "form": "full", "lyap_bound": bound,
                                   "status": rf.status, "iterations": rf.iterations,
                                   "seconds": rf.solve_time})
            if rf.x is not None:
                break
        if rf.x is None:
            raise InfeasibleError(
                f"the H-infinity LMIs have a solution (gamma {info['gamma_projected']:.6g}) but "
                f"not with the pole region {region} (solver status {rf.status})",
                hint="relax the pole region (max_modulus, min_decay, min_damping)",
                details={"status": rf.status, "info": info})
        g_opt = max(float(pf.values(rf.x)["g"]), g_opt)
    else:
        info["first_gamma_solve"] = "projected"
    info["gamma_opt"] = sc.unscale_gamma(g_opt)

    # -- stage 4: controller, fallback chain ----------------------------------------------
    g_floor = opts.gamma_atol / sc.cz  # scaled absolute floor (optimum 0)
    steps = [("backoff", dict(gamma_fixed=max(g_opt * opts.gamma_backoff, g_floor),
                              objective="conditioning"))]
    if opts.gamma_backoff < opts.widened_backoff < opts.larger_backoff:
        steps.append(("widened_backoff", dict(gamma_fixed=max(g_opt * opts.widened_backoff,
                                                              g_floor),
                                              objective="conditioning")))
    steps += [("larger_backoff", dict(gamma_fixed=max(g_opt * opts.larger_backoff, g_floor),
                                      objective="conditioning")),
             ("bounded_lyapunov", dict(objective="gamma", lyap_bound=opts.lyap_bound,
                                       ctrl_bound=opts.lyap_bound ** 1.5)),
             ("optimal", dict(objective="gamma"))]
    attempts = []
    result = None
    for name, kw in steps:
        att = {"step": name}
        attempts.append(att)
        extra = {}
        if kw["objective"] == "conditioning" and opts.margin_fraction > 0:
            # the projected margin ignores the pole region; with one, measure it at the same
            # relative back-off above the region-free optimum (at the region's own level it
            # asked for more than the region allows: NumericalError, one full solve lost)
            g_m = kw["gamma_fixed"] * (g_proj / g_opt if region.active else 1.0)
            c_req, att["margin"] = _coupling_target(Ps, g_m, opts, region, timings, info)
            if c_req is not None:
                extra["coupling_min"] = c_req
        for extra_kw in ([extra, {}] if extra else [{}]):
            # with the coupling target first; if that solve fails, the weighted margin
            t0 = time.perf_counter()
            prob = full_problem(Ps, eps=opts.eps, region=region, ctrl_weight=opts.ctrl_weight,
                                margin_weight=(opts.margin_weight
                                               if kw["objective"] == "conditioning" else 0.0),
                                **kw, **extra_kw)
            timings["build"] += time.perf_counter() - t0
            r = _timed_solve(prob, opts, timings, "controller")
            att.update(status=r.status, iterations=r.iterations,
                       coupling_target_used=bool(extra_kw))
            info["solves"].append({"stage": f"controller:{name}", "form": "full",
                                   "status": r.status,
                                   "iterations": r.iterations, "seconds": r.solve_time,
                                   "coupling_min": extra_kw.get("coupling_min")})
            if r.x is not None:
                break
        if r.x is None:
            att["failed"] = f"solver status {r.status}"
            continue
        t0 = time.perf_counter()
        vals = prob.values(r.x)
        g_s = kw.get("gamma_fixed", vals.get("g"))
        lmi_ok, lmi_info = _lmis_ok(prob, r.x, opts.lmi_tol, opts.eps)
        att["lmi"] = {k: lmi_info[k] for k in ("worst_rel_margin", "worst_lmi")}
        try:
            M, N, cinfo = split_mn(vals["X"], vals["Y"])
            att["conditioning"] = cinfo
            Ks = [reconstruct(Ps[i], vals["X"], vals["Y"], vals[f"Ah{i}"], vals[f"Bh{i}"],
                              vals[f"Ch{i}"], vals[f"Dh{i}"], M, N) for i in range(len(Ps))]
        except (NumericalError, np.linalg.LinAlgError) as exc:
            att["failed"] = f"reconstruction: {exc}"
            timings["verify"] = timings.get("verify", 0.0) + time.perf_counter() - t0
            continue
        Ks = balance_controllers([sc.unscale_controller(k) for k in Ks])
        try:
            Kd = [d22_transform(k, D22) for k in Ks]
        except NumericalError as exc:
            att["failed"] = f"D22 transformation: {exc}"
            continue
        gamma = sc.unscale_gamma(g_s)
        vchecks = [check_closed_loop(plants[i], Kd[i], gamma, rtol=opts.verify_rtol,
                                     region=region) for i in range(len(plants))]
        att["vertices"] = vchecks
        ok = lmi_ok and all(c["ok"] for c in vchecks)
        if ok and grid is not None:
            gres = grid(Ks, lambda k: d22_transform(k, D22), gamma)
            att["grid"] = gres
            ok = gres["ok"]
        timings["verify"] = timings.get("verify", 0.0) + time.perf_counter() - t0
        g_ref = sc.unscale_gamma(g_opt)
        att["gamma_ratio"] = gamma / g_ref if g_ref > 0 else np.inf
        if ok and not (att["gamma_ratio"] <= opts.max_gamma_ratio
                       or gamma <= opts.larger_backoff * opts.gamma_atol):
            ok = False
            att["rejected"] = (f"certified gamma {gamma:.6g} is {att['gamma_ratio']:.3g} x "
                               f"gamma_opt {g_ref:.6g} (> max_gamma_ratio "
                               f"{opts.max_gamma_ratio:g})")
        att["verified"] = bool(ok)
        att["gamma"] = gamma
        att["controller_poles_max_modulus"] = float(max(
            (np.max(np.abs(np.linalg.eigvals(k.A))) if k.A.size else 0.0) for k in Kd))
        result = {"gamma": gamma, "controllers": Kd, "controllers0": Ks, "step": name,
                  "verified": bool(ok), "attempt": att}
        if ok:
            break
        att["failed"] = att.get("rejected") or _diagnose(att)

    timings["total"] = time.perf_counter() - t_start
    solver_total = sum(v for k, v in timings.items() if k.endswith("_solver"))
    timings["solver_total"] = solver_total
    timings["overhead_ratio"] = timings["total"] / solver_total if solver_total > 0 else np.nan
    info.update(timings=timings, attempts=attempts,
                coordinates_cond=float(np.linalg.cond(Tcoord)) if Tcoord.size else 1.0)
    if result is None or not result["verified"]:
        diag = "; ".join(f"{a['step']}: {a.get('failed', 'not verified')}" for a in attempts)
        if result is None or opts.raise_on_failure:
            raise VerificationError(f"no step of the controller chain passed verification "
                                    f"({diag})", details={"info": info})
    ratio = result["attempt"].get("gamma_ratio", np.nan)
    info["gamma_ratio"] = ratio
    if result["verified"] and ratio > opts.larger_backoff * 1.01 and \
            result["gamma"] > opts.larger_backoff * opts.gamma_atol:
        info["gamma_excess"] = (f"step {result['step']!r} certifies gamma "
                                f"{result['gamma']:.6g} = {ratio:.3g} x gamma_opt "
                                f"{info['gamma_opt']:.6g}; the back-off steps failed "
                                f"({'; '.join(a.get('failed', '') for a in attempts[:-1])})")
        warnings.warn(info["gamma_excess"], GammaExcessWarning, stacklevel=3)
    info.update(step=result["step"], verified=result["verified"], gamma=result["gamma"],
                verification=result["attempt"])
    if ric_job is not None:
        _cross_check(riccati.collect(ric_job), info, opts, region)
    result["info"] = info
    return result


def _refine(Ps, Tcoord, g_opt, opts, timings, info):
    """Stage 3: ``opts.refine`` passes of (bounded solve at ``1.02 g``, move to the
    coordinates where that X and Y are equal and diagonal, re-solve gamma), all on the
    projected LMIs. Stops when a pass gains less than 1e-5 (relative): below any
    back-off, so it cannot change the certified result. Returns ``(Ps, Tcoord, g_opt)``;
    the balanced coordinates are kept whatever gamma came out (they suit the controller
    stage)."""
    n = Ps[0].A.shape[0]
    for _ in range(opts.refine if n > 0 else 0):
        t0 = time.perf_counter()
        pb = projected_problem(Ps, eps=opts.eps, gamma_fixed=g_opt * 1.02)
        timings["build"] += time.perf_counter() - t0
        rb = _timed_solve(pb, opts, timings, "refine")
        info["solves"].append({"stage": "refine_bounded", "form": "projected", "status": rb.status,
                               "iterations": rb.iterations, "seconds": rb.solve_time})
        if rb.x is None:
            break
        v = pb.values(rb.x)
        T, sig = _xy_balance(v["X"], v["Y"])
        if T is None:
            break
        Pb = [_similarity(p, T) for p in Ps]
        t0 = time.perf_counter()
        p2 = projected_problem(Pb, eps=opts.eps)
        timings["build"] += time.perf_counter() - t0
        r2 = _timed_solve(p2, opts, timings, "refine")
        info["solves"].append({"stage": "refine_gamma", "form": "projected", "status": r2.status,
                               "iterations": r2.iterations, "seconds": r2.solve_time})
        Ps, Tcoord = Pb, Tcoord @ T
        info["balanced_sigma"] = [float(s) for s in sig]
        if r2.x is None:
            break
        g2 = p2.values(r2.x)["g"]
        ok2, _ = _lmis_ok(p2, r2.x, opts.lmi_tol, opts.eps)
        if not (ok2 and g2 < g_opt * (1 - 1e-6)):
            break
        gain = 1.0 - g2 / g_opt
        g_opt = g2
        if gain < 1e-5:
            break
    return Ps, Tcoord, g_opt


def _coupling_target(Ps, g, opts, region, timings, info):
    """Coupling level ``c`` to impose on the conditioning solve at gamma ``g``.

    Two small solves on the projected LMIs (no controller variables): the smallest
    ``t`` with ``X, Y <= t I`` at ``g``, then the largest ``c`` with
    ``[[X, c I], [c I, Y]] >= 0`` (``eig(X Y) >= c**2``) and ``X, Y <= margin_bound * t I``.
    ``c`` is invariant under every scaling the pipeline applies (state, u, y, z), so
    "a fraction of the margin this gamma allows" is a scale-free requirement, where a
    fixed weight on an additive margin was not (it traded against ``tr``-like terms whose
    size changes with the z scaling and stopped acting at small back-off). Returns
    ``(c_req, report)``; ``c_req`` is None when either solve fails or ``c_max <= 1``
    (then the weighted margin of :func:`.formulation.full_problem` is used instead).
    """
    rep: dict = {}
    # projected LMIs even with a pole region: the H-inf part sets the margin, they are 4-10x
    # cheaper than the full ones, and if the region makes c_req infeasible the caller falls
    # back to the weighted margin
    pt = projected_problem(Ps, eps=opts.eps, gamma_fixed=g)
    rt = _timed_solve(pt, opts, timings, "margin")
    rep["ref_status"] = rt.status
    info["solves"].append({"stage": "margin_ref", "form": "projected", "status": rt.status,
                           "iterations": rt.iterations})
    if rt.x is None:
        return None, rep
    v = pt.values(rt.x)
    t_ref = float(v["t"])
    L = opts.margin_bound * t_ref
    pm = projected_problem(Ps, eps=opts.eps, gamma_fixed=g, objective="margin", lyap_bound=L)
    rm = _timed_solve(pm, opts, timings, "margin")
    info["solves"].append({"stage": "margin", "form": "projected", "status": rm.status,
                           "iterations": rm.iterations})
    rep.update(status=rm.status, t_ref=t_ref)
    if rm.x is None:
        return None, rep
    c_max = float(pm.values(rm.x)["c"])
    rep["c_max"] = c_max
    if not c_max > 1.0:
        return None, rep
    c_req = 1.0 + opts.margin_fraction * (c_max - 1.0)
    rep["c_req"] = c_req
    return c_req, rep


def _cross_check(ric: dict, info: dict, opts, region) -> None:
    """Put the Riccati lower bound beside the LMI figures; warn on a gap that must not be."""
    info["riccati"] = ric
    lb = ric.get("lower_bound")
    if lb is None or not lb > 0:
        return
    info["gamma_lower_bound"] = lb
    info["gamma_opt_vs_lower_bound"] = info["gamma_opt"] / lb
    info["gamma_vs_lower_bound"] = info["gamma"] / lb
    exact = info["n_vertices"] == 1 and not region.active
    if exact and info["gamma_opt"] > (1.0 + opts.gap_rtol) * lb and \
            info["gamma_opt"] > opts.gamma_atol:
        info["gamma_gap"] = (f"the LMI optimum {info['gamma_opt']:.6g} is "
                             f"{info['gamma_opt'] / lb:.4g} x the Riccati optimum {lb:.6g} "
                             f"(SB10AD) of the same problem: the LMI stage stalled on this "
                             f"realisation; the controller is verified at {info['gamma']:.6g}, "
                             f"but a better one exists")
        warnings.warn(info["gamma_gap"], GammaGapWarning, stacklevel=3)


def _diagnose(att: dict) -> str:
    """Short text naming the first check that failed, with its figures."""
    lm = att.get("lmi", {})
    if lm and lm.get("worst_rel_margin", 0) < 0:
        msg = f"LMI {lm['worst_lmi']} min eigenvalue {lm['worst_rel_margin']:.3g} (relative)"
    else:
        msg = ""
    for i, c in enumerate(att.get("vertices", [])):
        if not c["ok"]:
            if not c["stable"]:
                return f"vertex {i}: closed loop unstable (max Re pole {c['max_real_pole']:.3g})"
            if not c["norm_ok"]:
                return f"vertex {i}: closed-loop norm {c['norm']:.6g} > gamma {c['gamma']:.6g}"
            return f"vertex {i}: pole region violated {c.get('region')}"
    g = att.get("grid")
    if g is not None and not g["ok"]:
        return g.get("diagnosis", "grid check failed")
    return msg or "unknown"
