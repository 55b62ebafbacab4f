"""The run-time controller kernel: scheduling from measurements, shift-aware ULM, alpha following the pedal gain."""

import numpy as np
import pytest

from ulmlpv.boundary import M_AM, M_EXTRA, M_GEAR, M_SHIFT, M_UPREV, M_VM, M_VREF, M_WE
from ulmlpv.design import scheduled as S
from ulmlpv.design.scheduled import GainTables, KernelController, UlmRuntime, VertexControllers, pack_params

H = 0.01


def _ctrl(b=30.0, **kw):
    nv = 4
    tables = GainTables(np.array([0.0, 100.0]), np.array([0.0, 100.0]), np.full((2, 2), b),
                        np.array([0.0, 100.0]), np.full(2, b))
    K = VertexControllers(np.zeros((nv, 1, 1)), np.zeros((nv, 1)), np.zeros((nv, 1)), np.zeros(nv),
                          [[1.0, 200.0], [0.0, 50.0]])
    p = pack_params(K, tables, h=H, ulm=UlmRuntime(phi=0.9, **kw), alpha=5.0)
    return KernelController("t", H, p)


def _step(c, cs, a_m, gear=3.0, shift=0.0, u_prev=10.0, u_nom=10.0):
    out = np.zeros(1 + len(c.out_names))
    meas = np.zeros(M_EXTRA + 1)
    meas[M_VREF], meas[M_VM], meas[M_AM], meas[M_GEAR], meas[M_WE] = 10.0, 10.0, a_m, gear, 200.0
    meas[M_UPREV], meas[M_SHIFT], meas[M_EXTRA] = u_prev, shift, u_nom
    c.kernel(cs, c.params, meas, out)
    return dict(zip(("u",) + c.out_names, out))


def test_scheduling_uses_measurements_with_hysteresis():
    """b from the previous applied pedal (throttle table at (max(u, floor), v_m), brake table at max(-u, floor)),
    the side kept inside the hysteresis band; P_d = v_m; both clipped to the box."""
    pedal, speed = np.array([0.0, 50.0, 100.0]), np.array([0.0, 20.0, 40.0])
    tables = GainTables(pedal, speed, 10.0 + pedal[:, None] + 0.5 * speed[None, :], pedal, 50.0 + 0.25 * pedal)
    nv = 4
    K = VertexControllers(np.zeros((nv, 1, 1)), np.zeros((nv, 1)), np.zeros((nv, 1)), np.zeros(nv),
                          [[1.0, 200.0], [0.0, 30.0]])
    p = pack_params(K, tables, h=H, band=0.5, u_floor=5.0)
    c = KernelController("t", H, p)
    cs = c.initial_state(10.0)
    assert S.scheduling_point(cs, p, 20.0, 12.0).tolist() == [10.0 + 20.0 + 6.0, 12.0]
    assert S.scheduling_point(cs, p, 2.0, 12.0)[0] == 10.0 + 5.0 + 6.0  # the floor
    assert S.scheduling_point(cs, p, -0.2, 12.0)[0] == 10.0 + 5.0 + 6.0  # inside the band: still throttle
    assert S.scheduling_point(cs, p, -30.0, 50.0).tolist() == [50.0 + 7.5, 30.0]  # brake; v_m clipped to the box
    assert S.scheduling_point(cs, p, 0.2, 12.0)[0] == 50.0 + 1.25  # inside the band: still brake
    assert cs[c.nx + S.S_MODE] == -1.0


def test_estimate_is_held_during_a_shift_and_hold_time_after():
    c = _ctrl(shift_hold=0.2)
    cs = c.initial_state(10.0)
    for _ in range(50):
        _step(c, cs, 0.0)
    before = _step(c, cs, 0.0)["delta_hat"]
    # torque interruption: the accelerometer drops by 1.5 m/s^2 while the TCU flags the shift
    during = [_step(c, cs, -1.5, gear=4.0, shift=1.0) for _ in range(30)]
    assert all(d["delta_hat"] == before and d["ulm_hold"] == 1.0 for d in during)
    after = [_step(c, cs, -1.5, gear=4.0) for _ in range(30)]
    held = [d["ulm_hold"] for d in after]
    assert held[:20] == [1.0] * 20 and held[21:] == [0.0] * 9  # 0.2 s after the flag drops
    assert after[-1]["delta_hat"] < before - 1.0  # then the estimate follows the measurement again
    # without shift awareness the same interruption goes straight into the estimate
    c0 = _ctrl()
    cs0 = c0.initial_state(10.0)
    for _ in range(50):
        _step(c0, cs0, 0.0)
    assert _step(c0, cs0, -1.5, gear=4.0, shift=1.0)["delta_hat"] < before - 1.0


