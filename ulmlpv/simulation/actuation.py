"""The actuation layer of a production longitudinal controller, between any controller and the pedals.

Every controller of a comparison passes through the same layer (it is part of the car, not
of a control law). At each controller sample k, from the command u_c[k] (% pedal, signed):

1. command filter (first-order, ZOH-exact at the controller sample time h)::

       u_f[k] = u_f[k-1] + (1 - exp(-h / tau_cmd)) (u_c[k] - u_f[k-1])      (tau_cmd = 0: u_f = u_c)

2. throttle/brake arbitration with a coasting band and hysteresis on u_f: the mode is
   *brake* from u_f < -brake_on until u_f > -brake_off, *throttle* from u_f > throttle_on
   until u_f < throttle_off, otherwise *coast* (both pedals released: the engine drag
   decelerates). Target pedal: min(u_f, 0) braking, max(u_f, 0) throttling, 0 coasting.
   So a small negative demand coasts instead of touching the brake, and pedal noise around
   zero does not toggle the pedals. With a tip-out interlock d > 0 the brake is not engaged
   within d seconds of the throttle pedal's release; until then the mode is coast
   (:func:`tip_out_interlock`): after a tip-out the engine's drive torque takes that long to
   become drag, and a brake applied during it meets the last of the drive torque and is
   released again as often as not: a throttle/brake switch that decelerates little. A brake
   asked for after a longer coast is not delayed::

       t_off[k] = 0 if u_a[k-1] > 0 else t_off[k-1] + h;   brake only if t_off[k] >= d or u_a[k-1] < 0
3. pedal rate limits (%/s): throttle apply/release, brake apply/release::

       u_a[k] = u_a[k-1] + clip(target - u_a[k-1], -r_down h, r_up h)

   with (r_up, r_down) the rates of the side of zero being moved on; crossing zero stops
   at zero for that sample.

The result u_a is what the plant receives and what every controller's next sample sees as
the applied pedal (``meas[M_UPREV]``), so the ULM filter G_u and the LPV scheduling follow
the pedal actually applied. The layer is not inside the LMI design (a dead band and rate
limits are not LPV); it is verified a posteriori in closed-loop simulation.

Parameter vector layout (:func:`actuation_params`): ``A_*`` slots; state: ``[u_f, u_a, mode, t_off]``
(t_off: time since the throttle pedal was last applied, s).
"""

from __future__ import annotations

import math

import numpy as np

from ulmlpv.boundary import PEDAL_LIMIT_PCT
from ulmlpv.jit import njit

A_ON, A_TAU, A_BRK_ON, A_BRK_OFF, A_THR_ON, A_THR_OFF, A_THR_UP, A_THR_DN, A_BRK_UP, A_BRK_DN, A_TIPOUT = range(11)
N_APARAMS = 11
S_UF, S_UA, S_MODE, S_TOFF = range(4)
N_ASTATE = 4
#: t_off of a layer that has not applied the throttle yet, s.
LONG_AGO_S = 1.0e9


def actuation_params(enabled: bool = False, command_tau: float = 0.0, brake_on_pct: float = 0.0,
                     brake_off_pct: float = 0.0, throttle_on_pct: float = 0.0, throttle_off_pct: float = 0.0,
                     throttle_rate_up: float = math.inf, throttle_rate_down: float = math.inf,
                     brake_rate_up: float = math.inf, brake_rate_down: float = math.inf,
                     tip_out_brake_delay_s: float = 0.0) -> np.ndarray:
    """The layer's parameter vector.

    Parameters
    ----------
    enabled : bool
        False: the layer passes the command through (u_a = u_c).
    command_tau : float
        Command-filter time constant, s (0 = no filter).
    brake_on_pct, brake_off_pct : float
        Brake engages below -brake_on_pct and releases above -brake_off_pct (%, off <= on).
    throttle_on_pct, throttle_off_pct : float
        Throttle engages above throttle_on_pct and releases below throttle_off_pct (%, off <= on).
    throttle_rate_up, throttle_rate_down, brake_rate_up, brake_rate_down : float
        Pedal rate limits, % per second (inf = none). "up" applies the pedal, "down" releases it.
    tip_out_brake_delay_s : float
        No brake within this long of the throttle's release, s (0 = none; :func:`tip_out_interlock`).
    """
    if brake_off_pct > brake_on_pct or throttle_off_pct > throttle_on_pct:
        raise ValueError("hysteresis: the release threshold must not exceed the engage threshold")
    rates = [throttle_rate_up, throttle_rate_down, brake_rate_up, brake_rate_down]
    if min(rates) <= 0 or command_tau < 0 or tip_out_brake_delay_s < 0:
        raise ValueError("rate limits must be positive, command_tau and tip_out_brake_delay_s >= 0")
    p = np.zeros(N_APARAMS)
    p[A_ON] = 1.0 if enabled else 0.0
    p[A_TAU] = command_tau
    p[A_BRK_ON], p[A_BRK_OFF] = brake_on_pct, brake_off_pct
    p[A_THR_ON], p[A_THR_OFF] = throttle_on_pct, throttle_off_pct
    p[A_THR_UP], p[A_THR_DN], p[A_BRK_UP], p[A_BRK_DN] = (min(r, 1e12) for r in rates)
    p[A_TIPOUT] = tip_out_brake_delay_s
    return p


def from_config(cfg) -> np.ndarray:
    """The actuation-layer parameter vector of a scenario.

    Parameters
    ----------
    cfg : ActuationConfig or None
        :class:`ulmlpv.config.schema.ActuationConfig`; None or disabled: a pass-through.
    """
    if cfg is None or not cfg.enabled:
        return actuation_params(False)
    return actuation_params(
        True, cfg.command_tau, cfg.brake_on_pct, cfg.brake_off_pct, cfg.throttle_on_pct, cfg.throttle_off_pct,
        cfg.throttle_rate_up, cfg.throttle_rate_down, cfg.brake_rate_up, cfg.brake_rate_down,
        cfg.tip_out_brake_delay_s,
    )


