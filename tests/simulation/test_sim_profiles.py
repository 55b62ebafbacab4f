"""Reference profiles and tracking metrics."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ulmlpv.errors import ConfigError
from ulmlpv.simulation import (
    constant_profile,
    cycle_names,
    drive_cycle,
    load_cycle_csv,
    mae,
    max_abs,
    random_profile,
    rms,
    step_profile,
    time_outside_band,
)
from ulmlpv.simulation.metrics import band_limits


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 31), a_max=st.floats(0.5, 3.0), j_max=st.floats(0.5, 5.0))
def test_random_profile_is_jerk_limited_and_continuous(seed, a_max, j_max):
    p = random_profile(seed, duration=120.0, dt=0.01, v_min=4.0, v_max=30.0, a_max=a_max, jerk_max=j_max)
    assert p.v.min() >= 4.0 - 1e-9 and p.v.max() <= 30.0 + 1e-9
    assert np.abs(p.a).max() <= a_max + 1e-9 and np.abs(p.jerk).max() <= j_max + 1e-9
    # v and a are continuous and consistent with their derivatives
    assert np.abs(np.diff(p.v)).max() <= a_max * 0.01 + 1e-9
    assert np.abs(np.diff(p.a)).max() <= j_max * 0.01 + 1e-9
    assert np.allclose(np.gradient(p.v, 0.01)[1:-1], p.a[1:-1], atol=j_max * 0.01)


def test_random_profile_is_reproducible():
    a, b, c = random_profile(3), random_profile(3), random_profile(4)
    assert np.array_equal(a.v, b.v) and not np.array_equal(a.v, c.v)
    with pytest.raises(ConfigError):
        random_profile(1, v_min=20, v_max=10)


def test_constant_and_step_profiles():
    c = constant_profile(15.0, 10.0)
    assert np.all(c.v == 15.0) and np.all(c.a == 0.0) and c.duration == pytest.approx(10.0)
    s = step_profile(10.0, 20.0, 5.0, 30.0, a_max=2.0, jerk_max=4.0)
    assert s.v[0] == 10.0 and s.v[-1] == pytest.approx(20.0) and np.all(s.v[s.t < 5.0] == 10.0)
    assert np.abs(s.a).max() <= 2.0 + 1e-12


@pytest.mark.parametrize("cycle", cycle_names())
def test_smoothed_cycles_stay_in_the_tolerance_band(cycle):
    p = drive_cycle(cycle)
    ts, vs = p.source
    assert time_outside_band(p.t, p.v, ts, vs) == 0.0
    assert np.all(p.v >= 0.0) and np.all(np.isfinite(p.jerk))
    assert np.abs(p.a).max() <= 1.05 * np.abs(np.diff(vs)).max()  # no sharper than the trace
    assert np.abs(p.jerk).max() < 3.0
    assert abs(np.trapezoid(p.v, p.t) - np.trapezoid(vs, ts)) / np.trapezoid(vs, ts) < 1e-3


def test_shipped_cycles_match_the_published_figures():
    figs = {"wltc_class3b": (1800, 23.266, 131.3), "udds": (1369, 11.990, 91.25), "hwfet": (765, 16.507, 96.40)}
    for name, (dur, km, vmax) in figs.items():
        t, v = load_cycle_csv(f"{_dir()}/{name}.csv")
        assert t[-1] == dur and np.trapezoid(v, t) / 1000 == pytest.approx(km, abs=2e-3)
        assert v.max() * 3.6 == pytest.approx(vmax, abs=0.01)


def _dir():
    from ulmlpv.simulation.profiles import cycle_dir
    return cycle_dir()


@pytest.mark.parametrize("text,msg", [
    ("time,speed\n0,0\n", ":1: expected the header"),
    ("", ":1: expected the header"),
    ("t_s,v_kmh\n0,0\n1,abc\n", ":3: non-numeric"),
    ("t_s,v_kmh\n0,0\n1,5\n1,6\n", ":4: time 1 s is not after"),
    ("t_s,v_kmh\n0,0\n1,-2\n", ":3: negative speed"),
    ("t_s,v_kmh\n0,0\n1,2,3\n", ":3: expected 2 columns"),
    ("t_s,v_kmh\n0,0\n1,nan\n", ":3: non-finite"),
])
def test_malformed_csv_names_file_and_line(tmp_path, text, msg):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ConfigError, match="bad.csv" + msg):
        drive_cycle(str(f))
    with pytest.raises(ConfigError, match="unknown drive cycle"):
        drive_cycle("nedc_lunar")


def test_band_metric():
    ts = np.arange(0.0, 21.0)
    vs = np.r_[np.zeros(5), np.linspace(0, 15, 11), np.full(5, 15.0)]
    t = np.arange(0.0, 20.0, 0.01)
    assert time_outside_band(t, np.interp(t, ts, vs), ts, vs) == 0.0
    # a 0.9 s lag is inside the time tolerance, a 3 s lag on a 1.5 m/s^2 ramp is not
    assert time_outside_band(t, np.interp(t - 0.9, ts, vs), ts, vs) == 0.0
    assert time_outside_band(t, np.interp(t - 3.0, ts, vs), ts, vs) > 0.2
    assert time_outside_band(t, np.interp(t, ts, vs) + 0.85, ts, vs) == 0.0
    # beyond 2 mph: outside where the trace is flat, inside on the ramp (the +-1 s window covers it)
    flat = (t < 4.0) | (t > 16.0)
    up = np.interp(t, ts, vs) + 0.95
    assert time_outside_band(t[flat], up[flat], ts, vs) == 1.0
    assert time_outside_band(t[(t > 6) & (t < 14)], up[(t > 6) & (t < 14)], ts, vs) == 0.0
    e = np.array([1.0, -2.0, 2.0])
    assert mae(e) == pytest.approx(5 / 3) and rms(e) == pytest.approx(np.sqrt(3.0)) and max_abs(e) == 2.0


def _evaluate_sample_by_sample(segments, t, v0):
    """The jerk-limited trajectory one sample at a time: the reference the vectorised one must match."""
    v, a, j = np.empty_like(t), np.empty_like(t), np.empty_like(t)
    t0, vs, as_, k = 0.0, v0, 0.0, 0
    for dur, jk in segments:
        t1 = t0 + dur
        while k < len(t) and t[k] < t1:
            tau = t[k] - t0
            j[k], a[k], v[k] = jk, as_ + jk * tau, vs + as_ * tau + 0.5 * jk * tau * tau
            k += 1
        vs, as_, t0 = vs + as_ * dur + 0.5 * jk * dur * dur, as_ + jk * dur, t1
    while k < len(t):
        tau = t[k] - t0
        j[k], a[k], v[k] = 0.0, as_, vs + as_ * tau
        k += 1
    return v, a, j


def test_profile_samples_are_bitwise_those_of_the_sample_by_sample_evaluation(monkeypatch):
    import ulmlpv.simulation.profiles as P

    seen = []
    real = P._evaluate

    def spy(segments, t, v0):
        seen.append((list(segments), t, v0))
        return real(segments, t, v0)

    monkeypatch.setattr(P, "_evaluate", spy)
    for s in range(12):
        random_profile(s)
        random_profile(500 + s, duration=60.0, v_max=40.0, hold_min=0.5, hold_max=2.0)
    assert len(seen) == 24
    for segments, t, v0 in seen:
        for got, want in zip(real(segments, t, v0), _evaluate_sample_by_sample(segments, t, v0)):
            assert np.array_equal(got, want)


def test_band_limits_are_the_window_extrema():
    from ulmlpv.simulation.metrics import band_limits

    cyc = drive_cycle("udds")
    ts, vs = cyc.t[::50], cyc.v[::50]          # a 0.5 s trace
    t = np.arange(-1.5, ts[-1] + 1.5, 0.37)    # off-grid times, beyond both ends
    lo, hi = band_limits(t, ts, vs, dt=1.0)
    for m in range(0, len(t), 7):
        inside = vs[(ts > t[m] - 1.0) & (ts < t[m] + 1.0)]
        ends = np.interp([t[m] - 1.0, t[m] + 1.0], ts, vs)
        assert lo[m] == min(ends.min(), inside.min(initial=np.inf))
        assert hi[m] == max(ends.max(), inside.max(initial=-np.inf))


def test_band_limits_equal_the_window_scan():
    """The sliding-window pass gives the extrema of a direct scan of every window, NaN ignored,
    for increasing times (the one-pass route) and for shuffled ones (the scan route)."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        t_ref = np.cumsum(rng.uniform(0.01, 0.5, size=rng.integers(2, 80)))
        v_ref = rng.normal(10.0, 3.0, size=t_ref.size)
        v_ref[rng.random(t_ref.size) < 0.1] = np.nan
        t = np.sort(rng.uniform(t_ref[0] - 2.0, t_ref[-1] + 2.0, size=rng.integers(1, 120)))
        for times in (t, rng.permutation(t)):
            lo, hi = band_limits(times, t_ref, v_ref, dt=1.0)
            ends = np.stack([np.interp(times - 1.0, t_ref, v_ref), np.interp(times + 1.0, t_ref, v_ref)])
            for m, tm in enumerate(times):
                inside = v_ref[(t_ref > tm - 1.0) & (t_ref < tm + 1.0)]
                vals = np.concatenate([ends[:, m], inside[np.isfinite(inside)]])
                if np.all(np.isfinite(ends[:, m])):
                    assert lo[m] == np.min(vals) and hi[m] == np.max(vals)
