"""Compiled truth-plant kernel on flat float64 arrays.

Two arrays describe a vehicle: the parameters ``p`` (:func:`pack_plant_params`, layout
``P_*``) and the state ``x`` (layout ``X_*``). Three functions act on them:

``plant_reset(x, p, v0, grade)``
    start at speed v0 (m/s) in the gear the schedule picks for a light cruise pedal.
``plant_step(x, p, u, dt, grade, wind)``
    advance by dt (s) under the signed pedal u (% in [-100, 100]: > 0 throttle,
    < 0 brake) on a road of slope ``grade`` (rise/run) with head wind ``wind`` (m/s).
``plant_outputs(x, p, out)``
    write the signals (layout ``O_*``): true speed/acceleration, the delayed CAN
    signals before noise and quantisation, gear, engine speed, forces.

All three are ``numba.njit(cache=True)``; with ``NUMBA_DISABLE_JIT=1`` the same code runs
as plain Python (the benchmark's reference). ``plant_step`` is a sequence of named steps,
each inlined into it at compile time: :func:`_brake_torques`, :func:`_axle_loads`,
:func:`_tcu_step`, :func:`_engine_torque` (with :func:`_traction_factor`),
:func:`_driveline_torques`, the tyre and road forces, :func:`_implicit_speeds` (or the
standstill latch) and :func:`_can_sensors`.

Integration: the component inputs (pedal paths, brake pressure, gear, lock-up) are
updated explicitly; the four mechanical speeds y = [v, w_front, w_rear, w_engine] take
one linearly implicit Euler step (M - dt J) dy = dt f(y) with the analytic Jacobian J of
the stiff couplings (tyre slip, brake friction, converter, lock-up clutch, drag). That is
unconditionally stable for the linearised couplings, so 1 kHz (and coarser) steps work
at any speed, including standstill. Standstill under brake is a latch (Karnopp): the car
is held at exactly v = 0 while the brakes can hold the drive and grade forces.
"""

from __future__ import annotations

import math

import numpy as np

from ulmlpv.boundary import PEDAL_LIMIT_PCT
from ulmlpv.jit import njit
from ulmlpv.vehicle.brakes import abs_limit, axle_torques, pedal_to_pressure
from ulmlpv.vehicle.brakes import friction_torque as brake_friction
from ulmlpv.vehicle.driveline import efficiency_factor, input_inertia, mass_matrix, spin_loss
from ulmlpv.vehicle.engine import (
    friction_torque,
    full_load_torque,
    idle_governor,
    limiter_factor,
    pedal_fraction,
)
from ulmlpv.vehicle.gearbox import desired_gear, schedule_tables, shift_torque_factor
from ulmlpv.vehicle.numerics import clip, delay_steps, lag_factor, lag_step, ring_read, solve4
from ulmlpv.vehicle.resistance import aero_force, grade_force, rolling_force
from ulmlpv.vehicle.torque_converter import fluid_torques, lockup_torque
from ulmlpv.vehicle.tyre import magic_formula, normal_loads, slip_ratio
from ulmlpv.vehicle.units import G_STD, KMH_PER_MS, RPM_PER_RADS

NBUF = 256  # ring-buffer length: dead times up to (NBUF - 1) plant steps
# table capacities of the parameter layout (a preset's table may be shorter: its count is stored beside it)
CAP_FL = 24        # full-load curve breakpoints
CAP_PM_PED = 16    # pedal-map pedal breakpoints
CAP_PM_RPM = 8     # pedal-map engine-speed breakpoints
CAP_TC = 16        # torque-converter speed-ratio breakpoints
CAP_GEARS = 12     # gear ratios
CAP_SCH_PED = 12   # shift-schedule pedal breakpoints
CAP_SCH_TAB = CAP_GEARS * CAP_SCH_PED  # shift speeds, one row per gear
CAP_BRK = 16       # brake pedal-to-pressure breakpoints
#: Pedal (%) of the light cruise for which :func:`plant_reset` picks the starting gear.
CRUISE_PEDAL_PCT = 15.0


class _Layout:
    def __init__(self):
        self.size = 0
        self.slots: dict[str, tuple[int, int]] = {}

    def add(self, name: str, n: int = 1) -> int:
        i = self.size
        self.slots[name] = (i, n)
        self.size += n
        return i