def initial_state() -> np.ndarray:
    """[u_f, u_a, mode, t_off] at rest: no pedal, coasting, the throttle not applied for a long time."""
    st = np.zeros(N_ASTATE)
    st[S_TOFF] = LONG_AGO_S
    return st


@njit(cache=True)
def arbitrate(u_f, mode, brk_on, brk_off, thr_on, thr_off):
    """New mode (-1 brake, 0 coast, +1 throttle) and target pedal (%) for the filtered command u_f.

    Parameters
    ----------
    u_f : float
        Filtered command, % (signed).
    mode : float
        Mode of the previous sample (-1, 0, +1).
    brk_on, brk_off : float
        Brake from u_f < -brk_on until u_f > -brk_off, % (brk_off <= brk_on).
    thr_on, thr_off : float
        Throttle from u_f > thr_on until u_f < thr_off, % (thr_off <= thr_on).
    """
    if mode < 0.0:
        if u_f > -brk_off:
            mode = 1.0 if u_f > thr_on else 0.0
    elif mode > 0.0:
        if u_f < thr_off:
            mode = -1.0 if u_f < -brk_on else 0.0
    else:
        if u_f < -brk_on:
            mode = -1.0
        elif u_f > thr_on:
            mode = 1.0
    if mode < 0.0:
        return mode, min(u_f, 0.0)
    if mode > 0.0:
        return mode, max(u_f, 0.0)
    return mode, 0.0


@njit(cache=True)
def tip_out_interlock(mode, t_off, delay, u_a_prev, h):
    """Mode and time since the throttle was last applied: no brake within ``delay`` s of a throttle tip-out.

    ``t_off[k] = 0`` while the applied pedal is on the throttle (``u_a[k-1] > 0``), else
    ``t_off[k-1] + h``; the brake the arbitration (:func:`arbitrate`) asks for is engaged only once
    ``t_off >= delay`` (so ``delay = 0`` engages at once), and until then the mode is coast (0): the
    engine's drag has to take over from its drive torque before a friction brake is worth applying.
    A brake asked for after a longer coast is engaged at once, and an engaged brake is kept.

    Parameters
    ----------
    mode : float
        Mode the arbitration asks for this sample (-1 brake, 0 coast, +1 throttle).
    t_off : float
        Time since the throttle was last applied, s (state).
    delay : float
        Interlock time, s (>= 0).
    u_a_prev : float
        Pedal applied over the previous sample, % (signed).
    h : float
        Controller sample time, s.

    Returns
    -------
    (mode, t_off)
    """
    t_off = 0.0 if u_a_prev > 0.0 else t_off + h
    if mode < 0.0 and u_a_prev >= 0.0 and t_off < delay - 0.5 * h:
        return 0.0, t_off
    return mode, t_off


@njit(cache=True)
def rate_limit(u_a, target, h, thr_up, thr_dn, brk_up, brk_dn):
    """One sample of the pedal rate limits on the signed pedal; stops at zero when crossing it.

    Parameters
    ----------
    u_a : float
        Applied pedal of the previous sample, % (signed).
    target : float
        Target pedal of the arbitration, %.
    h : float
        Controller sample time, s.
    thr_up, thr_dn : float
        Throttle apply and release rates, %/s.
    brk_up, brk_dn : float
        Brake apply and release rates, %/s.
    """
    if u_a > 0.0 or (u_a == 0.0 and target > 0.0):
        lo, hi = -thr_dn * h, thr_up * h
    else:
        lo, hi = -brk_up * h, brk_dn * h
    un = u_a + min(max(target - u_a, lo), hi)
    if (u_a > 0.0 and un < 0.0) or (u_a < 0.0 and un > 0.0):
        return 0.0
    return un


@njit(cache=True)
def actuation_step(st, p, u_c, h):
    """Applied pedal (%) for command u_c (%); updates the state ``st`` = [u_f, u_a, mode] in place.

    Parameters
    ----------
    st : ndarray
        Layer state f8[N_ASTATE] (:func:`initial_state`), updated in place.
    p : ndarray
        Layer parameters (:func:`actuation_params`, ``A_*`` slots).
    u_c : float
        Controller command, %; saturated to +-PEDAL_LIMIT_PCT first.
    h : float
        Controller sample time, s.
    """
    u_c = min(max(u_c, -PEDAL_LIMIT_PCT), PEDAL_LIMIT_PCT)
    if p[A_ON] <= 0.0:
        st[S_UF] = u_c
        st[S_UA] = u_c
        return u_c
    tau = p[A_TAU]
    if tau > 0.0:
        st[S_UF] += (1.0 - math.exp(-h / tau)) * (u_c - st[S_UF])
    else:
        st[S_UF] = u_c
    mode, target = arbitrate(st[S_UF], st[S_MODE], p[A_BRK_ON], p[A_BRK_OFF], p[A_THR_ON], p[A_THR_OFF])
    if p[A_TIPOUT] > 0.0:
        mode, st[S_TOFF] = tip_out_interlock(mode, st[S_TOFF], p[A_TIPOUT], st[S_UA], h)
        if mode == 0.0:
            target = 0.0
    st[S_MODE] = mode
    st[S_UA] = rate_limit(st[S_UA], target, h, p[A_THR_UP], p[A_THR_DN], p[A_BRK_UP], p[A_BRK_DN])
    return st[S_UA]
