"""The actuation layer: command filter, coasting band with hysteresis, pedal rate limits."""

import math

import numpy as np
import pytest

from ulmlpv.simulation.actuation import actuation_params, actuation_step, initial_state

H = 0.01


def _run(p, u_cmd):
    st = initial_state()
    return np.array([actuation_step(st, p, float(u), H) for u in u_cmd])


def test_disabled_layer_passes_the_saturated_command_through():
    u = np.array([-150.0, -3.0, 0.0, 0.4, 50.0, 120.0])
    np.testing.assert_array_equal(_run(actuation_params(False), u), np.clip(u, -100, 100))


def test_small_negative_demands_coast_and_the_brake_has_hysteresis():
    p = actuation_params(True, brake_on_pct=3.0, brake_off_pct=1.0, throttle_on_pct=0.5)
    ua = _run(p, [-2.0] * 5 + [-4.0] * 5 + [-2.0] * 5 + [-0.5] * 5)
    assert np.all(ua[:5] == 0.0)            # -2 %: inside the coasting band, no brake
    assert np.all(ua[5:10] == -4.0)         # below -3 %: brake engages
    assert np.all(ua[10:15] == -2.0)        # back to -2 %: still braking (hysteresis)
    assert np.all(ua[15:] == 0.0)           # above -1 %: released, coasting


def test_noise_around_zero_does_not_toggle_the_pedals():
    rng = np.random.default_rng(0)
    u = rng.normal(-0.5, 0.5, 2000)          # dither around a small negative demand (bands > 4 sigma)
    ua = _run(actuation_params(True, brake_on_pct=3.0, brake_off_pct=1.0, throttle_on_pct=1.5,
                               throttle_off_pct=0.5), u)
    s = np.sign(ua[ua != 0])
    assert np.sum(s[1:] != s[:-1]) == 0 and np.mean(ua != 0) < 0.01
    assert np.sum(np.sign(u[1:]) != np.sign(u[:-1])) > 100  # the raw command would toggle constantly


def test_rate_limits_per_side_and_zero_crossing():
    p = actuation_params(True, throttle_rate_up=100.0, throttle_rate_down=200.0, brake_rate_up=50.0,
                         brake_rate_down=400.0)
    ua = _run(p, [100.0] * 60 + [-100.0] * 100)
    du = np.diff(np.concatenate([[0.0], ua])) / H
    assert np.max(du[:60]) <= 100.0 + 1e-9 and ua[59] == pytest.approx(60.0)
    i0 = np.argmax(ua[60:] <= 0.0) + 60      # throttle released at 200 %/s, stopping at zero
    assert ua[i0] == 0.0 and np.min(du[60:i0]) >= -200.0 - 1e-9
    assert np.min(du[i0 + 1:]) >= -50.0 - 1e-9 and ua[-1] < 0  # then the brake applies at 50 %/s


def test_command_filter_is_the_exact_first_order_lag():
    p = actuation_params(True, command_tau=0.2, brake_on_pct=0.0, brake_off_pct=0.0)
    ua = _run(p, np.full(100, 10.0))
    k = np.arange(1, 101)
    np.testing.assert_allclose(ua, 10.0 * (1 - np.exp(-k * H / 0.2)), rtol=1e-12)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="hysteresis"):
        actuation_params(True, brake_on_pct=1.0, brake_off_pct=2.0)
    with pytest.raises(ValueError, match="positive"):
        actuation_params(True, throttle_rate_up=0.0)
    assert actuation_params(True)[6] < math.inf



def test_tip_out_interlock_drops_a_blip_and_delays_a_brake_right_after_the_throttle():
    """A brake blip just after a throttle tip-out never touches the brake (no throttle/brake switch); a
    sustained demand engages it once the throttle has been released for the interlock time; a brake asked
    for after a longer coast, or one already engaged, is not delayed."""
    base = dict(brake_on_pct=5.0, brake_off_pct=1.5, throttle_on_pct=3.0, throttle_off_pct=1.0)
    blip = [20.0] * 10 + [-8.0] * 9 + [20.0] * 10          # 90 ms below -5 % (the bmw_m8 end-of-acceleration blip)
    ua = _run(actuation_params(True, tip_out_brake_delay_s=0.3, **base), blip)
    assert np.all(ua >= 0.0) and np.all(ua[17:19] == 0.0)  # the throttle released (300 %/s), then coasts
    assert np.any(_run(actuation_params(True, **base), blip) < 0.0)  # without the interlock the blip brakes
    tip = [20.0] * 10 + [-8.0] * 40
    ua = _run(actuation_params(True, tip_out_brake_delay_s=0.3, **base), tip)
    off = int(np.argmax(ua[10:] == 0.0)) + 10               # the throttle reaches zero (rate limit 300 %/s)
    first = int(np.argmax(ua < 0.0))
    assert first == off + 30 and np.all(ua[off:first] == 0.0)  # 0.3 s after the throttle's release
    coast = [0.0] * 50 + [-8.0] * 10 + [-3.0] * 5
    ua = _run(actuation_params(True, tip_out_brake_delay_s=0.3, **base), coast)
    assert ua[50] < 0.0 and np.all(ua[61:] == -3.0)         # after a coast: at once; engaged: hysteresis kept
    np.testing.assert_array_equal(_run(actuation_params(True, tip_out_brake_delay_s=0.0, **base), tip),
                                  _run(actuation_params(True, **base), tip))


def test_tip_out_interlock_counts_the_time_since_the_throttle_was_applied():
    from ulmlpv.simulation.actuation import tip_out_interlock

    assert tip_out_interlock(-1.0, 5.0, 0.05, 2.0, H) == (0.0, 0.0)   # throttle on last sample: restart
    mode, t = 0.0, 0.0
    for _ in range(4):
        mode, t = tip_out_interlock(-1.0, t, 0.05, 0.0, H)
        assert mode == 0.0
    assert tip_out_interlock(-1.0, t, 0.05, 0.0, H) == (-1.0, pytest.approx(0.05))
    assert tip_out_interlock(-1.0, 0.0, 0.05, -3.0, H)[0] == -1.0      # already braking: kept
    assert tip_out_interlock(1.0, 0.0, 0.05, 0.0, H)[0] == 1.0         # throttle requests pass
