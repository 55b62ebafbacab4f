"""The identified nominal model (paper eqs. 10-15) against the truth plant."""

import json

import numpy as np
import pytest

from ulmlpv.errors import ConfigError
from ulmlpv.simulation import random_profile
from ulmlpv.vehicle import NominalModel, Vehicle, identify_nominal
from ulmlpv.vehicle.identification import steady_state_map


@pytest.fixture(scope="module")
def bench():
    veh = Vehicle.from_preset("sedan")
    return veh, identify_nominal(veh)


def test_steady_state_force_reproduced_over_the_envelope(bench):
    veh, nom = bench
    rng = np.random.default_rng(7)
    n = 150
    us, vs = rng.uniform(0, 100, n), rng.uniform(0, nom.v[-1], n)
    truth = np.array([steady_state_map(veh, [v], [u])[0, 0] for u, v in zip(us, vs)]) + nom.resistance(vs)
    fs = float(np.ptp(nom.F_t_table))
    err = np.abs(nom.F_t(us, vs) - truth) / fs
    rms, p95, worst = np.sqrt(np.mean(err ** 2)), np.percentile(err, 95), err.max()
    print(f"F_t error over the envelope (FS {fs:.0f} N): rms {100 * rms:.2f} %, p95 {100 * p95:.2f} %, "
          f"max {100 * worst:.2f} %, within 5 %: {100 * np.mean(err <= 0.05):.1f} % of points")
    assert rms <= 0.025
    assert p95 <= 0.05
    # the brake side: the table against fresh bench runs at another speed
    ub = np.array([15.0, 35.0, 55.0])
    fb = steady_state_map(veh, [15.0], -ub)[:, 0] - steady_state_map(veh, [15.0], [0.0])[0, 0]
    assert np.max(np.abs(nom.F_b(ub) - fb)) / np.ptp(nom.F_b_table) <= 0.05


def test_actuator_time_constant_and_gains_are_plausible(bench):
    _, nom = bench
    assert 0.05 <= nom.T <= 0.4
    assert 0.05 <= nom.meta["T_throttle"] <= 0.4 and 0.05 <= nom.meta["T_brake"] <= 0.4
    for kind in ("secant", "slope"):
        r = nom.gain_ranges(1.0, 35.0, kind=kind)
        assert 0.0 <= r["A_t"][0] < r["A_t"][1] < 1000.0
        assert 0.0 <= r["A_b"][0] < r["A_b"][1] < 1000.0
        assert r["P_d"] == (1.0, 35.0)
    assert nom.gain_ranges(1.0, 35.0)["A_t"][0] > 0.0
    assert nom.F_t(0.0, 20.0) < 0.0  # coast force: engine drag and rolling resistance


def test_pedal_for_force_inverts_the_characteristics(bench):
    _, nom = bench
    v = np.linspace(0.5, 38.0, 40)
    for u in (3.0, 27.0, 64.0, 99.0):
        F = nom.force(np.full_like(v, u), v)
        back = nom.pedal_for_force(F, v)
        flat = np.abs(nom.throttle_gain(u, v, "slope")) < 1e-2  # plateaus have many pre-images
        assert np.allclose(nom.force(back, v), F, atol=1.0)
        assert np.allclose(back[~flat], u, atol=0.05)
    for ub in (5.0, 30.0, 60.0):
        F = nom.force(np.full_like(v, -ub), v)
        assert np.allclose(nom.pedal_for_force(F, v), -ub, atol=0.05)
    assert nom.pedal_for_force(1e6, 10.0) == 100.0
    assert nom.pedal_for_force(-1e6, 10.0) == -100.0


def test_u_nomref_reproduces_v_ref_through_the_nominal_model(bench):
    _, nom = bench
    prof = random_profile(5, duration=90.0, dt=0.001, v_min=3.0, v_max=30.0)
    u = nom.u_nomref(prof.v, prof.a, prof.jerk)
    assert np.all(np.abs(u) <= 100.0)
    v, _ = nom.simulate(u[:-1], 0.001, prof.v[0])
    err = np.abs(v - prof.v)
    print(f"nominal open loop on u_nomref: max |v - v_ref| {err.max():.4f} m/s")
    assert err.max() < 0.05
    # without the lag compensation the same model misses by much more
    u0 = nom.pedal_for_force(nom.mass * prof.a + nom.resistance(prof.v), prof.v)
    v0, _ = nom.simulate(u0[:-1], 0.001, prof.v[0])
    assert np.abs(v0 - prof.v).max() > 2 * err.max()


def test_serialisation_round_trips_without_pickle(bench, tmp_path):
    _, nom = bench
    for suffix in (".json", ".npz"):
        back = NominalModel.load(nom.save(tmp_path / f"nom{suffix}"))
        assert back.T == nom.T and np.array_equal(back.F_t_table, nom.F_t_table)
        assert back.meta["T_brake"] == nom.meta["T_brake"]
    json.loads((tmp_path / "nom.json").read_text())
    with np.load(tmp_path / "nom.npz", allow_pickle=False) as z:
        assert "F_t_table" in z.files


def test_state_space_of_eq15(bench):
    _, nom = bench
    a, b, c = nom.matrices(50.0, 120.0, 20.0)
    assert a.shape == (4, 4) and b.shape == (4, 1) and c.shape == (1, 4)
    assert a[0, 0] == pytest.approx(-0.5 * nom.rho_air * nom.c_d * nom.area * 20.0 / nom.mass)
    assert a[2, 2] == a[3, 3] == pytest.approx(-1 / nom.T)
    assert b[2, 0] == pytest.approx(50.0 / nom.T) and b[3, 0] == pytest.approx(120.0 / nom.T)


def test_rolling_resistance_option_moves_force_into_the_resistance():
    veh = Vehicle.from_preset("sedan")
    grid = dict(v_grid=[5.0, 15.0, 25.0], u_grid=np.linspace(0, 100, 6), u_b_grid=np.linspace(0, 100, 3))
    aero = identify_nominal(veh, **grid)
    roll = identify_nominal(veh, include_rolling=True, **grid)
    shift = roll.F_t_table - aero.F_t_table
    assert np.allclose(shift, veh.cfg["rolling"]["crr0"] * veh.mass * 9.81, rtol=0.02)
    assert np.allclose(roll.force(20.0, 15.0) - roll.resistance(15.0), aero.force(20.0, 15.0) - aero.resistance(15.0))


def test_config_errors():
    good = dict(mass=1500, rho_air=1.2, c_d=0.3, area=2.2, T=0.2, u_t=[0, 100], v=[0, 40],
                F_t_table=[[-100, -300], [5000, 3000]], u_b=[0, 100], F_b_table=[0, -12000])
    NominalModel.from_dict(good)
    for bad in (dict(T=-1), dict(F_t_table=[[0, 0], [-5, 0]]), dict(u_t=[0, 50]), dict(F_b_table=[0, 5])):
        with pytest.raises(ConfigError):
            NominalModel.from_dict({**good, **bad})
    with pytest.raises(ConfigError, match="missing"):
        NominalModel.from_dict({k: v for k, v in good.items() if k != "T"})
    with pytest.raises(ConfigError, match="kind"):
        NominalModel.from_dict(good).throttle_gain(10, 10, kind="tangent")
    with pytest.raises(ConfigError):
        identify_nominal(object())