def test_a_gear_change_alone_starts_the_hold():
    c = _ctrl(shift_hold=0.1)
    cs = c.initial_state(10.0)
    for _ in range(20):
        _step(c, cs, 0.0)
    assert _step(c, cs, -1.0, gear=4.0)["ulm_hold"] == 1.0


def test_alpha_following_the_gain_keeps_the_ulm_gain_b_over_m_alpha():
    """u_ULM reacts to an acceleration error by -da/alpha_pct with alpha_pct = r b/m: the pedal it asks
    for moves the force by -m da / r whatever the gain b (so the loop gain is 1/r)."""
    r, m = 2.0, 1500.0
    forces = []
    for b in (20.0, 80.0):
        c = _ctrl(b=b, alpha_gain_ratio=r, mass=m)
        cs, cs2 = c.initial_state(10.0), c.initial_state(10.0)
        u0 = _step(c, cs, 0.0)["u_ulm"]
        u1 = _step(c, cs2, 0.3)["u_ulm"]
        forces.append(b * (u1 - u0))
    np.testing.assert_allclose(forces, [-m * 0.3 / r] * 2, rtol=1e-12)


def test_shift_release_turns_the_end_of_the_hold_into_a_ramp_of_u_ulm():
    """Without a release the estimate (and u_ULM) steps when the hold ends; with one the largest
    change of u_ULM per sample after the hold is a fraction of that step."""
    jumps = {}
    for release in (0.0, 0.5):
        c = _ctrl(shift_hold=0.1, shift_release=release)
        cs = c.initial_state(10.0)
        for _ in range(50):
            _step(c, cs, 0.0)
        [_step(c, cs, 2.0, gear=4.0, shift=1.0) for _ in range(20)]  # the shift's overshoot in a_m
        after = [_step(c, cs, 2.0, gear=4.0)["u_ulm"] for _ in range(80)]
        jumps[release] = np.max(np.abs(np.diff(after)))
        assert abs(after[-1] - after[-2]) < 0.05 * jumps.get(0.0, np.inf)  # settled on the live estimate
    assert jumps[0.5] < 0.2 * jumps[0.0]


def test_a_negative_shift_release_is_refused():
    with pytest.raises(ValueError, match="shift_release"):
        _ctrl(shift_hold=0.1, shift_release=-0.1)


def _rho_b_side_changes(**kw):
    """rho_b of the LPV matrices: 40 samples of throttle (gain 30), 60 of brake (gain 90), 60 of throttle."""
    pedal, speed = np.array([0.0, 100.0]), np.array([0.0, 100.0])
    tables = GainTables(pedal, speed, np.full((2, 2), 30.0), pedal, np.full(2, 90.0))
    nv = 4
    K = VertexControllers(np.zeros((nv, 1, 1)), np.zeros((nv, 1)), np.zeros((nv, 1)), np.zeros(nv),
                          [[1.0, 200.0], [0.0, 50.0]])
    p = pack_params(K, tables, h=H, **kw)
    c = KernelController("t", H, p)
    cs = c.initial_state(10.0)
    return np.array([_step(c, cs, 0.0, u_prev=-20.0 if 40 <= k < 100 else 20.0)["rho_b"] for k in range(160)])


def test_the_lpv_gain_filter_takes_a_rise_of_b_at_once_and_a_fall_as_a_first_order_lag():
    raw = _rho_b_side_changes()
    assert np.all(raw[:40] == 30.0) and np.all(raw[40:100] == 90.0) and np.all(raw[100:] == 30.0)  # steps
    tau = 0.2
    f = _rho_b_side_changes(gain_tau=tau)
    assert np.all(f[:40] == 30.0)  # started at the first sample's b, not at 0
    assert np.all(f[40:100] == 90.0)  # throttle -> brake: the larger gain from the first brake sample
    k = np.arange(1, 61)
    np.testing.assert_allclose(f[100:], 30.0 + 60.0 * np.exp(-H * k / tau), rtol=1e-12)  # brake -> throttle
    with pytest.raises(ValueError, match="gain_tau"):
        _rho_b_side_changes(gain_tau=-1.0)


def test_header_slots_are_distinct_and_inside_the_header():
    """Two features once took the same slot (a shift-release time written over a table offset)."""
    named = {k: v for k, v in vars(S).items() if k.startswith("H_") and isinstance(v, int) and k != "H_OFF"}
    offsets = {k: S.H_OFF + v for k, v in vars(S).items() if k.startswith("O_") and isinstance(v, int)}
    assert len(offsets) == S.N_OFFSETS
    slots = list(named.values()) + list(offsets.values())
    assert len(slots) == len(set(slots)), sorted(slots)
    assert all(0 <= v < S.HEADER for v in slots)