_P = _Layout()
P_G = _P.add("g")
P_MASS = _P.add("mass")
P_FRONT_STATIC = _P.add("front_static")
P_H_CG = _P.add("h_cg")
P_WHEELBASE = _P.add("wheelbase")
P_V_LIMIT = _P.add("v_limit")
P_V_LIMIT_BAND = _P.add("v_limit_band")
P_V_MAX = _P.add("v_max")
P_RHO = _P.add("rho")
P_CD = _P.add("cd")
P_AREA = _P.add("area")
P_CRR0 = _P.add("crr0")
P_CRR2 = _P.add("crr2")
P_V_EPS_RR = _P.add("v_eps_rr")
P_RADIUS = _P.add("radius")
P_MU = _P.add("mu")
P_MF_B = _P.add("mf_b")
P_MF_C = _P.add("mf_c")
P_MF_E = _P.add("mf_e")
P_V_LOW = _P.add("v_low")
P_J_WF = _P.add("j_wf")
P_J_WR = _P.add("j_wr")
P_J_E = _P.add("j_e")
P_W_IDLE = _P.add("w_idle")
P_K_IDLE = _P.add("k_idle")
P_T_IDLE_MAX = _P.add("t_idle_max")
P_FR_C0 = _P.add("fr_c0")
P_FR_C1 = _P.add("fr_c1")
P_FR_C2 = _P.add("fr_c2")
P_TAU_ENG = _P.add("tau_eng")
P_W_CUT = _P.add("w_cut")
P_W_CUT_BAND = _P.add("w_cut_band")
P_FL_N = _P.add("fl_n")
P_FL_W = _P.add("fl_w", CAP_FL)
P_FL_T = _P.add("fl_t", CAP_FL)
P_PM_NP = _P.add("pm_np")
P_PM_NR = _P.add("pm_nr")
P_PM_PED = _P.add("pm_ped", CAP_PM_PED)
P_PM_RPM = _P.add("pm_rpm", CAP_PM_RPM)
P_PM_FRAC = _P.add("pm_frac", CAP_PM_PED * CAP_PM_RPM)
P_TC_N = _P.add("tc_n")
P_TC_SR = _P.add("tc_sr", CAP_TC)
P_TC_TR = _P.add("tc_tr", CAP_TC)
P_TC_CAP = _P.add("tc_cap", CAP_TC)
P_TC_OVER = _P.add("tc_over")
P_J_T = _P.add("j_t")
P_LU_MIN_GEAR = _P.add("lu_min_gear")
P_LU_ON = _P.add("lu_on")
P_LU_OFF = _P.add("lu_off")
P_LU_CAP = _P.add("lu_cap")
P_LU_SLIP = _P.add("lu_slip")
P_LU_TAU_ON = _P.add("lu_tau_on")
P_LU_TAU_OFF = _P.add("lu_tau_off")
P_NG = _P.add("n_gears")
P_RATIOS = _P.add("ratios", CAP_GEARS)
P_FINAL = _P.add("final")
P_ETA = _P.add("eta")
P_J_GB = _P.add("j_gb")
P_J_DS = _P.add("j_ds")
P_SPLIT = _P.add("split")
P_SPIN_C0 = _P.add("spin_c0")
P_SPIN_C1 = _P.add("spin_c1")
P_SHIFT_TIME = _P.add("shift_time")
P_SHIFT_DIP = _P.add("shift_dip")
P_MIN_INTERVAL = _P.add("min_interval")
P_TCU_TAU = _P.add("tcu_tau")
P_GEAR_LOCK = _P.add("gear_lock")
P_SCH_NP = _P.add("sch_np")
P_SCH_PED = _P.add("sch_ped", CAP_SCH_PED)
P_SCH_UP = _P.add("sch_up", CAP_SCH_TAB)
P_SCH_DN = _P.add("sch_dn", CAP_SCH_TAB)
P_BRK_TMAX = _P.add("brk_tmax")
P_BRK_FRONT = _P.add("brk_front")
P_BRK_DEAD = _P.add("brk_dead")
P_BRK_TAU = _P.add("brk_tau")
P_BRK_NP = _P.add("brk_np")
P_BRK_PED = _P.add("brk_ped", CAP_BRK)
P_BRK_P = _P.add("brk_p", CAP_BRK)
P_BRK_WEPS = _P.add("brk_weps")
P_ABS_MARGIN = _P.add("abs_margin")
P_TCS_TAU = _P.add("tcs_tau")
P_TCS_SLIP = _P.add("tcs_slip")
P_TCS_GAIN = _P.add("tcs_gain")
P_SV_STD = _P.add("sv_std")
P_SV_Q = _P.add("sv_q")
P_SA_STD = _P.add("sa_std")
P_SA_Q = _P.add("sa_q")
P_S_DELAY = _P.add("s_delay")
P_VM_WF = _P.add("vm_wf")
P_V_HOLD = _P.add("v_hold")
P_TAU_AF = _P.add("tau_af")
NP = _P.size

_X = _Layout()
X_T = _X.add("t")
X_POS = _X.add("pos")
X_V = _X.add("v")
X_WF = _X.add("wf")
X_WR = _X.add("wr")
X_WE = _X.add("we")
X_TPED = _X.add("tped")
X_GEAR = _X.add("gear")
X_SHIFT_TIMER = _X.add("shift_timer")
X_SINCE_SHIFT = _X.add("since_shift")
X_NSHIFT = _X.add("n_shift")
X_LU = _X.add("lu")
X_LU_EN = _X.add("lu_en")
X_PB = _X.add("pb")
X_PEDF = _X.add("pedf")
X_AF = _X.add("af")
X_A = _X.add("a")
X_HELD = _X.add("held")
X_SIN_TH = _X.add("sin_th")
X_UT = _X.add("ut")
X_UB = _X.add("ub")
X_TENG = _X.add("teng")
X_FX = _X.add("fx")
X_WT = _X.add("wt")
X_RIDX = _X.add("ridx")
X_VM = _X.add("vm")
X_AM = _X.add("am")
X_TCS = _X.add("tcs")    # traction-control torque factor 0..1
X_TAX = _X.add("tax")    # axle drive torque of the last step, N·m
X_SCR = _X.add("scratch", 20)  # linear-solve workspace (no per-step allocation)
# Constants of a step that depend only on (dt, grade, p), kept from the last step: the seven
# lag blend factors (one exp each) and the grade's sin/cos (atan, sin, cos) were 6 % of a
# plant step (WLTC with the PI driver 0.637 -> 0.597 s, every logged value bit for bit the
# same). Refreshed whenever dt or grade changes.
X_MEMO_DT = _X.add("memo_dt")        # dt the lag factors below were computed for (0: none)
X_MEMO_GRADE = _X.add("memo_grade")  # grade the sin/cos below were computed for (NaN: none)
X_MEMO_STH = _X.add("memo_sth")
X_MEMO_CTH = _X.add("memo_cth")
X_LAGC = _X.add("lag_factors", 7)    # blend factors, order of LAGC_TAUS
X_BUF_B = _X.add("buf_b", NBUF)
X_BUF_V = _X.add("buf_v", NBUF)
X_BUF_A = _X.add("buf_a", NBUF)
NX = _X.size
#: Parameter slot of each lag's time constant, in the order of the ``X_LAGC`` factors.
LAGC_BRK, LAGC_AF, LAGC_TCU, LAGC_LU_ON, LAGC_LU_OFF, LAGC_TCS, LAGC_ENG = range(7)
LAGC_TAUS = (P_BRK_TAU, P_TAU_AF, P_TCU_TAU, P_LU_TAU_ON, P_LU_TAU_OFF, P_TCS_TAU, P_TAU_ENG)
N_CORE = X_SCR  # entries before workspace and ring buffers (checked for finiteness)

