"""Closed-loop simulation of a controller on a truth plant.

Controllers follow :class:`ulmlpv.boundary.Controller`; the measurement vector a kernel
reads is laid out as :mod:`ulmlpv.boundary` defines (``M_*``).

Timing: at t_k = k h the controller sees the measurements, its command is saturated to
[-100, 100], passed through the actuation layer (:mod:`ulmlpv.simulation.actuation`: command
filter, coasting band, rate limits; a pass-through unless configured), held (ZOH) over
[t_k, t_k + h) and split into throttle (u > 0) and brake (u < 0) by the plant. Row k of the
log is the state at t_k and the pedal applied from t_k.

Paths
-----
* built-in :class:`~ulmlpv.vehicle.Vehicle`: one compiled loop (``_run_core``) over the
  plant kernel and the controller kernel (the package's kernels by number, so the loop is
  loaded from numba's disk cache in every process; another kernel through ``_run_core_any``,
  compiled in each process); sensor noise is pre-generated from ``seed``
  before the loop, so a result depends only on (plant, controller, profile, seed).
* any other plant (``reset``/``step``, see :mod:`ulmlpv.vehicle.interface`): a Python loop
  calling ``plant.step`` and the compiled controller kernel; the plant makes its own noise.

Divergence (non-finite state, v < -1 m/s or v > 1.5 v_max, non-finite command) stops the
run and is reported in the result (``diverged``, ``diverged_at``, ``divergence_signal``);
the remaining log rows are NaN. :meth:`SimResult.raise_if_diverged` turns it into a
:class:`~ulmlpv.errors.DivergenceError`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import prange

from ulmlpv.boundary import M_AM, M_AREF, M_EXTRA, M_GEAR, M_SHIFT, M_T, M_UPREV, M_VM, M_VREF, M_WE, PEDAL_LIMIT_PCT
from ulmlpv.errors import ConfigError, DivergenceError
from ulmlpv.jit import njit
from ulmlpv.simulation.actuation import actuation_params, actuation_step
from ulmlpv.simulation.actuation import initial_state as actuation_state
from ulmlpv.simulation.kernels import UNKNOWN, call_builtin, kernel_id
from ulmlpv.simulation.profiles import Profile
from ulmlpv.vehicle import kernel as K
from ulmlpv.vehicle.sensors import measure

BASE_COLUMNS = ("t", "v_ref", "v", "v_m", "e", "a_m", "u", "throttle", "brake", "gear", "engine_speed", "a",
                "u_cmd", "shift")
(C_T, C_VREF, C_V, C_VM, C_E, C_AM, C_U, C_THR, C_BRK, C_GEAR, C_WE, C_A, C_UCMD, C_SHIFT) = range(len(BASE_COLUMNS))
NB = len(BASE_COLUMNS)
_SIGNALS = {1: "state (non-finite)", 2: "v (out of range)", 3: "u (non-finite command)"}
DEFAULT_PLANT_DT = 1.0e-3


@dataclass
class SimResult:
    """Logs of one closed-loop run at controller rate.

    Attributes
    ----------
    data : dict[str, ndarray]
        Columns ``BASE_COLUMNS`` plus the controller's ``out_names``; shape (n,) each.
    diverged : bool
    diverged_at : float or None
        Plant time (s) at which divergence was detected.
    divergence_signal : str or None
    meta : dict
        profile, controller, seed, plant_dt, h, wall time.
    """

    data: dict
    diverged: bool = False
    diverged_at: float | None = None
    divergence_signal: str | None = None
    meta: dict = field(default_factory=dict)

    def __getitem__(self, key):
        return self.data[key]

    def to_frame(self):
        """The logs as a pandas DataFrame (pandas imported here)."""
        import pandas as pd

        return pd.DataFrame(self.data)

    def raise_if_diverged(self) -> SimResult:
        """This result, or a :class:`~ulmlpv.errors.DivergenceError` naming the profile, controller, time and signal."""
        if self.diverged:
            raise DivergenceError(
                f"simulation {self.meta.get('profile', '')!r} with {self.meta.get('controller', '')!r} "
                f"diverged at t = {self.diverged_at:.3f} s ({self.divergence_signal})",
                details={"t": self.diverged_at, "signal": self.divergence_signal},
            )
        return self


# ---------------------------------------------------------------------------- compiled core
def _loop(x, p, kid, kernel, cstate, cparams, dt, n_sub, n, t, vref, aref, extras, grade, wind, nz,
          n_out, v_lo, v_hi, log, aparams, astate):
    """Run n controller samples; returns (samples done, status code, plant time at stop).

    ``kernel`` None: the built-in kernel number ``kid`` (:mod:`ulmlpv.simulation.kernels`; numba
    prunes the other branch at compile time, so the cached loop's signature holds no dispatcher).
    """
    k_ext = extras.shape[1]
    meas = np.zeros(M_EXTRA + k_ext)
    out = np.zeros(n_out)
    po = np.zeros(K.N_OUT)
    u_prev = 0.0
    for k in range(n):
        K.plant_outputs(x, p, po)
        vm = measure(po[K.O_VM], p[K.P_SV_STD], nz[k, 0], p[K.P_SV_Q])
        am = measure(po[K.O_AM], p[K.P_SA_STD], nz[k, 1], p[K.P_SA_Q])
        meas[M_T] = t[k]
        meas[M_VREF] = vref[k]
        meas[M_AREF] = aref[k]
        meas[M_VM] = vm
        meas[M_AM] = am
        meas[M_GEAR] = po[K.O_GEAR]
        meas[M_WE] = po[K.O_WE]
        meas[M_UPREV] = u_prev
        meas[M_SHIFT] = po[K.O_SHIFT]
        for j in range(k_ext):
            meas[M_EXTRA + j] = extras[k, j]
        if kernel is None:
            call_builtin(kid, cstate, cparams, meas, out)
        else:
            kernel(cstate, cparams, meas, out)
        uc = out[0]
        if not math.isfinite(uc):
            return k, 3, po[K.O_T]
        u = actuation_step(astate, aparams, uc, dt * n_sub)
        log[k, C_T] = t[k]
        log[k, C_VREF] = vref[k]
        log[k, C_V] = po[K.O_V]
        log[k, C_VM] = vm
        log[k, C_E] = vref[k] - po[K.O_V]
        log[k, C_AM] = am
        log[k, C_U] = u
        log[k, C_THR] = u if u > 0.0 else 0.0
        log[k, C_BRK] = -u if u < 0.0 else 0.0
        log[k, C_GEAR] = po[K.O_GEAR]
        log[k, C_WE] = po[K.O_WE]
        log[k, C_A] = po[K.O_A]
        log[k, C_UCMD] = min(max(uc, -PEDAL_LIMIT_PCT), PEDAL_LIMIT_PCT)
        log[k, C_SHIFT] = po[K.O_SHIFT]
        for j in range(1, n_out):
            log[k, NB + j - 1] = out[j]
        for _ in range(n_sub):
            K.plant_step(x, p, u, dt, grade[k], wind[k])
        code = K.state_is_sane(x, v_lo, v_hi)
        if code != 0:
            return k + 1, code, x[K.X_T]
        u_prev = u
    return n, 0, x[K.X_T]


#: The loop for the package's kernels (cached on disk, one signature in every process) and
#: the loop for any other compiled kernel (typed by that kernel, so compiled in each process).
#: Both release the GIL, so runs on several threads of one process share the cores.
_run_core = njit(cache=True, nogil=True)(_loop)
_run_core_any = njit(nogil=True)(_loop)


@njit(cache=True, parallel=True, nogil=True)
def _run_batch_parallel(X, p, kid, CS, cparams, dt, n_sub, NS, T, VREF, AREF, EXTRAS, GRADE, WIND, NZ,
                        n_out, v_lo, v_hi, LOGS, RES, aparams, AST):
    for i in prange(X.shape[0]):
        nd, code, tt = _run_core(X[i], p, kid, None, CS[i], cparams, dt, n_sub, NS[i], T[i], VREF[i], AREF[i],
                                 EXTRAS[i], GRADE[i], WIND[i], NZ[i], n_out, v_lo, v_hi, LOGS[i], aparams,
                                 AST[i])
        RES[i, 0] = nd
        RES[i, 1] = code
        RES[i, 2] = tt


# ---------------------------------------------------------------------------- preparation
def _call_compiled(fn, *args):
    """Call a cached njit loop, healing numba's on-disk index if it is damaged.

    An index left truncated (a process that died or raced while writing it) fails to load
    with UnpicklingError or EOFError; an index written by an older version of this module,
    whose loops took the kernel as an argument, may hold signatures that refer to kernels
    that do not exist in this process (ReferenceError "underlying object has vanished"
    while saving). The index is only a cache: empty it and compile again.

    Parameters
    ----------
    fn : numba dispatcher
        ``_run_core`` or ``_run_batch_parallel`` (anything with ``_cache.flush()``).
    *args
        Its arguments.
    """
    try:
        return fn(*args)
    except Exception as exc:
        # pickle's UnpicklingError matched by name: the package imports no pickle module (tested)
        if not isinstance(exc, (ReferenceError, EOFError)) and type(exc).__name__ != "UnpicklingError":
            raise
        fn._cache.flush()
        return fn(*args)


def _check_controller(ctrl, dt):
    for attr in ("name", "h", "kernel", "params", "out_names", "initial_state", "reference_extras"):
        if not hasattr(ctrl, attr):
            raise ConfigError(f"controller {type(ctrl).__name__} lacks {attr!r} (see ulmlpv.boundary.Controller)")
    h = float(ctrl.h)
    if not (1.0e-3 - 1e-12 <= h <= 1.0e-2 + 1e-12):
        raise ConfigError(f"controller {ctrl.name!r}: sample time h = {h} s outside 1 ms .. 10 ms (1 kHz .. 100 Hz)")
    ratio = h / dt
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-6:
        raise ConfigError(f"controller sample time {h} s is not a whole multiple of the plant step {dt} s")
    return h, n_sub


def _signal(value, n, name):
    if value is None:
        return np.zeros(n)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be a finite scalar or an array of {n} controller samples")
    return np.ascontiguousarray(arr)


def _prepare(plant, ctrl, profile: Profile, seed, dt, grade, wind, v0):
    if not isinstance(profile, Profile):
        raise ConfigError("profile must be a ulmlpv.simulation.profiles.Profile")
    if not (isinstance(dt, (int, float)) and dt > 0):
        raise ConfigError(f"plant step must be positive, got {dt}")
    h, n_sub = _check_controller(ctrl, dt)
    prof = profile if abs(profile.dt - h) < 1e-12 else profile.resample(h)
    n = len(prof.t)
    extras = np.asarray(ctrl.reference_extras(prof), dtype=float)
    if extras.ndim == 1 and extras.size == 0:
        extras = np.zeros((n, 0))
    if extras.ndim != 2 or extras.shape[0] != n:
        raise ConfigError(f"controller {ctrl.name!r}: reference_extras must have shape ({n}, k), got {extras.shape}")
    if grade is None:
        grade = prof.grade if prof.grade is not None else getattr(plant, "grade", 0.0)
    if wind is None:
        wind = getattr(plant, "wind", 0.0)
    rng = np.random.default_rng(seed)
    nz = rng.standard_normal((n, 2))
    v0 = float(prof.v[0]) if v0 is None else float(v0)
    cs = np.ascontiguousarray(np.asarray(ctrl.initial_state(v0), dtype=float)).copy()
    return dict(h=h, n_sub=n_sub, prof=prof, n=n, extras=np.ascontiguousarray(extras),
                grade=_signal(grade, n, "grade"), wind=_signal(wind, n, "wind"), nz=nz, v0=v0, cs=cs,
                cparams=np.ascontiguousarray(np.asarray(ctrl.params, dtype=float)),
                n_out=1 + len(ctrl.out_names))


def _columns(ctrl):
    names = BASE_COLUMNS + tuple(ctrl.out_names)
    if len(set(names)) != len(names):
        raise ConfigError(f"controller {ctrl.name!r}: out_names {ctrl.out_names} repeat a base column name")
    return names


def _result(log, names, nd, code, t_stop, meta):
    data = {c: np.ascontiguousarray(log[:, j]) for j, c in enumerate(names)}
    if code != 0:
        return SimResult(data, True, float(t_stop), _SIGNALS.get(int(code), "unknown"), meta)
    return SimResult(data, False, None, None, meta)


def _is_builtin(plant) -> bool:
    return hasattr(plant, "kernel_data") and hasattr(plant, "p") and len(plant.p) == K.NP


def _v_limits(plant, prof):
    vmax = getattr(plant, "v_max", None)
    if vmax is None:
        vmax = max(float(np.max(prof.v)), 10.0)
    return -1.0, 1.5 * float(vmax)


# ---------------------------------------------------------------------------- public
def _aparams(actuation):
    p = actuation_params(False) if actuation is None else np.asarray(actuation, dtype=float)
    return np.ascontiguousarray(p)


def simulate(plant, controller, profile: Profile, seed: int = 0, dt: float = DEFAULT_PLANT_DT,
             grade=None, wind=None, v0: float | None = None, force_python: bool = False,
             actuation=None) -> SimResult:
    """Run ``controller`` on ``plant`` along ``profile``.

    Parameters
    ----------
    plant : Vehicle or TruthPlant
        Built-in vehicle (compiled path) or any object with reset/step (Python path).
    controller : Controller
        See the module docstring.
    profile : Profile
        Reference; resampled at the controller's h if needed.
    seed : int
        Sensor-noise seed (compiled path).
    dt : float
        Plant step, s (default 1 ms); h must be a whole multiple of it.
    grade, wind : float or ndarray (n_ctrl,), optional
        Road grade (rise/run) and head wind (m/s) per controller sample; default the
        profile's grade / the vehicle's attributes.
    v0 : float, optional
        Initial speed (default v_ref(0)).
    force_python : bool
        Use the Python loop even for the built-in vehicle (noise then from its own RNG).
    actuation : ndarray, optional
        Actuation-layer parameters (:func:`ulmlpv.simulation.actuation.actuation_params`);
        None passes the saturated command through.
    """
    names = _columns(controller)
    s = _prepare(plant, controller, profile, seed, dt, grade, wind, v0)
    prof, n = s["prof"], s["n"]
    log = np.full((n, len(names)), np.nan)
    v_lo, v_hi = _v_limits(plant, prof)
    meta = dict(profile=prof.name, controller=controller.name, seed=seed, plant_dt=dt, h=s["h"])
    t0 = time.perf_counter()
    if _is_builtin(plant) and not force_python:
        x, p = plant.kernel_data()
        K.plant_reset(x, p, s["v0"], float(s["grade"][0]))
        kid = kernel_id(controller.kernel)
        loop, kernel = (_run_core, None) if kid != UNKNOWN else (_run_core_any, controller.kernel)
        nd, code, t_stop = _call_compiled(loop, x, p, kid, kernel, s["cs"], s["cparams"], float(dt),
                                          s["n_sub"], n, prof.t, prof.v, prof.a, s["extras"], s["grade"], s["wind"],
                                          s["nz"], s["n_out"], v_lo, v_hi, log, _aparams(actuation),
                                          actuation_state())
    else:
        nd, code, t_stop = _run_python(plant, controller, s, float(dt), v_lo, v_hi, log, _aparams(actuation))
    meta["wall_s"] = time.perf_counter() - t0
    return _result(log, names, nd, code, t_stop, meta)


def _run_python(plant, ctrl, s, dt, v_lo, v_hi, log, aparams):
    """Python loop for plants without a kernel (same timing and logging as _run_core)."""
    prof, n, n_sub, extras = s["prof"], s["n"], s["n_sub"], s["extras"]
    if hasattr(plant, "grade"):
        plant.grade = float(s["grade"][0])
    m = plant.reset(s["v0"])
    cs, cp = s["cs"], s["cparams"]
    meas = np.zeros(M_EXTRA + extras.shape[1])
    out = np.zeros(s["n_out"])
    u_prev = 0.0
    t_plant = 0.0
    v_m, a_m, gear, we = (s["v0"], 0.0, 0.0, 0.0) if m is None else (m.v, m.a, m.gear, m.engine_speed)
    shift = 0.0 if m is None else float(getattr(m, "shift_in_progress", 0.0))
    ast = actuation_state()
    v_true = s["v0"] if m is None else getattr(m, "v_true", m.v)
    a_true = 0.0 if m is None else getattr(m, "a_true", m.a)
    for k in range(n):
        meas[M_T], meas[M_VREF], meas[M_AREF] = prof.t[k], prof.v[k], prof.a[k]
        meas[M_VM], meas[M_AM], meas[M_GEAR], meas[M_WE] = v_m, a_m, gear, we
        meas[M_UPREV], meas[M_SHIFT] = u_prev, shift
        meas[M_EXTRA:] = extras[k]
        ctrl.kernel(cs, cp, meas, out)
        if not math.isfinite(out[0]):
            return k, 3, t_plant
        u = float(actuation_step(ast, aparams, float(out[0]), ctrl.h))
        log[k, :NB] = (prof.t[k], prof.v[k], v_true, v_m, prof.v[k] - v_true, a_m, u, max(u, 0.0), max(-u, 0.0),
                       gear, we, a_true, min(max(float(out[0]), -PEDAL_LIMIT_PCT), PEDAL_LIMIT_PCT), shift)
        log[k, NB:] = out[1:]
        if hasattr(plant, "grade"):
            plant.grade = float(s["grade"][k])
        if hasattr(plant, "wind"):
            plant.wind = float(s["wind"][k])
        for _ in range(n_sub):
            m = plant.step(u, dt)
            t_plant += dt
        v_m, a_m, gear, we = float(m.v), float(m.a), float(m.gear), float(m.engine_speed)
        shift = float(getattr(m, "shift_in_progress", 0.0))
        v_true = float(getattr(m, "v_true", m.v))
        a_true = float(getattr(m, "a_true", m.a))
        if not (math.isfinite(v_true) and math.isfinite(v_m) and math.isfinite(a_m) and math.isfinite(we)):
            return k + 1, 1, t_plant
        if v_true < v_lo or v_true > v_hi:
            return k + 1, 2, t_plant
        u_prev = u
    return n, 0, t_plant


def simulate_batch(plant, controller, profiles, seeds=None, dt: float = DEFAULT_PLANT_DT,
                   parallel: bool = False, grade=None, wind=None, actuation=None) -> list[SimResult]:
    """Run many profiles (with one seed each, default 0, 1, 2, ...).

    ``parallel=True`` runs the compiled loop under ``numba.prange`` across the cores
    (built-in vehicle and the package's own kernels only); otherwise the runs go one after the other. Results are
    identical either way.

    Parameters
    ----------
    plant : Vehicle or TruthPlant
        The truth plant (the parallel loop needs the built-in vehicle).
    controller : Controller
        :class:`ulmlpv.boundary.Controller`, shared by every run.
    profiles : sequence of Profile
        References, each resampled at the controller's h if needed.
    seeds : sequence of int, optional
        Sensor-noise seed per profile (default 0, 1, 2, ...).
    dt : float
        Plant step, s.
    parallel : bool
        Use the ``numba.prange`` loop (built-in vehicle only).
    grade, wind : float or ndarray, optional
        As in :func:`simulate`.
    actuation : ndarray, optional
        Actuation-layer parameters, as in :func:`simulate`.
    """
    profiles = list(profiles)
    seeds = list(range(len(profiles))) if seeds is None else list(seeds)
    if len(seeds) != len(profiles):
        raise ConfigError(f"simulate_batch: {len(profiles)} profiles but {len(seeds)} seeds")
    kid = kernel_id(controller.kernel)
    if not (parallel and _is_builtin(plant) and kid != UNKNOWN):
        return [simulate(plant, controller, pr, sd, dt, grade, wind, actuation=actuation)
                for pr, sd in zip(profiles, seeds)]
    names = _columns(controller)
    preps = [_prepare(plant, controller, pr, sd, dt, grade, wind, None) for pr, sd in zip(profiles, seeds)]
    nr = len(preps)
    nmax = max(s["n"] for s in preps)
    kx = preps[0]["extras"].shape[1]
    x0, p = plant.kernel_data()
    X = np.zeros((nr, K.NX))
    CS = np.zeros((nr, len(preps[0]["cs"])))
    NS = np.zeros(nr, dtype=np.int64)
    T = np.zeros((nr, nmax))
    VREF = np.zeros((nr, nmax))
    AREF = np.zeros((nr, nmax))
    EXTRAS = np.zeros((nr, nmax, kx))
    GRADE = np.zeros((nr, nmax))
    WIND = np.zeros((nr, nmax))
    NZ = np.zeros((nr, nmax, 2))
    vhi = 0.0
    for i, s in enumerate(preps):
        n = s["n"]
        K.plant_reset(X[i], p, s["v0"], float(s["grade"][0]))
        CS[i] = s["cs"]
        NS[i] = n
        T[i, :n], VREF[i, :n], AREF[i, :n] = s["prof"].t, s["prof"].v, s["prof"].a
        EXTRAS[i, :n], GRADE[i, :n], WIND[i, :n], NZ[i, :n] = s["extras"], s["grade"], s["wind"], s["nz"]
        vhi = max(vhi, _v_limits(plant, s["prof"])[1])
    LOGS = np.full((nr, nmax, len(names)), np.nan)
    RES = np.zeros((nr, 3))
    t0 = time.perf_counter()
    _call_compiled(_run_batch_parallel, X, p, kid, CS, preps[0]["cparams"], float(dt),
                   preps[0]["n_sub"], NS, T, VREF, AREF, EXTRAS, GRADE, WIND, NZ, preps[0]["n_out"], -1.0, vhi, LOGS,
                   RES, _aparams(actuation), np.stack([actuation_state() for _ in preps]))
    wall = time.perf_counter() - t0
    out = []
    for i, s in enumerate(preps):
        meta = dict(profile=s["prof"].name, controller=controller.name, seed=seeds[i], plant_dt=dt, h=s["h"],
                    wall_s=wall / nr)
        out.append(_result(LOGS[i, :s["n"]], names, int(RES[i, 0]), int(RES[i, 1]), RES[i, 2], meta))
    return out
