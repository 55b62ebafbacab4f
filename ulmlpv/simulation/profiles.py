"""Reference profiles: v_ref, a_ref and jerk_ref on a uniform time grid (SI units).

* :func:`random_profile` - the paper's kind of test: random target speeds in
  [v_min, v_max] held for random durations, joined by acceleration- and jerk-limited
  transitions (piecewise-constant jerk, evaluated exactly), seeded with
  ``numpy.random.default_rng(seed)``. v and a are continuous, jerk is bounded.
* :func:`drive_cycle` / :func:`load_cycle_csv` - regulatory cycles from ``t_s,v_kmh``
  CSV files. A 1 Hz trace has no derivative, so it is smoothed: the piecewise-linear
  trace is convolved three times with a centred box of width ``smooth_s`` (a quadratic
  B-spline kernel, standard deviation smooth_s / 2), which makes v three times
  differentiable; a and jerk are the derivatives of the smoothed trace. The kernel is
  symmetric, so there is no lag; with the default 1 s the smoothed WLTC, UDDS and HWFET
  stay inside the +-2 mph / +-1 s tolerance band of the original at every sample
  (asserted by the tests).
* :func:`constant_profile`, :func:`step_profile` - for tests (a step is jerk-limited too).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ulmlpv.config.schema import MAX_PROFILE_S
from ulmlpv.errors import ConfigError
from ulmlpv.io import open_regular
from ulmlpv.vehicle.units import KMH_PER_MS

MPH = 0.44704  # m/s


@dataclass
class Profile:
    """A reference trajectory sampled every ``dt`` seconds.

    Attributes
    ----------
    t, v, a, jerk : ndarray, shape (n,)
        Time (s), speed (m/s), acceleration (m/s^2), jerk (m/s^3).
    name : str
    grade : ndarray or None, shape (n,)
        Road grade (rise/run) along the profile, None = flat.
    source : tuple of ndarray or None
        For drive cycles, the original (t_s, v_m/s) samples (for the tolerance band).
    """

    t: np.ndarray
    v: np.ndarray
    a: np.ndarray
    jerk: np.ndarray
    name: str = "profile"
    grade: np.ndarray | None = None
    source: tuple | None = field(default=None, repr=False)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def resample(self, dt: float) -> Profile:
        """The profile on a grid of step dt from t[0] to t[-1] (linear interpolation)."""
        n = int(math.floor(self.duration / dt + 1e-9)) + 1
        t = self.t[0] + dt * np.arange(n)
        g = None if self.grade is None else np.interp(t, self.t, self.grade)
        return Profile(t, np.interp(t, self.t, self.v), np.interp(t, self.t, self.a),
                       np.interp(t, self.t, self.jerk), self.name, g, self.source)


# ---------------------------------------------------------------------------- jerk-limited moves
def _move_segments(v0: float, v1: float, a_max: float, j_max: float):
    """Piecewise-constant jerk (durations, jerks) taking speed v0 to v1 at rest accel."""
    dv = v1 - v0
    if dv == 0.0:
        return []
    sgn = 1.0 if dv > 0 else -1.0
    dv = abs(dv)
    if dv >= a_max * a_max / j_max:  # trapezoidal acceleration
        tj = a_max / j_max
        tc = (dv - a_max * tj) / a_max
    else:  # triangular: peak a_p = sqrt(dv j)
        tj = math.sqrt(dv / j_max)
        tc = 0.0
    return [(tj, sgn * j_max), (tc, 0.0), (tj, -sgn * j_max)]


def _evaluate(segments, t, v0):
    """Exact v, a, jerk on grid t of a piecewise-constant-jerk trajectory starting at rest."""
    v = np.empty_like(t)
    a = np.empty_like(t)
    j = np.empty_like(t)
    t0, vs, as_ = 0.0, v0, 0.0
    k = 0
    for dur, jk in segments:
        t1 = t0 + dur
        e = k + int(np.searchsorted(t[k:], t1, side="left"))  # the samples with t0 <= t < t1
        tau = t[k:e] - t0  # elementwise, the same operations as sample by sample (tested bitwise)
        j[k:e] = jk
        a[k:e] = as_ + jk * tau
        v[k:e] = vs + as_ * tau + 0.5 * jk * tau * tau
        k = e
        vs = vs + as_ * dur + 0.5 * jk * dur * dur
        as_ = as_ + jk * dur
        t0 = t1
    tau = t[k:] - t0
    j[k:] = 0.0
    a[k:] = as_
    v[k:] = vs + as_ * tau
    return v, a, j


def _check_positive(**kw):
    for k, val in kw.items():
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ConfigError(f"profile parameter {k} must be a positive number, got {val!r}")


def random_profile(seed: int, duration: float = 120.0, dt: float = 0.01, v_min: float = 5.0,
                   v_max: float = 30.0, a_max: float = 1.5, jerk_max: float = 2.0,
                   hold_min: float = 5.0, hold_max: float = 20.0, v0: float | None = None,
                   name: str | None = None) -> Profile:
    """Seeded random speed profile (paper §4 style).

    Parameters
    ----------
    seed : int
        ``numpy.random.default_rng(seed)``.
    duration, dt : float
        Length and sample time (s).
    v_min, v_max : float
        Range of the target speeds (m/s).
    a_max, jerk_max : float
        Transition limits (m/s^2, m/s^3).
    hold_min, hold_max : float
        Range of the hold time at each target (s).
    v0 : float, optional
        Start speed (m/s); default a random target.
    name : str, optional
        Profile name (default ``random-<seed>``).
    """
    _check_positive(duration=duration, dt=dt, v_max=v_max, a_max=a_max, jerk_max=jerk_max,
                    hold_min=hold_min, hold_max=hold_max)
    if not 0.0 <= v_min < v_max:
        raise ConfigError(f"random profile needs 0 <= v_min < v_max, got {v_min}, {v_max}")
    if hold_min > hold_max:
        raise ConfigError(f"random profile needs hold_min <= hold_max, got {hold_min}, {hold_max}")
    rng = np.random.default_rng(seed)
    vs = float(rng.uniform(v_min, v_max)) if v0 is None else float(v0)
    segs, t_acc, vc = [], 0.0, vs
    while t_acc < duration:
        hold = float(rng.uniform(hold_min, hold_max))
        segs.append((hold, 0.0))
        t_acc += hold
        target = float(rng.uniform(v_min, v_max))
        move = _move_segments(vc, target, a_max, jerk_max)
        segs.extend(move)
        t_acc += sum(d for d, _ in move)
        vc = target
    n = int(math.floor(duration / dt + 1e-9)) + 1
    t = dt * np.arange(n)
    v, a, j = _evaluate(segs, t, vs)
    return Profile(t, v, a, j, name or f"random-{seed}")


def constant_profile(v: float, duration: float, dt: float = 0.01, name: str | None = None) -> Profile:
    """Constant speed v (m/s).

    Parameters
    ----------
    v : float
        Speed, m/s.
    duration : float
        Length, s.
    dt : float
        Sample time, s.
    name : str, optional
        Profile name (default ``constant-<v>``).
    """
    _check_positive(duration=duration, dt=dt)
    n = int(math.floor(duration / dt + 1e-9)) + 1
    t = dt * np.arange(n)
    z = np.zeros(n)
    return Profile(t, np.full(n, float(v)), z, z.copy(), name or f"constant-{v:g}")


def step_profile(v0: float, v1: float, t_step: float, duration: float, dt: float = 0.01,
                 a_max: float = 2.0, jerk_max: float = 5.0, name: str | None = None) -> Profile:
    """Hold v0 until t_step, then a jerk-limited change to v1 (m/s).

    Parameters
    ----------
    v0, v1 : float
        Speeds before and after the step, m/s.
    t_step : float
        Start of the change, s.
    duration : float
        Length, s.
    dt : float
        Sample time, s.
    a_max, jerk_max : float
        Acceleration (m/s^2) and jerk (m/s^3) limits of the change.
    name : str, optional
        Profile name (default ``step-<v0>-<v1>``).
    """
    _check_positive(duration=duration, dt=dt, a_max=a_max, jerk_max=jerk_max)
    segs = [(float(t_step), 0.0), *_move_segments(float(v0), float(v1), a_max, jerk_max)]
    n = int(math.floor(duration / dt + 1e-9)) + 1
    t = dt * np.arange(n)
    v, a, j = _evaluate(segs, t, float(v0))
    return Profile(t, v, a, j, name or f"step-{v0:g}-{v1:g}")


# ---------------------------------------------------------------------------- drive cycles
def cycle_names() -> list[str]:
    """Names of the shipped drive cycles (files in ``ulmlpv/data/drive-cycles``)."""
    return sorted(p.stem for p in cycle_dir().glob("*.csv"))


def cycle_dir() -> Path:
    """The folder of the bundled drive cycles (``<name>.csv``, columns t_s,v_kmh)."""
    return Path(str(resources.files("ulmlpv") / "data" / "drive-cycles"))


#: Limits on a profile CSV: a drive cycle is 1-10 Hz for at most hours (WLTC: 1801 rows).
MAX_CSV_BYTES = 50_000_000
MAX_CSV_ROWS = 1_000_000
#: Speeds above this are refused as implausible for the road vehicles modelled here (km/h).
MAX_SPEED_KMH = 320.0


def load_cycle_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``t_s,v_kmh`` CSV (UTF-8, a leading BOM ignored). Returns (t in s, v in m/s).

    Parameters
    ----------
    path : path-like
        The CSV file: a ``t_s,v_kmh`` header, then one sample a row.

    Raises
    ------
    ConfigError
        missing/other header, wrong column count, non-numeric or non-finite value,
        time not strictly increasing, speed outside 0 .. :data:`MAX_SPEED_KMH`, bytes that
        are not UTF-8, or a file over :data:`MAX_CSV_BYTES` / :data:`MAX_CSV_ROWS` - naming
        the file and line.
    """
    path = Path(path)
    try:
        with open_regular(path) as fh:
            data = fh.read(MAX_CSV_BYTES + 1)
    except OSError as exc:  # NotARegularFile included: a FIFO would block the read forever
        raise ConfigError(f"{path}: cannot read drive cycle: {exc.strerror or exc}") from None
    if len(data) > MAX_CSV_BYTES:
        raise ConfigError(f"{path}: larger than the {MAX_CSV_BYTES // 1_000_000} MB limit for a profile CSV")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(f"{path}:{line}: not valid UTF-8 (byte 0x{data[exc.start]:02x})") from None
    lines = text.splitlines()
    if len(lines) > MAX_CSV_ROWS + 1:
        raise ConfigError(f"{path}: more than {MAX_CSV_ROWS} rows (the limit for a profile CSV)")
    rows = list(csv.reader(lines))
    if not rows or [c.strip() for c in rows[0]] != ["t_s", "v_kmh"]:
        got = ",".join(rows[0]) if rows else "<empty file>"
        raise ConfigError(f"{path}:1: expected the header 't_s,v_kmh', got {got[:60]!r}")
    ts, vs = [], []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 2:
            raise ConfigError(f"{path}:{lineno}: expected 2 columns (t_s,v_kmh), got {len(row)}")
        try:
            t, v = float(row[0]), float(row[1])
        except ValueError:
            raise ConfigError(f"{path}:{lineno}: non-numeric value in {','.join(row)[:60]!r}") from None
        if not (math.isfinite(t) and math.isfinite(v)):
            raise ConfigError(f"{path}:{lineno}: non-finite value in {','.join(row)[:60]!r}")
        if ts and t <= ts[-1]:
            raise ConfigError(f"{path}:{lineno}: time {t:g} s is not after the previous {ts[-1]:g} s")
        if v < 0:
            raise ConfigError(f"{path}:{lineno}: negative speed {v:g} km/h")
        if v > MAX_SPEED_KMH:
            raise ConfigError(f"{path}:{lineno}: speed {v:g} km/h is above the {MAX_SPEED_KMH:g} km/h plausibility "
                              "bound (is the column in km/h?)")
        ts.append(t)
        vs.append(v)
    if len(ts) < 2:
        raise ConfigError(f"{path}: a drive cycle needs at least two samples")
    return np.array(ts), np.array(vs) / KMH_PER_MS