O_V = 0          # true speed, m/s
O_A = 1          # true acceleration dv/dt, m/s^2
O_VM = 2         # CAN speed before noise/quantisation (delayed wheel speed), m/s
O_AM = 3         # CAN acceleration before noise/quantisation (delayed specific force), m/s^2
O_GEAR = 4
O_WE = 5         # engine speed, rad/s
O_THROTTLE = 6   # throttle pedal of the last step, %
O_BRAKE = 7      # brake pedal of the last step, %
O_T = 8          # plant time, s
O_POS = 9        # travelled distance, m
O_FX = 10        # sum of tyre longitudinal forces, N
O_FNET = 11      # net longitudinal force m dv/dt, N
O_TENG = 12      # engine brake torque, N·m
O_NSHIFT = 13    # shifts since reset
O_PB = 14        # brake pressure fraction
O_HELD = 15      # 1 while latched at standstill
O_WT = 16        # turbine speed, rad/s
O_LU = 17        # lock-up clutch engagement 0..1
O_SHIFT = 18     # 1 while a gear shift is in progress (TCU CAN flag), else 0
N_OUT = 19


def pack_plant_params(cfg: dict, mu_scale: float = 1.0, gear_lock: int = 0) -> np.ndarray:
    """Flat parameter array for the kernel from a validated preset dict.

    Parameters
    ----------
    cfg : dict
        Output of :func:`ulmlpv.vehicle.presets.load_preset`.
    mu_scale : float
        Road friction scale multiplying the tyre's peak friction (1 = dry asphalt).
    gear_lock : int
        0 = automatic; k = hold gear k.
    """
    p = np.zeros(NP)
    b, ae, ro, en, tc, gb, dl, br, ty, se = (
        cfg[k] for k in ("body", "aero", "rolling", "engine", "torque_converter", "gearbox", "driveline",
                         "brakes", "tyre", "sensors")
    )
    p[P_G] = G_STD
    p[P_MASS] = b["mass_kg"] + b["payload_kg"]
    p[P_FRONT_STATIC] = b["front_static_share"]
    p[P_H_CG] = b["cg_height_m"]
    p[P_WHEELBASE] = b["wheelbase_m"]
    p[P_V_LIMIT] = b["speed_limiter_kmh"] / KMH_PER_MS if b["speed_limiter_kmh"] > 0 else 1.0e6
    p[P_V_LIMIT_BAND] = 1.0
    p[P_V_MAX] = cfg.get("published", {}).get("top_speed_kmh", 250.0) / KMH_PER_MS
    p[P_RHO], p[P_CD], p[P_AREA] = ae["rho_air"], ae["c_d"], ae["area_m2"]
    p[P_CRR0], p[P_CRR2], p[P_V_EPS_RR] = ro["crr0"], ro["crr2_s2pm2"], 0.1
    p[P_RADIUS] = ty["radius_m"]
    p[P_MU] = ty["mu"] * mu_scale
    p[P_MF_B], p[P_MF_C], p[P_MF_E] = ty["B"], ty["C"], ty["E"]
    p[P_V_LOW] = ty["low_speed_ms"]
    p[P_J_WF] = p[P_J_WR] = 2.0 * ty["wheel_inertia_kgm2"]
    p[P_J_E] = en["inertia_kgm2"]
    p[P_W_IDLE] = en["idle_rpm"] / RPM_PER_RADS
    p[P_K_IDLE] = en["idle_gain_nm_per_rads"]
    p[P_T_IDLE_MAX] = en["idle_torque_max_nm"]
    p[P_FR_C0] = en["friction"]["c0_nm"]
    p[P_FR_C1] = en["friction"]["c1_nm_per_rads"]
    p[P_FR_C2] = en["friction"]["c2_nm_per_rads2"]
    p[P_TAU_ENG] = en["torque_lag_s"]
    p[P_W_CUT] = en["rev_limit_rpm"] / RPM_PER_RADS
    p[P_W_CUT_BAND] = en["rev_limit_band_rpm"] / RPM_PER_RADS
    fl = en["full_load"]
    n = len(fl["rpm"])
    p[P_FL_N] = n
    p[P_FL_W:P_FL_W + n] = np.asarray(fl["rpm"], float) / RPM_PER_RADS
    p[P_FL_T:P_FL_T + n] = fl["torque_nm"]
    pm = en["pedal_map"]
    npd, nr = len(pm["pedal_pct"]), len(pm["rpm"])
    p[P_PM_NP], p[P_PM_NR] = npd, nr
    p[P_PM_PED:P_PM_PED + npd] = pm["pedal_pct"]
    p[P_PM_RPM:P_PM_RPM + nr] = pm["rpm"]
    p[P_PM_FRAC:P_PM_FRAC + npd * nr] = np.asarray(pm["fraction"], float).ravel()
    n = len(tc["speed_ratio"])
    p[P_TC_N] = n
    p[P_TC_SR:P_TC_SR + n] = tc["speed_ratio"]
    p[P_TC_TR:P_TC_TR + n] = tc["torque_ratio"]
    c_stall = tc["stall_torque_nm"] / (tc["stall_rpm"] / RPM_PER_RADS) ** 2
    p[P_TC_CAP:P_TC_CAP + n] = c_stall * np.asarray(tc["capacity_shape"], float)
    p[P_TC_OVER] = tc["overrun_factor"]
    p[P_J_T] = tc["turbine_inertia_kgm2"]
    lu = tc["lockup"]
    p[P_LU_MIN_GEAR] = int(lu["min_gear"])
    p[P_LU_ON], p[P_LU_OFF] = lu["on_kmh"] / KMH_PER_MS, lu["off_kmh"] / KMH_PER_MS
    p[P_LU_CAP], p[P_LU_SLIP] = lu["capacity_nm"], lu["slip_rads"]
    p[P_LU_TAU_ON], p[P_LU_TAU_OFF] = lu["engage_s"] / 3.0, lu["release_s"] / 3.0
    ratios = np.asarray(gb["ratios"], float)
    ng = len(ratios)
    p[P_NG] = ng
    p[P_RATIOS:P_RATIOS + ng] = ratios
    p[P_FINAL], p[P_ETA] = dl["final_drive"], dl["efficiency"]
    p[P_J_GB], p[P_J_DS], p[P_SPLIT] = gb["inertia_kgm2"], dl["propshaft_inertia_kgm2"], dl["front_drive_share"]
    p[P_SPIN_C0], p[P_SPIN_C1] = gb["spin_loss_c0_nm"], gb["spin_loss_c1_nm_per_rads"]
    p[P_SHIFT_TIME], p[P_SHIFT_DIP] = gb["shift_time_s"], gb["torque_dip"]
    p[P_MIN_INTERVAL], p[P_TCU_TAU] = gb["min_interval_s"], gb["tcu_pedal_lag_s"]
    p[P_GEAR_LOCK] = int(gear_lock)
    sch = gb["schedule"]
    ped = np.asarray(sch["pedal_pct"], float)
    up, dn = schedule_tables(ratios, dl["final_drive"], ty["radius_m"], ped, sch["upshift_rpm"], sch["downshift_rpm"])
    p[P_SCH_NP] = len(ped)
    p[P_SCH_PED:P_SCH_PED + len(ped)] = ped
    p[P_SCH_UP:P_SCH_UP + up.size] = up.ravel()
    p[P_SCH_DN:P_SCH_DN + dn.size] = dn.ravel()
    p[P_BRK_TMAX], p[P_BRK_FRONT] = br["max_torque_nm"], br["front_share"]
    p[P_BRK_DEAD], p[P_BRK_TAU] = br["dead_time_s"], br["lag_s"]
    bp = br["pedal_map"]
    n = len(bp["pedal_pct"])
    p[P_BRK_NP] = n
    p[P_BRK_PED:P_BRK_PED + n] = bp["pedal_pct"]
    p[P_BRK_P:P_BRK_P + n] = bp["pressure_frac"]
    p[P_BRK_WEPS], p[P_ABS_MARGIN] = br["standstill_rads"], br["abs_margin"]
    p[P_TCS_TAU] = 0.15     # torque recovery once the slip is back below the limit, s
    p[P_TCS_SLIP] = 0.8 * _peak_slip(ty["B"], ty["C"], ty["E"])
    p[P_TCS_GAIN] = 10.0    # 1/s per unit of excess slip
    p[P_SV_STD], p[P_SV_Q] = se["speed_noise_std"], se["speed_quantum"]
    p[P_SA_STD], p[P_SA_Q] = se["accel_noise_std"], se["accel_quantum"]
    p[P_S_DELAY] = se["delay_s"]
    s = dl["front_drive_share"]
    # CAN speed from the non-driven axle; both axles for all-wheel drive
    p[P_VM_WF] = 1.0 if s == 0.0 else (0.0 if s == 1.0 else 0.5)
    p[P_V_HOLD] = 0.05
    p[P_TAU_AF] = 0.1  # pitch response of the load transfer
    return p


