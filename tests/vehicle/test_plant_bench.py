"""Identification of a plant that is not the built-in kernel, through reset/step only."""

import time

import numpy as np
import pytest
from plants.shiftcar import F_BRAKE_MAX, T_ACT, ShiftCar, ShiftCarNoMass

from ulmlpv.errors import ConfigError
from ulmlpv.vehicle import Vehicle, identify_nominal
from ulmlpv.vehicle.bench import PlantBench, fit_drag
from ulmlpv.vehicle.identification import steady_state_map


@pytest.fixture(scope="module")
def shiftcar_nominal():
    t0 = time.perf_counter()
    nom = identify_nominal(ShiftCar())
    return nom, time.perf_counter() - t0


def test_lag_and_settle_time_come_from_the_step_tests(shiftcar_nominal):
    nom, seconds = shiftcar_nominal
    print(f"ShiftCar identified in {seconds:.2f} s ({nom.meta['plant_steps']} plant steps, "
          f"{nom.meta['test_points']} bench points, settle {nom.meta['settle_s']} s)")
    assert abs(nom.meta["T_throttle"] - T_ACT) <= 2e-3 and abs(nom.meta["T_brake"] - T_ACT) <= 2e-3
    assert nom.meta["settle_s"] == pytest.approx(0.3)  # 10 T, floored at 0.3 s
    assert nom.meta["test_points"] == 505 and "reset/step" in nom.meta["bench"]


def test_identified_model_predicts_fresh_open_loop_runs(shiftcar_nominal):
    """Off-grid (u, v): m a measured on the plant after the lag against the nominal's F_char - R_nom."""
    nom, _ = shiftcar_nominal
    rng = np.random.default_rng(3)
    car = ShiftCar()
    errs = []
    for u, v in zip(rng.uniform(3, 97, 40), rng.uniform(6, 38, 40)):
        car.reset(v)
        a = [car.step(u, 1e-3).a for _ in range(250)]
        measured = car.mass * np.mean(a[-80:])
        v_bar = car.v - 0.04 * np.mean(a[-80:])
        errs.append(abs(float(nom.force(u, v_bar)) - float(nom.resistance(v_bar)) - measured))
    fs = float(np.ptp(nom.F_t_table))
    err = np.array(errs) / fs
    print(f"open-loop prediction error (FS {fs:.0f} N): median {100 * np.median(err):.2f} %, "
          f"max {100 * err.max():.2f} %")
    assert np.median(err) <= 0.02 and np.percentile(err, 90) <= 0.06


def test_brake_side_is_the_plants(shiftcar_nominal):
    """Brake slope = the plant's 120 N/% (F_b is relative to the coast force, which holds the engine
    braking the plant drops when braking), braking runs predicted, and the throttle/brake asymmetry."""
    nom, _ = shiftcar_nominal
    slope = float(nom.F_b(20.0) - nom.F_b(60.0)) / 40.0
    assert slope == pytest.approx(F_BRAKE_MAX / 100.0, rel=0.02)
    car = ShiftCar()
    for u_b, v in ((25.0, 12.0), (55.0, 18.0), (80.0, 27.0)):
        car.reset(v)
        a = [car.step(-u_b, 1e-3).a for _ in range(250)]
        v_bar = car.v - 0.04 * np.mean(a[-80:])
        pred = float(nom.force(-u_b, v_bar)) - float(nom.resistance(v_bar))
        # 5 %: the nominal's F_b is speed-independent, the engine braking it offsets is not
        assert abs(pred - car.mass * np.mean(a[-80:])) <= 0.05 * u_b * F_BRAKE_MAX / 100.0
    assert 3.0 <= slope / float(nom.throttle_gain(30.0, 30.0, "secant")) <= 8.0


def test_the_bench_names_what_the_plant_lacks():
    with pytest.raises(ConfigError, match="mass"):
        identify_nominal(ShiftCarNoMass())
    assert identify_nominal(ShiftCarNoMass(), mass=1350.0, v_grid=[5.0, 15.0], u_grid=[0, 50, 100],
                            u_b_grid=[0, 50, 100]).mass == 1350.0

    class NoStart(ShiftCar):
        def reset(self, v0=0.0):
            return super().reset(0.0)

    with pytest.raises(ConfigError, match="did not start the plant"):
        identify_nominal(NoStart())

    class NoAccel(ShiftCar):
        def step(self, u, dt):
            m = super().step(u, dt)
            return type("M", (), {"v": m.v, "gear": m.gear, "engine_speed": m.engine_speed})()

    with pytest.raises(ConfigError, match="lacks 'a'"):
        identify_nominal(NoAccel())

    class NoBrake(ShiftCar):
        def step(self, u, dt):
            return super().step(max(u, 0.0), dt)

    with pytest.raises(ConfigError, match="brake"):
        identify_nominal(NoBrake())

    class NoArg(ShiftCar):
        def __init__(self):
            self._m, self.grade = 1350.0, 0.0
            ShiftCar.reset(self, 0.0)

        def reset(self):
            return ShiftCar.reset(self, 0.0)

    with pytest.raises(ConfigError, match="restarts the plant at each test speed"):
        identify_nominal(NoArg())


def test_bench_zeroes_grade_and_restores_it():
    car = ShiftCar(grade_pct=5.0)
    flat = ShiftCar()
    b1, b2 = PlantBench(car, car.mass), PlantBench(flat, flat.mass)
    f1 = b1.force_map([10.0, 20.0], [0.0, 40.0], 0.3, 0.1)
    f2 = b2.force_map([10.0, 20.0], [0.0, 40.0], 0.3, 0.1)
    assert np.allclose(f1, f2) and car.grade == pytest.approx(0.05)


def test_same_procedure_on_the_builtin_vehicle_through_reset_step():
    """The reset/step bench on the built-in Vehicle's Python interface against its compiled roller.

    The roller holds the speed, the reset/step bench lets it drift for the settle time and
    re-grids; at 0.5 s the two agree to a few percent of full scale (interior speeds).
    """
    veh = Vehicle.from_preset("sedan", speed_noise_std=0.0, accel_noise_std=0.0, speed_quantum=0.0,
                              accel_quantum=0.0)
    v, u = [8.0, 12.0, 16.0, 20.0, 24.0, 28.0], [0.0, 30.0, 60.0]
    roller = steady_state_map(veh, v, u, settle_s=0.5, average_s=0.5 / 3)
    bench = PlantBench(veh, veh.mass).force_map(v, u, 0.5, 0.5 / 3)
    fs = float(np.ptp(roller))
    d = np.abs(bench - roller)[:, 1:-1] / fs
    print(f"reset/step bench vs roller on the sedan (FS {fs:.0f} N): max {100 * d.max():.1f} %, "
          f"median {100 * np.median(d):.1f} %")
    assert d.max() <= 0.05 and np.median(d) <= 0.02


def test_drag_fit_recovers_a_quadratic():
    v = np.linspace(5, 40, 15)
    k, rec = fit_drag(v, -(300.0 + 4.0 * v + 0.4 * v * v))
    assert k == pytest.approx(0.4, rel=1e-6) and rec["rms_residual_N"] < 1e-6
