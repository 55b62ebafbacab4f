"""Identification of the nominal model's characteristics on the truth plant (a test bench).

Procedure (every run starts from ``plant_reset`` at the test speed, flat road, no wind):

1. **Throttle map, chassis dyno.** For each speed v on ``v_grid`` and pedal u on
   ``u_grid`` the roller holds the car at v (the speed state is reset to v after every
   plant step; engine, converter, gearbox, wheels and tyre slip evolve freely) while u is
   held for ``settle_s``; the net longitudinal force the car would accelerate with,
   F_net = m dv/dt, is averaged over the last ``average_s``. The nominal model needs
   F_t(u, v) = F_net + R_nom(v): the force its own eq. 10 balances against its own
   resistance R_nom (aero drag, plus rolling resistance if ``include_rolling``). So F_t
   contains all the road load the nominal leaves out; F_t(0, v) < 0 is the coast force.
   The gear is whatever the shift schedule selects at (u, v) from a fresh start.
2. **Brake map.** Same bench, pedal -u_b at the speeds ``brake_speeds``:
   F_b(u_b) = mean over speeds of F_net(-u_b, v) - F_net(0, v) (the brake's own part).
3. **Monotone clean-up.** F_t is made non-decreasing in u and F_b non-increasing
   (running max/min) so that the pedal inverse is unique; the largest correction is
   recorded in ``meta["monotone_fix_N"]``.
4. **Actuator time constant (step tests).** At ``step_speed`` on the bench, a throttle
   step ``throttle_step`` and a brake step ``brake_step``; each T is the time from the
   step to 63.2 % of the force change (the best single-lag fit through dead time and
   lag). The nominal T is their mean; both are kept in ``meta``.

The bench reads only what a real one measures (force at the roller for the held
speed, time); mass and drag coefficients are the nominal's own (known) data.

**Any plant.** The same procedure (grids, maps, clean-up, step tests) runs on every
plant; only the roller differs. The built-in vehicle has a compiled one that holds the
speed (:class:`KernelBench`); any other :class:`~ulmlpv.vehicle.interface.TruthPlant` is
restarted by ``reset(v)`` at each test speed and measured by its own ``a``
(:class:`~ulmlpv.vehicle.bench.PlantBench`), which lets the speed drift during a test, so
there the step tests come first and set a short hold, ``settle_s = clip(10 T_max, 0.3, 4)``
s, and each row is re-gridded from the mean speed of its windows. A plant's mass is its
``mass`` attribute (or ``nominal.mass_kg``); its drag ``cd_area`` (m^2), else fitted to the
coast-down row (:func:`~ulmlpv.vehicle.bench.fit_drag`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from ulmlpv.errors import ConfigError
from ulmlpv.jit import njit
from ulmlpv.vehicle import kernel as K
from ulmlpv.vehicle.bench import PlantBench, fit_drag, plant_mass
from ulmlpv.vehicle.nominal import NominalModel
from ulmlpv.vehicle.units import G_STD


@njit(cache=True)
def dyno_run(x, p, u, v_hold, dt, force):
    """Run the plant on a speed-holding roller: pedal u[k] for step k; force[k] = m dv/dt.

    Parameters
    ----------
    x : ndarray
        Plant state (:mod:`ulmlpv.vehicle.kernel` layout), updated in place.
    p : ndarray
        Plant parameters.
    u : ndarray
        Signed pedal per plant step, %.
    v_hold : float
        Speed the roller holds, m/s.
    dt : float
        Plant step, s.
    force : ndarray
        Output, same length as ``u``: the net longitudinal force of each step, N.
    """
    for k in range(len(u)):
        K.plant_step(x, p, u[k], dt, 0.0, 0.0)
        force[k] = p[K.P_MASS] * x[K.X_A]
        x[K.X_V] = v_hold
        x[K.X_HELD] = 0.0


@njit(cache=True, parallel=True)
def _map(p, v_grid, pedals, n_steps, n_avg, dt, out):
    """out[i, j] = settled F_net at pedal pedals[i], speed v_grid[j]: every point from its own reset,
    with its own state and buffers, so the points run on numba's threads and give the same numbers
    on any number of them."""
    nv = len(v_grid)
    for q in prange(nv * len(pedals)):
        i, j = q // nv, q % nv
        x = np.zeros(K.NX)
        u = np.full(n_steps, pedals[i])
        f = np.empty(n_steps)
        K.plant_reset(x, p, v_grid[j], 0.0)
        dyno_run(x, p, u, v_grid[j], dt, f)
        out[i, j] = np.mean(f[n_steps - n_avg:])

#: The bench's plant step (s) for a plant without a communication step of its own.
BENCH_DT = 1e-3


def _bench_force(vehicle, v, u_seq, dt):
    x, p = vehicle.kernel_data()
    K.plant_reset(x, p, float(v), 0.0)
    f = np.empty(len(u_seq))
    dyno_run(x, p, np.ascontiguousarray(u_seq, dtype=float), float(v), dt, f)
    return f


def _time_constant(f, k_step, dt, settle_avg, what="pedal", min_change=1e-6):
    f0 = np.mean(f[k_step - settle_avg:k_step])
    f1 = np.mean(f[-settle_avg:])
    if abs(f1 - f0) < min_change:
        raise ConfigError(f"identification step test: the {what} step did not change the force",
                          hint="step(u, dt) must respond to the signed pedal u (> 0 throttle, < 0 brake)")
    frac = (f[k_step:] - f0) / (f1 - f0)
    hit = np.flatnonzero(frac >= 1.0 - math.exp(-1.0))
    return float((hit[0] + 1) * dt) if len(hit) else float("nan")


def steady_state_map(vehicle, v_grid, pedals, settle_s=4.0, average_s=1.0, dt=1e-3, threads: int = 1) -> np.ndarray:
    """Settled bench force F_net (N), shape (len(pedals), len(v_grid)); pedal signed (%).

    Parameters
    ----------
    vehicle : Vehicle
        The built-in vehicle (its kernel data are used).
    v_grid : array_like
        Roller speeds, m/s.
    pedals : array_like
        Signed pedals, %.
    settle_s : float
        Time each point is held, s.
    average_s : float
        Final part of it averaged, s.
    dt : float
        Plant step, s.
    threads : int
        numba threads the points run on (the numbers do not depend on it); restored afterwards.
    """
    n_steps = int(round(settle_s / dt))
    n_avg = max(1, int(round(average_s / dt)))
    if n_avg >= n_steps:
        raise ConfigError("identification: average_s must be shorter than settle_s")
    out = np.zeros((len(pedals), len(v_grid)))
    _, p = vehicle.kernel_data()
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        _map(p, np.ascontiguousarray(v_grid, float), np.ascontiguousarray(pedals, float), n_steps, n_avg, dt, out)
    finally:
        numba.set_num_threads(before)
    return out


class KernelBench:
    """The bench of the built-in :class:`~ulmlpv.vehicle.Vehicle`: a compiled roller that holds the speed."""

    def __init__(self, vehicle, dt: float = 1e-3, progress=None, threads: int = 1):
        self.vehicle, self.dt, self.progress, self.threads = vehicle, float(dt), progress, int(threads)
        self.done, self.total = 0, 0

    def force_map(self, v_grid, pedals, settle_s: float, average_s: float) -> np.ndarray:
        """Settled force map of :func:`steady_state_map`, shape (len(pedals), len(v_grid)), N.

        Parameters
        ----------
        v_grid : array_like
            Roller speeds, m/s.
        pedals : array_like
            Signed pedals, %.
        settle_s : float
            Time each point is held, s.
        average_s : float
            Final part of it averaged, s.
        """
        out = steady_state_map(self.vehicle, v_grid, pedals, settle_s, average_s, self.dt, self.threads)
        self.done += len(v_grid) * len(pedals)
        if self.progress is not None:
            self.progress(self.done, self.total)
        return out

    def step_trace(self, v0: float, u_seq) -> np.ndarray:
        """Force trace m a (N) of a pedal sequence on the roller held at ``v0``.

        Parameters
        ----------
        v0 : float
            Roller speed, m/s.
        u_seq : array_like
            Signed pedal (%) for each plant step.
        """
        return _bench_force(self.vehicle, v0, u_seq, self.dt)


def _step_tests(bench, step_speed, throttle_step, brake_step, window_s, average_s, dt, min_change):
    """T of a throttle and a brake step (s, 63.2 % of the force change), each held window_s before and after.

    A step that changes the settled force by less than ``min_change`` (N) is refused: the
    pedal does not act (a speed drift alone must not pass for a response).
    """
    n = int(round(window_s / dt))
    avg = max(1, int(round(average_s / dt)))
    out = []
    for what, (lo, hi) in (("throttle", throttle_step), ("brake", (-brake_step[0], -brake_step[1]))):
        u_seq = np.r_[np.full(n, float(lo)), np.full(n, float(hi))]
        out.append(_time_constant(bench.step_trace(step_speed, u_seq), n, dt, avg, what, min_change))
    return out


def _is_builtin(plant) -> bool:
    return hasattr(plant, "kernel_data") and hasattr(plant, "cfg")


def identify_nominal(vehicle, v_grid=None, u_grid=None, u_b_grid=None, brake_speeds=(10.0, 20.0),
                     settle_s: float | None = None, average_s: float | None = None, dt: float = BENCH_DT,
                     include_rolling: bool = False, step_speed: float = 15.0,
                     throttle_step=(15.0, 30.0), brake_step=(0.0, 30.0), mass: float | None = None,
                     progress=None, threads: int = 1, map_points=None) -> NominalModel:
    """Identify a :class:`NominalModel` on any plant by the one bench procedure (module docstring).

    The built-in :class:`~ulmlpv.vehicle.Vehicle` runs on its compiled speed-holding roller
    (:class:`KernelBench`); any other :class:`~ulmlpv.vehicle.interface.TruthPlant` on
    :class:`~ulmlpv.vehicle.bench.PlantBench` (``reset(v)`` as the roller). For a plant the
    step tests run first and set the settle time: ``settle_s = clip(10 T_max, 0.3, 4)`` s,
    ``average_s = settle_s / 3``, so a fast actuator identifies in a fraction of the time.

    Parameters
    ----------
    vehicle : Vehicle or TruthPlant
    v_grid : array_like, optional
        Bench speeds, m/s (default 0..8 m/s by 1, 8..14 by 1.5, then by 2.5 up to
        min(40, 0.8 v_max)).
    u_grid, u_b_grid : array_like, optional
        Throttle / brake pedal grids, % (default 0..100 in 5 % / 10 % steps).
    brake_speeds : sequence of float
        Speeds of the brake map, m/s.
    settle_s, average_s : float, optional
        Hold time per point and averaging window, s (default 4 and 1 on the built-in
        roller, from the measured lag on a plant).
    dt : float
        Plant step, s.
    include_rolling : bool
        Put crr m g into the nominal resistance (default False: aero only, as the paper).
        Built-in vehicle only (a plant's rolling resistance stays in F_t).
    step_speed, throttle_step, brake_step
        Step tests for T (m/s; (from, to) pedal in %).
    mass : float, optional
        Nominal mass, kg (default the vehicle's total mass, or a plant's ``mass``).
    progress : callable(done, total) or None
        Called as the map points complete.
    threads : int
        The built-in roller's map points on this many numba threads (same numbers on any).
    map_points : callable, optional
        A plant's map points elsewhere: ``map_points(points, n_steps, n_avg, mass, dt)`` with
        ``points`` a list of (v0, u) returns their (F_net, v_bar, plant steps) in order, as
        :meth:`~ulmlpv.vehicle.bench.PlantBench.point` would on this plant (each from its own
        ``reset``: on other instances of it, in parallel). None: one after another, here.

    Raises
    ------
    ConfigError
        naming what the plant lacks (mass, a speed-setting reset, a measurement field,
        a pedal that moves the force).
    """
    builtin = _is_builtin(vehicle)
    v_max = float(getattr(vehicle, "v_max", None) or 50.0)
    v_top = min(40.0, 0.8 * v_max)
    if v_grid is None:  # dense where converter slip and low gears bend the map
        v_grid = np.r_[np.arange(0.0, 8.0, 1.0), np.arange(8.0, 14.0, 1.5), np.arange(14.0, v_top + 1e-9, 2.5)]
    v_grid = np.asarray(v_grid, float)
    u_grid = np.linspace(0.0, 100.0, 21) if u_grid is None else np.asarray(u_grid, float)
    u_b_grid = np.linspace(0.0, 100.0, 11) if u_b_grid is None else np.asarray(u_b_grid, float)
    bs = np.asarray(brake_speeds, float)
    step_speed = min(float(step_speed), 0.5 * v_max)
    m = (vehicle.mass if mass is None else float(mass)) if builtin else plant_mass(vehicle, mass)
    steps = (step_speed, throttle_step, brake_step)
    min_change = 5e-3 * m * G_STD  # N: a step that moves the force less than 0.5 % of the weight did nothing
    if builtin:
        bench = KernelBench(vehicle, dt, progress, threads)
        settle_s = 4.0 if settle_s is None else float(settle_s)
        average_s = 1.0 if average_s is None else float(average_s)
        T_thr, T_brk = _step_tests(bench, *steps, settle_s, average_s, dt, min_change)
    else:
        bench = PlantBench(vehicle, m, dt, progress, map_points)
        T_thr, T_brk = _step_tests(bench, *steps, 1.0, 0.2, dt, min_change)
        if not (math.isfinite(T_thr) and math.isfinite(T_brk)):  # a slow actuator: the long window
            T_thr, T_brk = _step_tests(bench, *steps, 4.0, 1.0, dt, min_change)
        if settle_s is None:
            settle_s = float(np.clip(10.0 * max(T_thr, T_brk), 0.3, 4.0)) if math.isfinite(T_thr + T_brk) else 4.0
        average_s = settle_s / 3.0 if average_s is None else float(average_s)
    if not (math.isfinite(T_thr) and math.isfinite(T_brk)):
        raise ConfigError("identification step test did not settle; lengthen settle_s")
    bench.total = len(v_grid) * len(u_grid) + len(bs) * len(u_b_grid)
    f_thr = bench.force_map(v_grid, u_grid, settle_s, average_s)
    f_brk = bench.force_map(bs, -u_b_grid, settle_s, average_s)
    if builtin:
        cfg = vehicle.cfg
        rho, cd, area = cfg["aero"]["rho_air"], cfg["aero"]["c_d"], cfg["aero"]["area_m2"]
        crr = float(cfg["rolling"]["crr0"]) if include_rolling else 0.0
        drag = {"source": "vehicle data"}
    else:
        crr = 0.0
        cd_area = getattr(vehicle, "cd_area", None)
        rho = float(getattr(vehicle, "rho_air", 1.2))
        if isinstance(cd_area, (int, float)) and cd_area > 0:
            cd, area, drag = float(cd_area), 1.0, {"source": "plant.cd_area"}
        else:  # fitted from the coast-down row (c_d A carried as c_d with A = 1 m^2)
            fast = v_grid >= 5.0
            k, drag = fit_drag(v_grid[fast], f_thr[0, fast])
            if k < 1e-4:  # no quadratic part seen (too few or too low speeds): a token drag, F_t keeps the rest
                drag["floored_to_N_s2_per_m2"] = k = 1e-4
            cd, area = 2.0 * k / rho, 1.0
            drag["source"] = "fitted to the coast-down row (speeds >= 5 m/s)"
    proto = NominalModel(m, rho, cd, area, 1.0, np.array([0.0, 100.0]), np.array([0.0, 1.0]),
                         np.zeros((2, 2)), np.array([0.0, 100.0]), np.zeros(2), crr)
    F_t = f_thr + proto.resistance(v_grid)[None, :]
    F_t_mono = np.maximum.accumulate(F_t, axis=0)
    F_b = np.mean(f_brk - f_brk[0:1, :], axis=1)
    F_b[0] = 0.0
    F_b_mono = np.minimum.accumulate(F_b)
    if float(np.ptp(F_t_mono[:, -1])) < 1e-3 * m or float(-F_b_mono[-1]) < 1e-3 * m:
        what = "throttle" if float(np.ptp(F_t_mono[:, -1])) < 1e-3 * m else "brake"
        raise ConfigError(f"identification of {getattr(vehicle, 'name', type(vehicle).__name__)}: the {what} pedal "
                          "does not change the force on the bench",
                          hint="step(u, dt) must respond to the signed pedal u (> 0 throttle, < 0 brake)")
    # a strictly monotone table keeps the inverse unique (1 mN per grid step)
    F_t_mono = F_t_mono + 1e-3 * np.arange(len(u_grid))[:, None]
    F_b_mono = F_b_mono - 1e-3 * np.arange(len(u_b_grid))
    meta = {
        "procedure": "chassis-dyno steady state + step tests (ulmlpv.vehicle.identification)",
        "bench": "compiled roller (speed held)" if builtin else "reset/step (speed re-set by reset, re-gridded)",
        "vehicle": getattr(vehicle, "name", type(vehicle).__module__ + ":" + type(vehicle).__name__),
        "settle_s": settle_s, "average_s": average_s, "dt": dt,
        "brake_speeds": bs.tolist(), "brake_speed_spread_N": float(np.max(np.ptp(f_brk - f_brk[0:1], axis=1))),
        "T_throttle": T_thr, "T_brake": T_brk, "include_rolling": include_rolling, "drag": drag,
        "monotone_fix_N": float(max(np.max(F_t_mono - F_t), np.max(F_b - F_b_mono))),
        "step_speed": step_speed, "throttle_step": list(throttle_step), "brake_step": list(brake_step),
        "test_points": bench.total,
    }
    if not builtin:
        meta["plant_steps"] = bench.steps
    return NominalModel(m, rho, cd, area, 0.5 * (T_thr + T_brk), u_grid, v_grid, F_t_mono, u_b_grid, F_b_mono,
                        crr, G_STD, meta)


@njit(cache=True)
def _open_loop(x, p, u, dt, grade, wind, rec):
    out = np.zeros(K.N_OUT)
    for k in range(len(u)):
        K.plant_step(x, p, u[k], dt, grade, wind)
        K.plant_outputs(x, p, out)
        rec[k, 0] = out[K.O_T]
        rec[k, 1] = out[K.O_V]
        rec[k, 2] = out[K.O_A]
        rec[k, 3] = out[K.O_GEAR]
        rec[k, 4] = out[K.O_POS]
        rec[k, 5] = out[K.O_WE]
        rec[k, 6] = out[K.O_AM]
        rec[k, 7] = out[K.O_VM]
        rec[k, 8] = out[K.O_NSHIFT]


def run_open_loop(vehicle, u, duration: float, v0: float = 0.0, dt: float = 1e-3, grade: float = 0.0,
                  wind: float = 0.0) -> dict:
    """Proving-ground run: pedal ``u`` (a constant, or an array per plant step) for ``duration`` s.

    Parameters
    ----------
    vehicle : Vehicle
        The built-in vehicle.
    u : float or ndarray
        Signed pedal, %: one value, or one per plant step.
    duration : float
        Run length, s.
    v0 : float
        Start speed, m/s.
    dt : float
        Plant step, s.
    grade : float
        Road slope, rise/run.
    wind : float
        Head wind, m/s.

    Returns
    -------
    dict of ndarray
        Per plant step: t, v, a (true), gear, pos, engine_speed, a_m and v_m (CAN signals
        before noise), n_shift (cumulative).
    """
    n = int(round(duration / dt))
    u = np.full(n, float(u)) if np.ndim(u) == 0 else np.ascontiguousarray(u, dtype=float)[:n]
    if len(u) != n:
        raise ConfigError(f"run_open_loop: need {n} pedal samples, got {len(u)}")
    x, p = vehicle.kernel_data()
    K.plant_reset(x, p, float(v0), float(grade))
    rec = np.zeros((n, 9))
    _open_loop(x, p, u, float(dt), float(grade), float(wind), rec)
    keys = ("t", "v", "a", "gear", "pos", "engine_speed", "a_m", "v_m", "n_shift")
    return {k: rec[:, i] for i, k in enumerate(keys)}