def _peak_slip(b: float, c: float, e: float) -> float:
    """Slip ratio at the magic formula's force peak (numerically, on a fine grid)."""
    k = np.linspace(1e-4, 1.0, 20001)
    bk = b * k
    f = np.sin(c * np.arctan(bk - e * (bk - np.arctan(bk))))
    return float(k[np.argmax(f)])


@njit(cache=True)
def _cruise_gear(p, v):
    """Gear the schedule gives at speed v for a light cruise pedal (used at reset)."""
    ng = int(p[P_NG])
    nsp = int(p[P_SCH_NP])
    g = 1
    for _ in range(ng):
        g2 = desired_gear(g, v, CRUISE_PEDAL_PCT, ng, p[P_SCH_UP:P_SCH_UP + CAP_SCH_TAB],
                          p[P_SCH_DN:P_SCH_DN + CAP_SCH_TAB], p[P_SCH_PED:P_SCH_PED + CAP_SCH_PED], nsp)
        if g2 <= g:
            break
        g = g2
    return g


@njit(cache=True)
def plant_reset(x, p, v0, grade):
    """Reset state ``x`` to steady motion at v0 (m/s) on ``grade`` (rise/run).

    Parameters
    ----------
    x : ndarray
        State, f8[NX] (layout ``X_*``), overwritten.
    p : ndarray
        Parameters of :func:`pack_plant_params`.
    v0 : float
        Start speed, m/s; the gear is the one the schedule gives for a light cruise pedal.
    grade : float
        Road slope, rise/run (sets the accelerometer's initial reading).
    """
    x[:] = 0.0
    r = p[P_RADIUS]
    x[X_V] = v0
    x[X_WF] = v0 / r
    x[X_WR] = v0 / r
    lock = int(p[P_GEAR_LOCK])
    g = lock if lock > 0 else _cruise_gear(p, v0)
    if g > int(p[P_NG]):
        g = int(p[P_NG])
    x[X_GEAR] = g
    x[X_SINCE_SHIFT] = 1.0e3
    w_t = v0 / r * p[P_RATIOS + g - 1] * p[P_FINAL]
    x[X_WT] = w_t
    if g >= int(p[P_LU_MIN_GEAR]) and v0 > p[P_LU_ON]:
        x[X_LU_EN] = 1.0
        x[X_LU] = 1.0
    x[X_WE] = max(w_t, p[P_W_IDLE])
    th = math.atan(grade)
    x[X_SIN_TH] = math.sin(th)
    x[X_AF] = p[P_G] * x[X_SIN_TH]
    x[X_MEMO_GRADE] = math.nan
    vw = v0
    for k in range(NBUF):
        x[X_BUF_V + k] = vw
        x[X_BUF_A + k] = x[X_AF]
    x[X_VM] = vw
    x[X_AM] = x[X_AF]
    x[X_PEDF] = 15.0 if v0 > 0.0 else 0.0
    x[X_TCS] = 1.0


