"""The closed-loop simulator: protocol, timing, saturation, divergence, batch, Python path."""

import numpy as np
import pytest
from numba import njit

from ulmlpv.boundary import M_EXTRA, M_UPREV, M_VM
from ulmlpv.errors import ConfigError, DivergenceError
from ulmlpv.simulation import PIDriver, SimResult, constant_profile, random_profile, simulate, simulate_batch
from ulmlpv.vehicle import Vehicle


@njit(cache=True)
def probe_kernel(cs, cp, meas, out):
    """Commands cp[0] * (-1)^k and logs what it saw."""
    out[0] = cp[0] if cs[0] % 2 == 0 else -cp[0]
    out[1] = meas[M_UPREV]
    out[2] = meas[M_EXTRA]
    out[3] = meas[M_VM]
    cs[0] += 1


@njit(cache=True)
def square_kernel(cs, cp, meas, out):
    """Commands +cp[0] for cp[1] samples, then -cp[0] for cp[1] samples, and so on."""
    out[0] = cp[0] if (cs[0] // cp[1]) % 2 == 0 else -cp[0]
    cs[0] += 1


@njit(cache=True)
def nan_kernel(cs, cp, meas, out):
    cs[0] += 1
    out[0] = np.nan if cs[0] > cp[0] else 0.0


class Probe:
    out_names = ("seen_u_prev", "seen_extra", "seen_vm")

    def __init__(self, amp=500.0, h=0.01, kernel=probe_kernel, name="probe"):
        self.name, self.h, self.kernel = name, h, kernel
        self.params = np.array([amp])

    def initial_state(self, v0):
        return np.zeros(1)

    def reference_extras(self, profile):
        return (np.arange(len(profile.t)) * 1.0)[:, None]


@pytest.fixture(scope="module")
def sedan():
    return Vehicle.from_preset("sedan")


@pytest.fixture(scope="module")
def quiet():
    return Vehicle.from_preset("sedan", speed_noise_std=0.0, accel_noise_std=0.0, speed_quantum=0.0,
                               accel_quantum=0.0)


def test_meas_layout_saturation_and_zoh(sedan):
    res = simulate(sedan, Probe(), constant_profile(15.0, 2.0), seed=1)
    u = res["u"]
    assert np.all(np.abs(u) == 100.0) and u[0] == 100.0 and u[1] == -100.0  # saturated, alternating
    assert res["seen_u_prev"][0] == 0.0
    assert np.array_equal(res["seen_u_prev"][1:], u[:-1])   # the applied (saturated) previous pedal
    assert np.array_equal(res["seen_extra"], np.arange(len(u)))
    assert np.array_equal(res["seen_vm"], res["v_m"])
    assert np.array_equal(res["throttle"], np.maximum(u, 0)) and np.array_equal(res["brake"], np.maximum(-u, 0))
    assert np.allclose(res["e"], res["v_ref"] - res["v"])
    assert np.allclose(np.diff(res["t"]), 0.01)
    df = res.to_frame()
    assert list(df.columns[:12]) == ["t", "v_ref", "v", "v_m", "e", "a_m", "u", "throttle", "brake", "gear",
                                     "engine_speed", "a"]


def test_sample_time_validation(sedan):
    prof = constant_profile(10.0, 1.0)
    with pytest.raises(ConfigError, match="whole multiple"):
        simulate(sedan, Probe(h=0.0025), prof, dt=0.001 * 2)
    with pytest.raises(ConfigError, match="outside"):
        simulate(sedan, Probe(h=0.05), prof)
    assert not simulate(sedan, Probe(h=0.001, amp=5.0), prof).diverged


def test_seeded_and_deterministic(sedan):
    prof = random_profile(2, duration=40.0)
    a, b, c = (simulate(sedan, PIDriver(), prof, seed=s) for s in (5, 5, 6))
    assert np.array_equal(a["v"], b["v"]) and np.array_equal(a["v_m"], b["v_m"])
    assert not np.array_equal(a["v_m"], c["v_m"])
    assert np.std(a["v_m"] - a["v"]) > 0.005  # the noise is there


def test_divergence_is_reported_not_raised(sedan):
    res = simulate(sedan, Probe(kernel=nan_kernel, amp=120.0, name="nan"), constant_profile(10.0, 5.0))
    assert isinstance(res, SimResult) and res.diverged and res.divergence_signal.startswith("u")
    assert res.diverged_at == pytest.approx(1.2, abs=0.011)
    assert np.isnan(res["v"][125]) and np.isfinite(res["v"][110])
    with pytest.raises(DivergenceError, match="diverged at t"):
        res.raise_if_diverged()


class PointMass:
    """A user plant: point mass with a linear actuator, and a blow-up switch."""

    v_max = 50.0

    def __init__(self, explode_at=None):
        self.explode_at = explode_at

    def reset(self, v0=0.0):
        self.v, self.t = v0, 0.0
        return None

    def step(self, u, dt):
        self.t += dt
        self.v += dt * (0.04 * u - 0.0004 * self.v * abs(self.v))
        if self.explode_at is not None and self.t > self.explode_at:
            self.v = 1e3

        class M:
            pass

        m = M()
        m.v, m.a, m.gear, m.engine_speed = self.v, 0.0, 1, 100.0
        return m


def test_python_plant_path():
    prof = constant_profile(12.0, 20.0)
    res = simulate(PointMass(), PIDriver(kff_v2=0.0), prof, v0=8.0)
    assert not res.diverged and abs(res["e"][-1]) < 0.05
    bad = simulate(PointMass(explode_at=3.0), PIDriver(), prof, v0=8.0)
    assert bad.diverged and bad.divergence_signal.startswith("v") and bad.diverged_at == pytest.approx(3.01, abs=0.02)


def test_python_path_of_the_builtin_vehicle_matches_the_compiled_path(quiet):
    prof = random_profile(8, duration=15.0)
    fast = simulate(quiet, PIDriver(), prof)
    slow = simulate(quiet, PIDriver(), prof, force_python=True)
    assert np.allclose(fast["v"], slow["v"], atol=1e-9) and np.allclose(fast["u"], slow["u"], atol=1e-9)


def test_batch_parallel_equals_sequential(sedan):
    profs = [random_profile(s, duration=30.0) for s in range(4)]
    seq = simulate_batch(sedan, PIDriver(), profs, seeds=[1, 2, 3, 4])
    par = simulate_batch(sedan, PIDriver(), profs, seeds=[1, 2, 3, 4], parallel=True)
    for a, b in zip(seq, par):
        assert np.array_equal(a["v"], b["v"]) and np.array_equal(a["v_m"], b["v_m"]) and not a.diverged
    with pytest.raises(ConfigError):
        simulate_batch(sedan, PIDriver(), profs, seeds=[1])


def test_batch_parallel_equals_sequential_through_the_actuation_layer(sedan):
    """The prange batch gives each run the layer's own initial state (it once passed 3 zeros
    where the layer keeps 4 entries, the tip-out timer among them)."""
    from ulmlpv.simulation.actuation import actuation_params
    from ulmlpv.simulation.profiles import Profile

    act = actuation_params(True, 0.05, 2.0, 0.5, 2.0, 0.5, 300.0, 300.0, 200.0, 300.0, tip_out_brake_delay_s=0.3)
    t = np.arange(0.0, 10.0, 0.01)
    v = np.maximum(20.0 - 2.0 * t, 5.0)  # braking from the first sample: the layer's timer matters at once
    a = np.gradient(v, t)
    profs = [Profile(t, v, a, np.gradient(a, t), "brake-from-start"), random_profile(1, duration=30.0)]
    seq = simulate_batch(sedan, PIDriver(), profs, seeds=[1, 2], actuation=act)
    par = simulate_batch(sedan, PIDriver(), profs, seeds=[1, 2], parallel=True, actuation=act)
    assert np.min(seq[0]["u"][:30]) < 0.0  # it brakes within the first 0.3 s
    for a, b in zip(seq, par):
        assert np.array_equal(a["u"], b["u"]) and np.array_equal(a["v"], b["v"]) and not a.diverged


def test_pi_with_nominal_feedforward_tracks_random_profiles(sedan):
    from ulmlpv.vehicle import identify_nominal

    nom = identify_nominal(sedan, v_grid=np.r_[0:8:1.0, 8:32:2.0], u_grid=np.linspace(0, 100, 11))
    prof = random_profile(21, duration=120.0, v_min=5.0, v_max=28.0)
    plain = simulate(sedan, PIDriver(), prof, seed=2)
    ff = simulate(sedan, PIDriver(nominal=nom), prof, seed=2)
    assert ff["u_ff"].shape == ff["u"].shape
    assert np.mean(np.abs(ff["e"])) < np.mean(np.abs(plain["e"]))


def test_actuation_layer_sits_between_command_and_plant(sedan, quiet):
    """The controller's command goes through the actuation layer; the plant and the controller's next
    sample (meas[M_UPREV]) both see the actuated pedal; the log keeps the command as u_cmd."""
    from ulmlpv.simulation.actuation import actuation_params

    act = actuation_params(True, throttle_rate_up=100.0, throttle_rate_down=100.0, brake_rate_up=100.0,
                           brake_rate_down=100.0, brake_on_pct=3.0, brake_off_pct=1.0)
    res = simulate(sedan, Probe(amp=500.0), constant_profile(15.0, 1.0), seed=1, actuation=act)
    u = res["u"]
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], u])))) <= 1.0 + 1e-12  # 100 %/s at h = 10 ms
    assert np.array_equal(res["seen_u_prev"][1:], u[:-1])
    assert np.array_equal(np.abs(res["u_cmd"]), np.full(len(u), 100.0))
    # the compiled and the Python paths apply the same layer
    prof = constant_profile(15.0, 1.0)
    a = simulate(quiet, Probe(amp=500.0), prof, actuation=act)
    b = simulate(quiet, Probe(amp=500.0), prof, actuation=act, force_python=True)
    np.testing.assert_allclose(a["u"], b["u"], atol=1e-12)


