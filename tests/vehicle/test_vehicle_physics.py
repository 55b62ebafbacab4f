"""Proving-ground figures of the presets, against published bands (data/vehicles/SOURCES.md)."""

import numpy as np
import pytest

from ulmlpv.errors import ConfigError
from ulmlpv.simulation import PIDriver, constant_profile, cycle_names, drive_cycle, simulate, time_outside_band
from ulmlpv.vehicle import Vehicle
from ulmlpv.vehicle.identification import run_open_loop

KMH = 1 / 3.6


def zero_to_100(veh, dt=1e-3):
    r = run_open_loop(veh, 100.0, 20.0, dt=dt)
    k = np.argmax(r["v"] >= 100 * KMH)
    assert r["v"][k] >= 100 * KMH, "never reached 100 km/h"
    return r["t"][k]


def test_zero_to_100_in_published_band(vehicles, preset):
    veh = vehicles[preset]
    lo, hi = veh.cfg["published"]["zero_to_100_band_s"]
    t100 = zero_to_100(veh)
    print(f"{preset}: 0-100 km/h {t100:.2f} s (band {lo}-{hi})")
    assert lo <= t100 <= hi


def test_top_speed_in_published_band(vehicles, preset):
    veh = vehicles[preset]
    lo, hi = veh.cfg["published"]["top_speed_band_kmh"]
    r = run_open_loop(veh, 100.0, 150.0, v0=150 * KMH)
    v_end = r["v"][-1] / KMH
    # settled: less than 0.5 km/h change over the last 10 s
    assert abs(v_end - r["v"][-10000] / KMH) < 0.5
    print(f"{preset}: top speed {v_end:.1f} km/h (band {lo}-{hi})")
    assert lo <= v_end <= hi


def test_coast_down_from_100(vehicles, preset):
    r = run_open_loop(vehicles[preset], 0.0, 3.0, v0=100 * KMH)
    decel = -np.mean(r["a"][200:2000])  # first ~2 s after the torque lag has settled
    print(f"{preset}: coast-down at 100 km/h {decel:.3f} m/s^2")
    assert 0.4 <= decel <= 0.7


def test_full_brake_stopping_distance(vehicles, preset):
    r = run_open_loop(vehicles[preset], -100.0, 6.0, v0=100 * KMH)
    k = np.argmax(r["v"] <= 0.0)
    assert r["v"][k] == 0.0
    dist = r["pos"][k]
    print(f"{preset}: stopping distance from 100 km/h {dist:.2f} m, peak decel {-r['a'].min():.2f} m/s^2")
    assert 35.0 <= dist <= 42.0
    assert -r["a"].min() < 1.2 * 9.81  # no spikes beyond what the tyres can give
    assert np.all(r["v"][k:] == 0.0)    # held, no rebound, no negative speed


@pytest.mark.parametrize("kmh", [60, 100])
def test_constant_speed_at_most_one_shift_per_minute(vehicles, preset, kmh):
    prof = constant_profile(kmh * KMH, 240.0)
    res = simulate(vehicles[preset], PIDriver(), prof, seed=3)
    g = res["gear"][res["t"] >= 30.0]
    shifts = int(np.sum(np.diff(g) != 0))
    per_min = shifts / ((len(g) - 1) * 0.01 / 60.0)
    e = res["e"][res["t"] >= 30.0]
    print(f"{preset}: {kmh} km/h gear {int(g[-1])}, {per_min:.2f} shifts/min, |e| max {np.abs(e).max():.3f}")
    assert per_min <= 1.0
    assert np.abs(e).max() < 0.5


@pytest.mark.parametrize("cycle", cycle_names())
def test_pi_driver_follows_every_cycle(vehicles, preset, cycle):
    prof = drive_cycle(cycle)
    res = simulate(vehicles[preset], PIDriver(), prof, seed=11)
    assert not res.diverged
    ts, vs = prof.source
    out = time_outside_band(res["t"], res["v"], ts, vs)
    print(f"{preset} {cycle}: outside +-2 mph/+-1 s band {100 * out:.2f} % of the time, max |e| "
          f"{np.abs(res['e']).max():.2f} m/s")
    assert out <= 0.02