@njit(cache=True, inline="always")
def _step_constants(x, p, dt, grade):
    """Store the lag blend factors for ``dt`` and the grade's sin/cos in the state's memo slots."""
    for k in range(len(LAGC_TAUS)):
        x[X_LAGC + k] = lag_factor(dt, p[LAGC_TAUS[k]])
    th = math.atan(grade)
    x[X_MEMO_STH] = math.sin(th)
    x[X_MEMO_CTH] = math.cos(th)
    x[X_MEMO_DT] = dt
    x[X_MEMO_GRADE] = grade


@njit(cache=True, inline="always")
def _brake_torques(x, p, ub, dt, idx):
    """Brake hydraulics: dead time -> pedal-to-pressure -> lag -> axle torques (before ABS), N·m."""
    x[X_BUF_B + idx] = ub
    ub_d = ring_read(x[X_BUF_B:X_BUF_B + NBUF], idx + 1, NBUF, delay_steps(p[P_BRK_DEAD], dt, NBUF))
    pcmd = pedal_to_pressure(ub_d, p[P_BRK_PED:P_BRK_PED + CAP_BRK], p[P_BRK_P:P_BRK_P + CAP_BRK], int(p[P_BRK_NP]))
    x[X_PB] = lag_step(x[X_PB], pcmd, x[X_LAGC + LAGC_BRK])
    return axle_torques(x[X_PB], p[P_BRK_TMAX], p[P_BRK_FRONT])


@njit(cache=True, inline="always")
def _axle_loads(x, p, dt, sth, cth):
    """Normal loads (N) of front and rear axle with the load transfer of the lagged acceleration."""
    g = p[P_G]
    x[X_AF] = lag_step(x[X_AF], x[X_A] + g * sth, x[X_LAGC + LAGC_AF])
    return normal_loads(p[P_MASS], g, cth, x[X_AF], p[P_FRONT_STATIC], p[P_H_CG], p[P_WHEELBASE])


@njit(cache=True, inline="always")
def _tcu_step(x, p, ut, dt, v_out):
    """TCU: filtered pedal, shift schedule, shift process and lock-up; returns (gear, lock-up capacity N·m)."""
    x[X_PEDF] = lag_step(x[X_PEDF], ut, x[X_LAGC + LAGC_TCU])
    x[X_SINCE_SHIFT] += dt
    if x[X_SHIFT_TIMER] > 0.0:
        x[X_SHIFT_TIMER] = max(0.0, x[X_SHIFT_TIMER] - dt)
    gear = int(x[X_GEAR])
    ng = int(p[P_NG])
    lock = int(p[P_GEAR_LOCK])
    if lock > 0:
        target = lock if lock <= ng else ng
    else:
        target = desired_gear(gear, v_out, x[X_PEDF], ng, p[P_SCH_UP:P_SCH_UP + CAP_SCH_TAB],
                              p[P_SCH_DN:P_SCH_DN + CAP_SCH_TAB], p[P_SCH_PED:P_SCH_PED + CAP_SCH_PED],
                              int(p[P_SCH_NP]))
    if (target != gear and x[X_SHIFT_TIMER] <= 0.0
            and x[X_SINCE_SHIFT] >= max(p[P_MIN_INTERVAL], p[P_SHIFT_TIME])):
        gear = target
        x[X_GEAR] = gear
        x[X_SHIFT_TIMER] = p[P_SHIFT_TIME]
        x[X_SINCE_SHIFT] = 0.0
        x[X_NSHIFT] += 1.0
        x[X_LU] = 0.0  # the converter takes the speed step of the ratio change
    if x[X_LU_EN] > 0.5:
        if gear < p[P_LU_MIN_GEAR] or v_out < p[P_LU_OFF]:
            x[X_LU_EN] = 0.0
    elif gear >= p[P_LU_MIN_GEAR] and v_out > p[P_LU_ON]:
        x[X_LU_EN] = 1.0
    lu_target = 1.0 if (x[X_LU_EN] > 0.5 and x[X_SHIFT_TIMER] <= 0.0) else 0.0
    c_lu = x[X_LAGC + LAGC_LU_ON] if lu_target > x[X_LU] else x[X_LAGC + LAGC_LU_OFF]
    x[X_LU] = lag_step(x[X_LU], lu_target, c_lu)
    return gear, x[X_LU] * p[P_LU_CAP]