def test_shift_flag_is_a_measurement_and_logged(quiet):
    """The TCU's shift-in-progress flag rises with each gear change and lasts the shift time."""
    from ulmlpv.simulation.profiles import step_profile

    prof = step_profile(5.0, 25.0, 1.0, 25.0)
    res = simulate(quiet, PIDriver(), prof)
    g, sh = res["gear"], res["shift"]
    changes = np.nonzero(np.diff(g) != 0)[0] + 1
    assert len(changes) >= 2
    for k in changes:
        assert sh[k] == 1.0 and sh[k - 1] == 0.0
    assert 0.0 < np.mean(sh) < 0.2


class Square(Probe):
    out_names = ()

    def __init__(self, amp, half_samples):
        super().__init__(kernel=square_kernel, name="square")
        self.params = np.array([amp, float(half_samples)])


def _brake_after_throttle_s(t, u):
    """For every braking sample, the time since the throttle was last applied (inf before any throttle)."""
    last, out = -np.inf, []
    for tk, uk in zip(t, u):
        if uk > 0.0:
            last = tk
        elif uk < 0.0:
            out.append(tk - last)
    return np.array(out)


def test_tip_out_interlock_in_the_closed_loop(quiet):
    """Run time: with the interlock no brake sample comes within 0.3 s of a throttle sample, a throttle/brake
    alternation faster than that never brakes (no switch), a slower one brakes after the interlock; without
    it the same commands brake at once. Compiled and Python paths agree."""
    from ulmlpv.simulation.actuation import actuation_params
    from ulmlpv.simulation.metrics import switch_times

    base = dict(brake_on_pct=5.0, brake_off_pct=1.5, throttle_on_pct=3.0, throttle_off_pct=1.0,
                throttle_rate_up=200.0, throttle_rate_down=300.0, brake_rate_up=200.0, brake_rate_down=300.0)
    on = actuation_params(True, tip_out_brake_delay_s=0.3, **base)
    off = actuation_params(True, **base)
    prof = constant_profile(15.0, 6.0)
    fast_on = simulate(quiet, Square(20.0, 25), prof, actuation=on)      # 0.25 s of brake demand each time
    fast_off = simulate(quiet, Square(20.0, 25), prof, actuation=off)
    assert np.all(fast_on["u"] >= 0.0) and len(switch_times(fast_on["t"], fast_on["u"])) == 0
    assert np.any(fast_off["u"] < -5.0) and len(switch_times(fast_off["t"], fast_off["u"])) >= 10
    slow_on = simulate(quiet, Square(20.0, 60), prof, actuation=on)      # 0.6 s of brake demand each time
    gaps = _brake_after_throttle_s(slow_on["t"], slow_on["u"])
    assert gaps.size > 0 and np.min(gaps) >= 0.3 - 1e-9
    assert np.min(_brake_after_throttle_s(*(simulate(quiet, Square(20.0, 60), prof, actuation=off)[k]
                                            for k in ("t", "u")))) < 0.1
    py = simulate(quiet, Square(20.0, 60), prof, actuation=on, force_python=True)
    np.testing.assert_allclose(slow_on["u"], py["u"], atol=1e-12)