def test_standstill_under_brake_holds_without_chatter(vehicles):
    veh = vehicles["sedan"]
    for grade in (0.0, 0.10, -0.10):
        r = run_open_loop(veh, -40.0, 6.0, v0=2.0, grade=grade)
        k = np.argmax(r["v"] == 0.0)
        assert r["v"][k] == 0.0 and r["t"][k] < 2.0
        assert np.all(r["v"][k:] == 0.0), f"moved while held on grade {grade}"
        assert r["v"].min() >= 0.0
        assert np.all(np.abs(r["a"][k + 1:]) == 0.0)


def test_brake_release_on_hill_rolls_back_only_without_brake(vehicles):
    veh = vehicles["sedan"]
    u = np.r_[np.full(3000, -30.0), np.full(3000, 0.0)]
    r = run_open_loop(veh, u, 6.0, v0=0.0, grade=0.25)   # 25 % is more than creep can climb
    assert np.all(r["v"][1000:3000] == 0.0)
    assert r["v"][-1] < -0.1  # rolls back once the brake is released


def test_accelerometer_includes_grade(vehicles):
    veh = vehicles["sedan"]
    grade = 0.05
    r = run_open_loop(veh, 0.0, 2.0, v0=0.0, grade=grade)
    u = np.r_[np.full(2000, -60.0)]
    r = run_open_loop(veh, u, 2.0, v0=0.0, grade=grade)  # held at rest on the hill
    g_sin = 9.81 * np.sin(np.arctan(grade))
    assert r["a"][-1] == 0.0
    assert r["a_m"][-1] == pytest.approx(g_sin, rel=1e-6)


def test_gear_lock_holds_the_gear():
    veh = Vehicle.from_preset("sedan", gear_lock=3)
    r = run_open_loop(veh, 100.0, 8.0, v0=10.0)
    assert np.all(r["gear"] == 3)
    veh.lock_gear(None)
    r = run_open_loop(veh, 100.0, 8.0, v0=10.0)
    assert len(set(r["gear"])) > 1


def test_payload_and_head_wind_cost_performance():
    base = zero_to_100(Vehicle.from_preset("sedan"))
    heavy = zero_to_100(Vehicle.from_preset("sedan", payload_kg=400))
    assert heavy > base * 1.12
    calm = run_open_loop(Vehicle.from_preset("sedan"), 0.0, 2.0, v0=25.0)
    windy = run_open_loop(Vehicle.from_preset("sedan"), 0.0, 2.0, v0=25.0, wind=10.0)
    tail = run_open_loop(Vehicle.from_preset("sedan"), 0.0, 2.0, v0=25.0, wind=-10.0)
    assert windy["a"][500:].mean() < calm["a"][500:].mean() < tail["a"][500:].mean()


def test_low_friction_road_lengthens_braking():
    dry = run_open_loop(Vehicle.from_preset("sedan"), -100.0, 8.0, v0=20.0)
    wet = run_open_loop(Vehicle.from_preset("sedan", mu=0.5), -100.0, 12.0, v0=20.0)
    d_dry = dry["pos"][np.argmax(dry["v"] <= 0)]
    d_wet = wet["pos"][np.argmax(wet["v"] <= 0)]
    assert 1.8 < d_wet / d_dry < 2.6


def test_coarser_plant_step_gives_the_same_car():
    veh = Vehicle.from_preset("sedan")
    t1, t5 = zero_to_100(veh, 1e-3), zero_to_100(veh, 5e-3)
    assert abs(t5 - t1) / t1 < 0.03


def test_shift_interrupts_torque():
    r = run_open_loop(Vehicle.from_preset("sedan"), 100.0, 6.0)
    k = np.flatnonzero(np.diff(r["gear"]) > 0)[0]  # first up-shift
    before = r["a"][k - 100:k].mean()
    during = r["a"][k + 50:k + 200].min()
    assert during < 0.6 * before


def test_hunting_schedule_is_refused():
    with pytest.raises(ConfigError, match="hunt"):
        Vehicle.from_preset("sedan", gearbox__schedule={"pedal_pct": [0, 100], "upshift_rpm": [1500, 6000],
                                                        "downshift_rpm": [1400, 5000]})