@njit(cache=True, inline="always")
def _traction_factor(x, p, dt, v, wf, wr):
    """Traction control: an integral slip limiter on the engine's pedal-path torque (factor 0..1).

    It keeps the driven wheels below the slip of the tyre's force peak (ESC/TCS is standard
    equipment): slip speed beyond max(tcs_slip |v|, 0.5 m/s), in units of slip ratio.
    """
    r = p[P_RADIUS]
    s = p[P_SPLIT]
    dv_f = wf * r - v - max(p[P_TCS_SLIP] * abs(v), 0.5)
    dv_r = wr * r - v - max(p[P_TCS_SLIP] * abs(v), 0.5)
    excess = max(dv_f if s > 0.0 else -1.0, dv_r if s < 1.0 else -1.0) / max(abs(v), 1.0)
    if excess > 0.0:
        x[X_TCS] -= dt * p[P_TCS_GAIN] * excess
    else:
        x[X_TCS] = lag_step(x[X_TCS], 1.0, x[X_LAGC + LAGC_TCS])
    x[X_TCS] = clip(x[X_TCS], 0.0, 1.0)
    return x[X_TCS]


@njit(cache=True, inline="always")
def _engine_torque(x, p, ut, dt, v, wf, wr, we, v_out):
    """Engine: pedal path through the torque lag, limiters, traction control, idle governor, friction.

    Returns the brake torque te (N·m) and its slope dte/dwe.
    """
    tfr, dtfr = friction_torque(we, p[P_FR_C0], p[P_FR_C1], p[P_FR_C2])
    tfl = full_load_torque(we, p[P_FL_W:P_FL_W + CAP_FL], p[P_FL_T:P_FL_T + CAP_FL], int(p[P_FL_N]))
    frac = pedal_fraction(ut, we, p[P_PM_PED:P_PM_PED + CAP_PM_PED], int(p[P_PM_NP]),
                          p[P_PM_RPM:P_PM_RPM + CAP_PM_RPM], int(p[P_PM_NR]),
                          p[P_PM_FRAC:P_PM_FRAC + CAP_PM_PED * CAP_PM_RPM])
    x[X_TPED] = lag_step(x[X_TPED], frac * (tfl + tfr), x[X_LAGC + LAGC_ENG])
    flim = limiter_factor(we, p[P_W_CUT], p[P_W_CUT_BAND]) * limiter_factor(v_out, p[P_V_LIMIT], p[P_V_LIMIT_BAND])
    tped = flim * _traction_factor(x, p, dt, v, wf, wr) * x[X_TPED]
    tfr_idle, _ = friction_torque(p[P_W_IDLE], p[P_FR_C0], p[P_FR_C1], p[P_FR_C2])
    tidle, dtidle = idle_governor(we, p[P_W_IDLE], p[P_K_IDLE], p[P_T_IDLE_MAX], tfr_idle)
    if tped >= tidle:
        tind = tped
        dtind = 0.0
    else:
        tind = tidle
        dtind = dtidle
    return tind - tfr, dtind - dtfr


@njit(cache=True, inline="always")
def _driveline_torques(x, p, gear, we, w_in, cap_lu):
    """Converter, lock-up clutch, gearbox and final drive at the current speeds.

    Returns (i_tot, pump torque tp and its slopes dtp/dwe, dtp/dwt, lock-up torque tlu and
    its slope, axle torque tax and its slopes dtax/dwt, dtax/dwe); torques in N·m.
    """
    i_tot = p[P_RATIOS + gear - 1] * p[P_FINAL]
    w_t = i_tot * w_in
    tp, tt, dtp_we, dtp_wt, dtt_we, dtt_wt = fluid_torques(
        we, w_t, p[P_TC_SR:P_TC_SR + CAP_TC], p[P_TC_TR:P_TC_TR + CAP_TC], p[P_TC_CAP:P_TC_CAP + CAP_TC],
        int(p[P_TC_N]), p[P_TC_OVER])
    tlu, dtlu = lockup_torque(we - w_t, cap_lu, p[P_LU_SLIP])
    tgb = tt + tlu
    tloss, dtloss = spin_loss(w_t, p[P_SPIN_C0], p[P_SPIN_C1])
    ksh = shift_torque_factor(x[X_SHIFT_TIMER], p[P_SHIFT_TIME], p[P_SHIFT_DIP])
    ef = efficiency_factor(tgb, p[P_ETA])
    tax = i_tot * (ef * ksh * tgb - tloss)
    dtax_dwt = i_tot * (ef * ksh * (dtt_wt - dtlu) - dtloss)
    dtax_dwe = i_tot * ef * ksh * (dtt_we + dtlu)
    return i_tot, tp, dtp_we, dtp_wt, tlu, dtlu, tax, dtax_dwt, dtax_dwe


