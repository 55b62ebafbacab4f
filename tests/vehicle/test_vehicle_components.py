"""Unit tests of the plant components, presets and the plant interface."""

import textwrap

import numpy as np
import pytest

from ulmlpv.errors import ConfigError
from ulmlpv.vehicle import (
    TruthPlant,
    Vehicle,
    brakes,
    engine,
    gearbox,
    load_plant_class,
    load_preset,
    presets,
    resistance,
    sensors,
    tyre,
)
from ulmlpv.vehicle import torque_converter as tc
from ulmlpv.vehicle.numerics import lu_solve, solve4


def fd(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_magic_formula_peak_and_slope():
    k = np.linspace(-1, 1, 4001)
    f = np.array([tyre.magic_formula(kk, 4000.0, 1.1, 10.0, 1.9, 0.97)[0] for kk in k])
    assert f.max() == pytest.approx(1.1 * 4000.0, rel=1e-4)
    assert np.all(np.sign(f[k != 0]) == np.sign(k[k != 0]))
    for kk in (-0.3, 0.02, 0.15, 0.6):
        _, d = tyre.magic_formula(kk, 4000.0, 1.1, 10.0, 1.9, 0.97)
        assert d == pytest.approx(fd(lambda q: tyre.magic_formula(q, 4000.0, 1.1, 10.0, 1.9, 0.97)[0], kk), rel=1e-5)
    assert tyre.magic_formula(0.1, -5.0, 1.1, 10, 1.9, 0.97) == (0.0, 0.0)


def test_slip_ratio_has_a_low_speed_floor():
    k, dkw, dkv = tyre.slip_ratio(0.0, 0.3, 0.0, 0.5)
    assert k == 0.0 and np.isfinite(dkw) and np.isfinite(dkv)
    k, _, dkv = tyre.slip_ratio(60.0, 0.3, 20.0, 0.5)
    assert k == pytest.approx(-0.1) and dkv == pytest.approx(fd(lambda v: tyre.slip_ratio(60.0, 0.3, v, 0.5)[0], 20.0))


def test_normal_loads_shift_forward_when_braking():
    f0 = tyre.normal_loads(1500.0, 9.81, 1.0, 0.0, 0.5, 0.5, 2.8)
    fb = tyre.normal_loads(1500.0, 9.81, 1.0, -9.0, 0.5, 0.5, 2.8)
    assert sum(f0) == pytest.approx(sum(fb)) and fb[0] > f0[0] > fb[1]


def test_converter_torques_and_partials():
    p = load_preset("sedan")["torque_converter"]
    sr = np.array(p["speed_ratio"], float)
    tr = np.array(p["torque_ratio"], float)
    cap = 4e-3 * np.array(p["capacity_shape"], float)
    n = len(sr)
    f = lambda we, wt: tc.fluid_torques(we, wt, sr, tr, cap, n, 1.0)  # noqa: E731
    tp, tt, *_ = f(200.0, 0.0)
    assert tp == pytest.approx(4e-3 * 200 ** 2) and tt == pytest.approx(tr[0] * tp)
    assert f(200.0, 200.0)[0] == pytest.approx(0.0, abs=1e-9)
    assert f(200.0, 220.0)[0] < 0.0  # overrun: the wheels drive the engine
    for we, wt in ((200.0, 50.0), (300.0, 250.0), (150.0, 160.0)):
        _, _, dpe, dpt, dte, dtt = f(we, wt)
        assert dpe == pytest.approx(fd(lambda q, wt=wt: f(q, wt)[0], we), rel=1e-4, abs=1e-6)
        assert dpt == pytest.approx(fd(lambda q, we=we: f(we, q)[0], wt), rel=1e-4, abs=1e-6)
        assert dtt == pytest.approx(fd(lambda q, we=we: f(we, q)[1], wt), rel=1e-4, abs=1e-6)
    assert tc.lockup_torque(5.0, 500.0, 10.0)[0] > 0 > tc.lockup_torque(-5.0, 500.0, 10.0)[0]


def test_engine_full_pedal_gives_the_published_curve():
    cfg = load_preset("sedan")["engine"]
    w = np.array(cfg["full_load"]["rpm"], float) * 2 * np.pi / 60
    t = np.array(cfg["full_load"]["torque_nm"], float)
    fr = cfg["friction"]
    pm = cfg["pedal_map"]
    frac_tab = np.array(pm["fraction"], float).ravel()
    for wk, tk in zip(w, t):
        tfr, _ = engine.friction_torque(wk, fr["c0_nm"], fr["c1_nm_per_rads"], fr["c2_nm_per_rads2"])
        frac = engine.pedal_fraction(100.0, wk, np.array(pm["pedal_pct"], float), len(pm["pedal_pct"]),
                                     np.array(pm["rpm"], float), len(pm["rpm"]), frac_tab)
        tfl = engine.full_load_torque(wk, w, t, len(w))
        assert frac * (tfl + tfr) - tfr == pytest.approx(tk)
    assert engine.idle_governor(50.0, 78.0, 3.0, 90.0, 30.0) == (90.0, 0.0)  # clipped
    assert engine.idle_governor(120.0, 78.0, 3.0, 90.0, 30.0) == (0.0, 0.0)  # fuel cut
    assert engine.limiter_factor(100.0, 100.0, 5.0) == 0.0 and engine.limiter_factor(90.0, 100.0, 5.0) == 1.0


def test_gearbox_schedule_and_shift_profile():
    cfg = load_preset("sedan")
    gb, dl, ty = cfg["gearbox"], cfg["driveline"], cfg["tyre"]
    ped = np.array(gb["schedule"]["pedal_pct"], float)
    up, dn = gearbox.schedule_tables(gb["ratios"], dl["final_drive"], ty["radius_m"], ped,
                                     gb["schedule"]["upshift_rpm"], gb["schedule"]["downshift_rpm"])
    n = len(gb["ratios"])
    args = (n, up.ravel(), dn.ravel(), ped, len(ped))
    assert gearbox.desired_gear(1, 0.5 * up[0, 2], 25.0, *args) == 1
    assert gearbox.desired_gear(1, 1.01 * up[0, 2], 25.0, *args) == 2
    assert gearbox.desired_gear(8, 30.0, 0.0, *args) == 8
    assert gearbox.desired_gear(8, 30.0, 100.0, *args) < 6  # kick-down skips gears
    assert gearbox.desired_gear(8, 0.1, 0.0, *args) == 1    # braking to a stop
    assert gearbox.shift_torque_factor(0.0, 0.3, 0.4) == 1.0
    assert gearbox.shift_torque_factor(0.15, 0.3, 0.4) == pytest.approx(0.4)


def test_brakes_resistance_sensors():
    pm = load_preset("sedan")["brakes"]["pedal_map"]
    ped, pr = np.array(pm["pedal_pct"], float), np.array(pm["pressure_frac"], float)
    vals = [brakes.pedal_to_pressure(u, ped, pr, len(ped)) for u in np.linspace(0, 100, 51)]
    assert vals[0] == 0.0 and vals[-1] == 1.0 and np.all(np.diff(vals) >= 0)
    assert np.all(np.diff(vals[:25]) <= np.diff(vals[25:50]) + 1e-12)  # progressive
    assert brakes.abs_limit(5000.0, 1.0, 4000.0, 0.3, 0.97) == pytest.approx(0.97 * 1200.0)
    assert brakes.friction_torque(1000.0, 0.0, 0.05) == (0.0, 1000.0 / 0.05)
    assert resistance.aero_force(20.0, 5.0, 1.2, 0.3, 2.0)[0] == pytest.approx(0.5 * 1.2 * 0.3 * 2.0 * 625.0)
    assert resistance.aero_force(0.0, -5.0, 1.2, 0.3, 2.0)[0] < 0.0  # tail wind pushes
    assert resistance.rolling_force(0.0, 15000.0, 0.01, 0.0, 0.1)[0] == 0.0
    assert sensors.quantise(0.0149, 0.01) == pytest.approx(0.01) and sensors.quantise(0.3, 0.0) == 0.3


def test_lu_solve_matches_numpy():
    rng = np.random.default_rng(0)
    for n in (1, 4, 11):
        for _ in range(20):
            a = rng.normal(size=(n, n)) + n * np.eye(n)
            b = rng.normal(size=n)
            x = b.copy()
            assert lu_solve(a.copy(), x) is None
            assert np.allclose(x, np.linalg.solve(a, b), rtol=1e-12, atol=1e-14)
    a = rng.normal(size=(4, 4)) + 4 * np.eye(4)
    b = rng.normal(size=4)
    x4, xn = b.copy(), b.copy()
    assert solve4(a.copy(), x4) is None and lu_solve(a.copy(), xn) is None
    assert np.array_equal(x4, xn)  # the same elimination, the size a constant
    # pivoting: a zero leading entry
    a = np.array([[0.0, 1.0], [1.0, 0.0]])
    x = np.array([2.0, 3.0])
    lu_solve(a, x)
    assert np.array_equal(x, [3.0, 2.0])


def test_presets_and_overrides():
    assert {"sedan", "bmw_m8"} <= set(presets())
    veh = Vehicle.from_preset("sedan", payload_kg=300, engine__idle_rpm=800)
    assert veh.mass == pytest.approx(1845.0)
    assert veh.cfg["engine"]["idle_rpm"] == 800
    with pytest.raises(ConfigError, match="unknown vehicle preset"):
        Vehicle.from_preset("tractor")
    with pytest.raises(ConfigError, match="unknown vehicle override"):
        Vehicle.from_preset("sedan", wheels=3)
    with pytest.raises(ConfigError, match="unknown vehicle parameter"):
        Vehicle.from_preset("sedan", engine__turbo_psi=20)
    with pytest.raises(ConfigError, match="outside"):
        Vehicle.from_preset("sedan", mass_kg=-5)
    with pytest.raises(ConfigError, match="number"):
        Vehicle.from_preset("sedan", aero__c_d="low")
    with pytest.raises(ConfigError, match="gear_lock"):
        Vehicle.from_preset("sedan", gear_lock=11)


def test_vehicle_wrapper_steps_and_measures():
    veh = Vehicle.from_preset("sedan", seed=4)
    assert isinstance(veh, TruthPlant)
    m0 = veh.reset(20.0)
    assert m0.gear >= 5 and m0.v == pytest.approx(20.0, abs=0.1)
    for _ in range(2000):
        m = veh.step(20.0, 1e-3)
    assert m.t == pytest.approx(2.0) and 15 < m.v < 25 and m.engine_speed > 50
    assert abs(m.v - m.v_true) < 0.2  # noise 0.02 m/s + quantisation
    with pytest.raises(ConfigError):
        veh.step(10.0, 0.0)
    with pytest.raises(ConfigError):
        veh.reset(-3.0)


def test_load_plant_class(tmp_path, monkeypatch):
    (tmp_path / "myplants.py").write_text(textwrap.dedent("""
        class Good:
            def reset(self, v0=0.0): pass
            def step(self, u, dt): pass
        class NoStep:
            def reset(self, v0=0.0): pass
        thing = 3
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    assert load_plant_class("myplants:Good").__name__ == "Good"
    for spec, msg in (("myplants", "look like"), ("nosuchmod_xyz:A", "cannot import"),
                      ("myplants:Missing", "no attribute"),
                      ("myplants:NoStep", "lacks step"), ("myplants:thing", "not a class")):
        with pytest.raises(ConfigError, match=msg):
            load_plant_class(spec)