def _box(sig: np.ndarray, m: int) -> np.ndarray:
    """Centred moving average over m samples (m odd), edges held at the end values."""
    h = m // 2
    pad = np.concatenate([np.full(h, sig[0]), sig, np.full(h, sig[-1])])
    c = np.cumsum(np.concatenate([[0.0], pad]))
    return (c[m:] - c[:-m]) / m


def smooth_trace(t_src: np.ndarray, v_src: np.ndarray, dt: float = 0.01, smooth_s: float = 1.0):
    """Jerk-limited reference from samples: (t, v, a, jerk), see the module docstring.

    Parameters
    ----------
    t_src, v_src : ndarray
        The trace: times (s) and speeds (m/s).
    dt : float
        Sample time of the reference, s.
    smooth_s : float
        Width of each of the three moving-average passes, s.
    """
    _check_positive(dt=dt, smooth_s=smooth_s)
    n = int(math.floor((t_src[-1] - t_src[0]) / dt + 1e-9)) + 1
    t = t_src[0] + dt * np.arange(n)
    v = np.interp(t, t_src, v_src)
    m = max(1, int(round(smooth_s / dt)))
    m += 1 - m % 2
    for _ in range(3):
        v = _box(v, m)
    v = np.maximum(v, 0.0)
    a = np.gradient(v, dt)
    jerk = np.gradient(a, dt)
    return t, v, a, jerk