@njit(cache=True, inline="always")
def _implicit_speeds(x, p, dt, y, f, jac, inertia):
    """One linearly implicit Euler step (M - dt J) dy = dt f of y = [v, w_front, w_rear, w_engine].

    ``f`` = (f0..f3) the net force / torques, ``jac`` the Jacobian entries of the stiff
    couplings and ``inertia`` = (mff, mfr, mrr); the workspace is the state's scratch slots.
    Returns dy as (dv, dwf, dwr, dwe).
    """
    v, wf, wr, we = y
    f0, f1, f2, f3 = f
    (dfxf, dkf_dv, dkf_dw, dfxr, dkr_dv, dkr_dw, dfa, dfrr, dtbff, dtbrf, dtax_dwt, dtax_dwe, dtp_we, dtp_wt,
     dtlu, dte, i_tot) = jac
    mff, mfr, mrr = inertia
    m = p[P_MASS]
    r = p[P_RADIUS]
    s = p[P_SPLIT]
    a = x[X_SCR:X_SCR + 16].reshape((4, 4))
    bb = x[X_SCR + 16:X_SCR + 20]
    dwt_f = i_tot * s
    dwt_r = i_tot * (1.0 - s)
    de_dwt = -dtp_wt + dtlu
    a[0, 0] = m - dt * (dfxf * dkf_dv + dfxr * dkr_dv - dfa - dfrr)
    a[0, 1] = -dt * dfxf * dkf_dw
    a[0, 2] = -dt * dfxr * dkr_dw
    a[0, 3] = 0.0
    a[1, 0] = dt * r * dfxf * dkf_dv
    a[1, 1] = mff - dt * (s * dtax_dwt * dwt_f - r * dfxf * dkf_dw - dtbff)
    a[1, 2] = mfr - dt * s * dtax_dwt * dwt_r
    a[1, 3] = -dt * s * dtax_dwe
    a[2, 0] = dt * r * dfxr * dkr_dv
    a[2, 1] = mfr - dt * (1.0 - s) * dtax_dwt * dwt_f
    a[2, 2] = mrr - dt * ((1.0 - s) * dtax_dwt * dwt_r - r * dfxr * dkr_dw - dtbrf)
    a[2, 3] = -dt * (1.0 - s) * dtax_dwe
    a[3, 0] = 0.0
    a[3, 1] = -dt * de_dwt * dwt_f
    a[3, 2] = -dt * de_dwt * dwt_r
    a[3, 3] = p[P_J_E] - dt * (dte - dtp_we - dtlu)
    bb[0] = dt * f0
    bb[1] = dt * f1
    bb[2] = dt * f2
    bb[3] = dt * f3
    solve4(a, bb)
    return bb[0], bb[1], bb[2], bb[3]


@njit(cache=True, inline="always")
def _can_sensors(x, p, dt, idx, acc, wf_n, wr_n, sth):
    """CAN sensors: wheel-speed based speed, accelerometer (specific force), transport delay."""
    r = p[P_RADIUS]
    wvm = p[P_VM_WF]
    x[X_BUF_V + idx] = r * (wvm * wf_n + (1.0 - wvm) * wr_n)
    x[X_BUF_A + idx] = acc + p[P_G] * sth
    nds = delay_steps(p[P_S_DELAY], dt, NBUF)
    x[X_VM] = ring_read(x[X_BUF_V:X_BUF_V + NBUF], idx + 1, NBUF, nds)
    x[X_AM] = ring_read(x[X_BUF_A:X_BUF_A + NBUF], idx + 1, NBUF, nds)
    x[X_RIDX] = (idx + 1) % NBUF


# No reference counting (numba's NRT) in the step: it allocates nothing, and every array it
# touches (x, p and their slices) lives in the caller. The increfs/decrefs of the slices and of
# the arrays handed to the inlined steps below cost about a third of the step's time.
@njit(cache=True, _nrt=False)
def plant_step(x, p, u, dt, grade, wind):
    """Advance the plant state ``x`` (in place) by ``dt`` seconds under pedal ``u`` (%).

    Parameters
    ----------
    x : ndarray
        State, f8[NX] (layout ``X_*``), updated in place.
    p : ndarray
        Parameters of :func:`pack_plant_params` (layout ``P_*``).
    u : float
        Signed pedal, %, clipped to [-PEDAL_LIMIT_PCT, PEDAL_LIMIT_PCT]: > 0 throttle, < 0 brake.
    dt : float
        Step, s.
    grade : float
        Road slope, rise/run.
    wind : float
        Head wind, m/s (+ against the car).
    """
    u = clip(u, -PEDAL_LIMIT_PCT, PEDAL_LIMIT_PCT)
    ut = u if u > 0.0 else 0.0
    ub = -u if u < 0.0 else 0.0
    if x[X_MEMO_DT] != dt or x[X_MEMO_GRADE] != grade:
        _step_constants(x, p, dt, grade)
    sth = x[X_MEMO_STH]
    cth = x[X_MEMO_CTH]
    g = p[P_G]
    m = p[P_MASS]
    r = p[P_RADIUS]
    s = p[P_SPLIT]
    mu = p[P_MU]
    v = x[X_V]
    wf = x[X_WF]
    wr = x[X_WR]
    we = x[X_WE]
    idx = int(x[X_RIDX])

    tbf, tbr = _brake_torques(x, p, ub, dt, idx)
    fzf, fzr = _axle_loads(x, p, dt, sth, cth)
    tbf = abs_limit(tbf, mu, fzf, r, p[P_ABS_MARGIN])
    tbr = abs_limit(tbr, mu, fzr, r, p[P_ABS_MARGIN])
    w_in = s * wf + (1.0 - s) * wr
    v_out = w_in * r
    gear, cap_lu = _tcu_step(x, p, ut, dt, v_out)
    te, dte = _engine_torque(x, p, ut, dt, v, wf, wr, we, v_out)
    i_tot, tp, dtp_we, dtp_wt, tlu, dtlu, tax, dtax_dwt, dtax_dwe = _driveline_torques(x, p, gear, we, w_in, cap_lu)
    j_in = input_inertia(p[P_J_T], p[P_J_GB], p[P_J_DS], p[P_RATIOS + gear - 1], p[P_FINAL])
    mff, mfr, mrr = mass_matrix(p[P_J_WF], p[P_J_WR], j_in, s)

    # tyres, road load, brake friction
    kf, dkf_dw, dkf_dv = slip_ratio(wf, r, v, p[P_V_LOW])
    kr, dkr_dw, dkr_dv = slip_ratio(wr, r, v, p[P_V_LOW])
    fxf, dfxf = magic_formula(kf, fzf, mu, p[P_MF_B], p[P_MF_C], p[P_MF_E])
    fxr, dfxr = magic_formula(kr, fzr, mu, p[P_MF_B], p[P_MF_C], p[P_MF_E])
    fa, dfa = aero_force(v, wind, p[P_RHO], p[P_CD], p[P_AREA])
    frr, dfrr = rolling_force(v, m * g * cth, p[P_CRR0], p[P_CRR2], p[P_V_EPS_RR])
    fg = grade_force(m, g, sth)
    tbff, dtbff = brake_friction(tbf, wf, p[P_BRK_WEPS])
    tbrf, dtbrf = brake_friction(tbr, wr, p[P_BRK_WEPS])

    f0 = fxf + fxr - fa - frr - fg
    f1 = s * tax - r * fxf - tbff
    f2 = (1.0 - s) * tax - r * fxr - tbrf
    f3 = te - tp - tlu
    t_brk = tbf + tbr
    held = x[X_HELD] > 0.5
    if held:
        # standstill latch: stay while the brakes hold drive, grade and wind forces
        f_need = tax / r - fg - fa
        if abs(f_need) <= t_brk / r:
            de = -dtp_we - dtlu + dte
            we_n = we + dt * f3 / (p[P_J_E] - dt * de)
            v_n = 0.0
            wf_n = 0.0
            wr_n = 0.0
            acc_cont = 0.0
        else:
            held = False
            x[X_HELD] = 0.0
    if not held:
        dv, dwf, dwr, dwe = _implicit_speeds(
            x, p, dt, (v, wf, wr, we), (f0, f1, f2, f3),
            (dfxf, dkf_dv, dkf_dw, dfxr, dkr_dv, dkr_dw, dfa, dfrr, dtbff, dtbrf, dtax_dwt, dtax_dwe, dtp_we, dtp_wt,
             dtlu, dte, i_tot), (mff, mfr, mrr))
        v_n = v + dv
        wf_n = wf + dwf
        wr_n = wr + dwr
        we_n = we + dwe
        # friction brakes stop a wheel, they never reverse it
        acc_cont = dv / dt  # acceleration before the standstill corrections below
        if tbf > 0.0 and wf * wf_n < 0.0:
            wf_n = 0.0
        if tbr > 0.0 and wr * wr_n < 0.0:
            wr_n = 0.0
        if t_brk > 0.0 and v * v_n < 0.0:
            v_n = 0.0
        vh = p[P_V_HOLD]
        if t_brk > 0.0 and abs(v_n) < vh and abs(wf_n * r) < vh and abs(wr_n * r) < vh:
            f_need = tax / r - fg - fa
            if abs(f_need) <= t_brk / r:
                x[X_HELD] = 1.0
                v_n = 0.0
                wf_n = 0.0
                wr_n = 0.0
    if we_n < 0.0:
        we_n = 0.0

    acc = acc_cont
    x[X_V] = v_n
    x[X_WF] = wf_n
    x[X_WR] = wr_n
    x[X_WE] = we_n
    x[X_A] = acc
    x[X_T] += dt
    x[X_POS] += 0.5 * (v + v_n) * dt
    x[X_SIN_TH] = sth
    x[X_UT] = ut
    x[X_UB] = ub
    x[X_TENG] = te
    x[X_TAX] = tax
    x[X_FX] = fxf + fxr
    x[X_WT] = i_tot * (s * wf_n + (1.0 - s) * wr_n)
    _can_sensors(x, p, dt, idx, acc, wf_n, wr_n, sth)


@njit(cache=True)
def plant_outputs(x, p, out):
    """Write the plant signals (layout ``O_*``) of state ``x`` into ``out`` (len >= N_OUT).

    Parameters
    ----------
    x : ndarray
        State, f8[NX].
    p : ndarray
        Parameters of :func:`pack_plant_params` (the mass, for the net force).
    out : ndarray
        Output, f8[>= N_OUT].
    """
    out[O_V] = x[X_V]
    out[O_A] = x[X_A]
    out[O_VM] = x[X_VM]
    out[O_AM] = x[X_AM]
    out[O_GEAR] = x[X_GEAR]
    out[O_WE] = x[X_WE]
    out[O_THROTTLE] = x[X_UT]
    out[O_BRAKE] = x[X_UB]
    out[O_T] = x[X_T]
    out[O_POS] = x[X_POS]
    out[O_FX] = x[X_FX]
    out[O_FNET] = p[P_MASS] * x[X_A]
    out[O_TENG] = x[X_TENG]
    out[O_NSHIFT] = x[X_NSHIFT]
    out[O_PB] = x[X_PB]
    out[O_HELD] = x[X_HELD]
    out[O_WT] = x[X_WT]
    out[O_LU] = x[X_LU]
    out[O_SHIFT] = 1.0 if x[X_SHIFT_TIMER] > 0.0 else 0.0


@njit(cache=True)
def state_is_sane(x, v_lo, v_hi):
    """0 if the core state is finite and v in [v_lo, v_hi]; 1 non-finite; 2 speed out of range.

    Parameters
    ----------
    x : ndarray
        State, f8[NX]; its first N_CORE entries are checked.
    v_lo, v_hi : float
        Admissible speed range, m/s.
    """
    for k in range(N_CORE):
        if not math.isfinite(x[k]):
            return 1
    if x[X_V] < v_lo or x[X_V] > v_hi:
        return 2
    return 0