def drive_cycle(name_or_path: str, dt: float = 0.01, smooth_s: float = 1.0,
                max_span_s: float = MAX_PROFILE_S) -> Profile:
    """A shipped cycle by name (:func:`cycle_names`) or any ``t_s,v_kmh`` CSV path.

    Parameters
    ----------
    name_or_path : str
        A shipped cycle's name or a CSV path.
    dt : float
        Sample time of the reference, s.
    smooth_s : float
        Smoothing width of :func:`smooth_trace`, s.
    max_span_s : float
        Longest time span accepted, s (``simulation.max_profile_s``): the profile, the run's
        series and its memory grow with it, so a longer file is refused before any is allocated.

    Raises
    ------
    ConfigError
        Unknown cycle, a bad CSV (:func:`load_cycle_csv`), or a span under two steps or over ``max_span_s``.
    """
    p = Path(name_or_path)
    if p.suffix.lower() != ".csv":
        p = cycle_dir() / f"{name_or_path}.csv"
        if not p.is_file():
            raise ConfigError(f"unknown drive cycle {name_or_path!r}", hint=f"shipped: {', '.join(cycle_names())}")
    t_src, v_src = load_cycle_csv(p)
    span = t_src[-1] - t_src[0]
    if span > max_span_s:
        raise ConfigError(f"{p}: the samples span {span:g} s (t_s {t_src[0]:g} .. {t_src[-1]:g}), more than the "
                          f"{max_span_s:g} s limit of a profile ({span / dt:.3g} controller steps)",
                          hint="cut the file, or raise simulation.max_profile_s (at most 1e5 s)")
    if t_src[-1] - t_src[0] < 2 * dt:
        raise ConfigError(f"{p}: the samples span {t_src[-1] - t_src[0]:g} s (t_s {t_src[0]:g} .. {t_src[-1]:g}), "
                          f"less than two controller steps ({2 * dt:g} s): nothing to run")
    t, v, a, j = smooth_trace(t_src, v_src, dt, smooth_s)
    return Profile(t - t[0], v, a, j, p.stem, None, (t_src - t_src[0], v_src))
