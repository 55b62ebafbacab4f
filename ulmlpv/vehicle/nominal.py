"""The nominal model of the paper (eqs. 10-15) and its pedal-to-force characteristics.

Model (signed pedal u in [-100, 100] %, speed v in m/s, forces in N)::

    m dv/dt = F - R(v),            R(v) = 0.5 rho c_d A P_d v  (P_d = v)  [+ crr m g]
    T dF/dt = F_char(u, v) - F     first-order actuator, one T for throttle and brake
    F_char(u, v) = F_t(u, v)       for u >= 0  (throttle characteristic, paper Fig. 1)
                 = F_t(0, v) + F_b(-u)  for u < 0  (brake characteristic, F_b <= 0)

F_t is a table over pedal and speed; F_t(0, v) <= 0 is the coast force (engine drag and
whatever road load the nominal R(v) leaves out, e.g. rolling resistance when the
nominal is aero-only as in the paper). F_b(u_b) is the brake's own contribution (speed
independent). Where the characteristics come from: :mod:`ulmlpv.vehicle.identification`
(test-bench runs on the truth plant) or a config (:meth:`NominalModel.from_dict`).

Scheduling gains (paper's A_t, A_b; always >= 0):

* ``kind="secant"``: A_t = (F_t(u, v) - F_t(0, v)) / u, A_b = -F_b(u_b) / u_b
  (the limit u -> 0 is the slope at 0);
* ``kind="slope"``: A_t = dF_t/du, A_b = -dF_b/du_b.

At run time they are looked up from measured signals only (the measured speed and the
pedal applied in the previous sample, with a hysteresis band around zero pedal selecting
throttle or brake): :func:`ulmlpv.design.scheduled.scheduling_point`, on tables of these gains.

The state-space form of eq. 15 is :meth:`NominalModel.matrices` (note: the drag entry is
divided by m, which eq. 15 as printed leaves out). This module does not import numba.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ulmlpv.boundary import PEDAL_LIMIT_PCT
from ulmlpv.errors import ConfigError
from ulmlpv.vehicle.units import G_STD

GAIN_KINDS = ("secant", "slope")
_U_EPS = 1.0  # % : below this the secant gain is taken as the slope over [0, _U_EPS]


def _check_kind(kind):
    if kind not in GAIN_KINDS:
        raise ConfigError(f"gain kind must be one of {GAIN_KINDS}, got {kind!r}")


@dataclass
class NominalModel:
    """Paper eqs. 10-15 with tabulated pedal-to-force characteristics.

    Attributes
    ----------
    mass : float
        kg.
    rho_air, c_d, area : float
        Drag parameters (kg/m^3, -, m^2).
    T : float
        Actuator time constant, s.
    u_t : ndarray, shape (nu,)
        Throttle pedal grid, %, from 0 to 100.
    v : ndarray, shape (nv,)
        Speed grid, m/s.
    F_t_table : ndarray, shape (nu, nv)
        Throttle characteristic F_t(u_t[i], v[j]), N, non-decreasing in u.
    u_b : ndarray, shape (nb,)
        Brake pedal grid, %, from 0 to 100.
    F_b_table : ndarray, shape (nb,)
        Brake characteristic, N, F_b(0) = 0, non-increasing.
    crr : float
        Rolling-resistance coefficient inside R(v) (0 = aero drag only, the paper's choice).
    meta : dict
        Provenance (identification settings, measured errors, separate time constants).
    """

    mass: float
    rho_air: float
    c_d: float
    area: float
    T: float
    u_t: np.ndarray
    v: np.ndarray
    F_t_table: np.ndarray
    u_b: np.ndarray
    F_b_table: np.ndarray
    crr: float = 0.0
    g: float = G_STD
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.u_t = np.asarray(self.u_t, float)
        self.v = np.asarray(self.v, float)
        self.F_t_table = np.asarray(self.F_t_table, float)
        self.u_b = np.asarray(self.u_b, float)
        self.F_b_table = np.asarray(self.F_b_table, float)
        for k in ("mass", "rho_air", "c_d", "area", "T"):
            val = getattr(self, k)
            if not (isinstance(val, (int, float, np.floating)) and math.isfinite(val) and val > 0):
                raise ConfigError(f"nominal model: {k} must be a positive number, got {val!r}")
        if not (math.isfinite(self.crr) and 0 <= self.crr < 0.1):
            raise ConfigError(f"nominal model: crr must be in [0, 0.1), got {self.crr}")
        if self.u_t.ndim != 1 or len(self.u_t) < 2 or np.any(np.diff(self.u_t) <= 0) or self.u_t[0] != 0 \
                or self.u_t[-1] != PEDAL_LIMIT_PCT:
            raise ConfigError("nominal model: u_t must increase strictly from 0 to 100 %")
        if self.v.ndim != 1 or len(self.v) < 2 or np.any(np.diff(self.v) <= 0):
            raise ConfigError("nominal model: the speed grid v must increase strictly")
        if self.F_t_table.shape != (len(self.u_t), len(self.v)) or not np.all(np.isfinite(self.F_t_table)):
            raise ConfigError(f"nominal model: F_t_table must be finite with shape ({len(self.u_t)}, {len(self.v)})")
        if np.any(np.diff(self.F_t_table, axis=0) < 0):
            raise ConfigError("nominal model: F_t must not decrease with pedal (the inverse would be ambiguous)")
        if self.u_b.ndim != 1 or len(self.u_b) < 2 or np.any(np.diff(self.u_b) <= 0) or self.u_b[0] != 0 \
                or self.u_b[-1] != PEDAL_LIMIT_PCT:
            raise ConfigError("nominal model: u_b must increase strictly from 0 to 100 %")
        if self.F_b_table.shape != self.u_b.shape or self.F_b_table[0] != 0 or np.any(np.diff(self.F_b_table) > 0):
            raise ConfigError("nominal model: F_b_table must start at 0 and not increase with pedal")

    # ------------------------------------------------------------------ resistance
    def drag(self, v):
        """Aerodynamic drag 0.5 rho c_d A P_d v with P_d = |v| (N).

        Parameters
        ----------
        v : float or ndarray
            Speed, m/s.
        """
        v = np.asarray(v, float)
        return 0.5 * self.rho_air * self.c_d * self.area * np.abs(v) * v

    def resistance(self, v):
        """R(v): drag plus, if crr > 0, rolling resistance crr m g sign(v) (N).

        Parameters
        ----------
        v : float or ndarray
            Speed, m/s.
        """
        v = np.asarray(v, float)
        return self.drag(v) + self.crr * self.mass * self.g * np.tanh(v / 0.1)

    def resistance_slope(self, v):
        """dR/dv, N/(m/s) (the rolling term taken as constant in motion).

        Parameters
        ----------
        v : float or ndarray
            Speed, m/s.
        """
        return self.rho_air * self.c_d * self.area * np.abs(np.asarray(v, float))

    # ------------------------------------------------------------------ characteristics
    def _v_weights(self, v):
        v = np.clip(np.asarray(v, float), self.v[0], self.v[-1])
        j = np.clip(np.searchsorted(self.v, v, side="right") - 1, 0, len(self.v) - 2)
        w = (v - self.v[j]) / (self.v[j + 1] - self.v[j])
        return j, w

    def _columns(self, v):
        """F_t(u_t[:], v) for each v: shape v.shape + (nu,)."""
        j, w = self._v_weights(v)
        tab = self.F_t_table
        return (1.0 - w)[..., None] * np.moveaxis(tab[:, j], 0, -1) + w[..., None] * np.moveaxis(tab[:, j + 1], 0, -1)

    def F_t(self, u, v):
        """Throttle characteristic F_t(u, v) (N); u clipped to [0, 100], v to the grid.

        Parameters
        ----------
        u : float or ndarray
            Throttle pedal, %.
        v : float or ndarray
            Speed, m/s (broadcast with ``u``).
        """
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        cols = self._columns(v)
        uc = np.clip(u, 0.0, PEDAL_LIMIT_PCT)
        i = np.clip(np.searchsorted(self.u_t, uc, side="right") - 1, 0, len(self.u_t) - 2)
        fu = (uc - self.u_t[i]) / (self.u_t[i + 1] - self.u_t[i])
        lo = np.take_along_axis(cols, i[..., None], -1)[..., 0]
        hi = np.take_along_axis(cols, (i + 1)[..., None], -1)[..., 0]
        out = (1.0 - fu) * lo + fu * hi
        return out if out.ndim else float(out)

    def F_b(self, u_b):
        """Brake characteristic F_b(u_b) (N, <= 0) for brake pedal u_b in [0, 100] %.

        Parameters
        ----------
        u_b : float or ndarray
            Brake pedal, %.
        """
        out = np.interp(np.clip(np.asarray(u_b, float), 0.0, PEDAL_LIMIT_PCT), self.u_b, self.F_b_table)
        return out if np.ndim(out) else float(out)

    def force(self, u, v):
        """F_char(u, v) for the signed pedal u (N).

        Parameters
        ----------
        u : float or ndarray
            Signed pedal, % (> 0 throttle, < 0 brake).
        v : float or ndarray
            Speed, m/s.
        """
        u = np.asarray(u, float)
        out = self.F_t(np.maximum(u, 0.0), v) + self.F_b(np.maximum(-u, 0.0))
        return out

    def throttle_gain(self, u, v, kind: str = "secant"):
        """A_t(u, v) >= 0 in N/% (see the module docstring).

        Parameters
        ----------
        u : float or ndarray
            Throttle pedal, %.
        v : float or ndarray
            Speed, m/s.
        kind : str
            "secant" (F_t(u, v) - F_t(0, v)) / u or "slope" dF_t/du.
        """
        _check_kind(kind)
        u, v = np.broadcast_arrays(np.clip(np.asarray(u, float), 0.0, PEDAL_LIMIT_PCT), np.asarray(v, float))
        if kind == "secant":
            ue = np.maximum(u, _U_EPS)
            out = (self.F_t(ue, v) - self.F_t(0.0 * ue, v)) / ue
        else:
            d = 0.5
            lo = np.clip(u - d, 0.0, PEDAL_LIMIT_PCT)
            hi = np.clip(u + d, 0.0, PEDAL_LIMIT_PCT)
            out = (self.F_t(hi, v) - self.F_t(lo, v)) / (hi - lo)
        out = np.maximum(out, 0.0)
        return out if out.ndim else float(out)

    def brake_gain(self, u_b, kind: str = "secant"):
        """A_b(u_b) >= 0 in N/% (see the module docstring).

        Parameters
        ----------
        u_b : float or ndarray
            Brake pedal, %.
        kind : str
            "secant" -F_b(u_b) / u_b or "slope" -dF_b/du_b.
        """
        _check_kind(kind)
        u_b = np.clip(np.asarray(u_b, float), 0.0, PEDAL_LIMIT_PCT)
        if kind == "secant":
            ue = np.maximum(u_b, _U_EPS)
            out = -self.F_b(ue) / ue
        else:
            d = 0.5
            lo = np.clip(u_b - d, 0.0, PEDAL_LIMIT_PCT)
            hi = np.clip(u_b + d, 0.0, PEDAL_LIMIT_PCT)
            out = -(self.F_b(hi) - self.F_b(lo)) / (hi - lo)
        out = np.maximum(out, 0.0)
        return out if np.ndim(out) else float(out)

    def gain_ranges(self, v_min: float | None = None, v_max: float | None = None, kind: str = "secant",
                    u_min: float = _U_EPS, n: int = 101) -> dict:
        """Box bounds of the scheduling signals over the operating envelope.

        Parameters
        ----------
        v_min, v_max : float or None
            Speed range, m/s (None: the ends of the speed grid).
        kind : str
            Gain kind, "secant" or "slope".
        u_min : float
            Smallest pedal of the envelope, %.
        n : int
            Points per axis of the dense evaluation grid.

        Returns
        -------
        dict
            ``{"A_t": (lo, hi), "A_b": (lo, hi), "P_d": (v_min, v_max)}``, gains in N/% evaluated
            on the grid of pedal in [u_min, 100] and speed in [v_min, v_max].
        """
        v_min = float(self.v[0]) if v_min is None else float(v_min)
        v_max = float(self.v[-1]) if v_max is None else float(v_max)
        if not v_min < v_max:
            raise ConfigError(f"gain_ranges needs v_min < v_max, got {v_min}, {v_max}")
        uu, vv = np.meshgrid(np.linspace(u_min, PEDAL_LIMIT_PCT, n), np.linspace(v_min, v_max, n), indexing="ij")
        at = self.throttle_gain(uu, vv, kind)
        ab = self.brake_gain(np.linspace(u_min, PEDAL_LIMIT_PCT, n), kind)
        return {"A_t": (float(at.min()), float(at.max())), "A_b": (float(ab.min()), float(ab.max())),
                "P_d": (v_min, v_max)}

    # ------------------------------------------------------------------ inverses
    def pedal_for_force(self, F, v):
        """Signed pedal (%) whose characteristic gives force F (N) at speed v, saturating at +-100.

        Throttle if F >= F_t(0, v) (the coast force), brake otherwise.

        Parameters
        ----------
        F : float or ndarray
            Requested force, N.
        v : float or ndarray
            Speed, m/s.
        """
        F, v = np.broadcast_arrays(np.asarray(F, float), np.asarray(v, float))
        cols = self._columns(v)                      # (..., nu), non-decreasing
        f0 = cols[..., 0]
        # throttle: first grid interval whose upper value reaches F
        k = np.clip(np.sum(cols < F[..., None], axis=-1) - 1, 0, len(self.u_t) - 2)
        lo = np.take_along_axis(cols, k[..., None], -1)[..., 0]
        hi = np.take_along_axis(cols, (k + 1)[..., None], -1)[..., 0]
        span = hi - lo
        frac = np.where(span > 0, (F - lo) / np.where(span > 0, span, 1.0), 1.0)
        u_thr = np.clip(self.u_t[k] + np.clip(frac, 0.0, 1.0) * (self.u_t[k + 1] - self.u_t[k]), 0.0, PEDAL_LIMIT_PCT)
        u_thr = np.where(F >= cols[..., -1], PEDAL_LIMIT_PCT, u_thr)
        # brake: invert the non-increasing F_b
        fb = F - f0
        u_brk = np.interp(-fb, -self.F_b_table, self.u_b)  # -F_b is non-decreasing
        out = np.where(F >= f0, u_thr, -u_brk)
        return out if out.ndim else float(out)

    def u_nomref(self, v_ref, a_ref, jerk_ref):
        """Nominal reference pedal: invert the nominal model including its actuator lag.

        F_req = m a_ref + R(v_ref); F_cmd = F_req + T dF_req/dt with
        dF_req/dt = m jerk_ref + dR/dv a_ref; u_nomref = pedal_for_force(F_cmd, v_ref).
        Uses the reference only (never the measured speed).

        Parameters
        ----------
        v_ref : ndarray
            Reference speed, m/s.
        a_ref : ndarray
            Reference acceleration, m/s^2.
        jerk_ref : ndarray
            Reference jerk, m/s^3.
        """
        v_ref, a_ref, jerk_ref = (np.asarray(s, float) for s in (v_ref, a_ref, jerk_ref))
        f_req = self.mass * a_ref + self.resistance(v_ref)
        df = self.mass * jerk_ref + self.resistance_slope(v_ref) * a_ref
        return self.pedal_for_force(f_req + self.T * df, v_ref)

    # ------------------------------------------------------------------ state space and simulation
    def matrices(self, A_t: float, A_b: float, P_d: float):
        """Eq. 15 at one scheduling point: x = [v, p_x, F_t, F_b], input the signed pedal.

        Parameters
        ----------
        A_t : float
            Throttle gain, N/% (0 on the brake side).
        A_b : float
            Brake gain, N/% (0 on the throttle side).
        P_d : float
            Drag scheduling parameter = speed, m/s.

        Returns
        -------
        A_n, B_n, C_n : ndarray
            Shapes (4, 4), (4, 1), (1, 4).
        """
        k = 0.5 * self.rho_air * self.c_d * self.area * P_d / self.mass
        a = np.array([[-k, 0, 1 / self.mass, 1 / self.mass], [1, 0, 0, 0], [0, 0, -1 / self.T, 0],
                      [0, 0, 0, -1 / self.T]], float)
        b = np.array([[0.0], [0.0], [A_t / self.T], [A_b / self.T]])
        c = np.array([[1.0, 0.0, 0.0, 0.0]])
        return a, b, c

    def simulate(self, u, dt: float, v0: float, F0: float | None = None):
        """Open-loop response of the nonlinear nominal model to the pedal sequence u.

        Exact-discretised actuator lag, explicit drag.

        Parameters
        ----------
        u : array_like
            Signed pedal per step, %.
        dt : float
            Step, s.
        v0 : float
            Start speed, m/s.
        F0 : float or None
            Start force, N (None: the resistance at v0, i.e. steady motion).

        Returns
        -------
        v, F : ndarray
            Speed (m/s) and force (N), len(u) + 1 each.
        """
        u = np.asarray(u, float)
        v = np.empty(len(u) + 1)
        f = np.empty(len(u) + 1)
        v[0] = v0
        f[0] = float(self.resistance(v0)) if F0 is None else F0
        blend = 1.0 - math.exp(-dt / self.T)
        for k in range(len(u)):
            target = float(self.force(u[k], v[k]))
            f[k + 1] = f[k] + (target - f[k]) * blend
            v[k + 1] = v[k] + dt * (0.5 * (f[k] + f[k + 1]) - float(self.resistance(v[k]))) / self.mass
        return v, f

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """Plain JSON-able dict (lists and numbers)."""
        return {
            "mass": self.mass, "rho_air": self.rho_air, "c_d": self.c_d, "area": self.area, "T": self.T,
            "crr": self.crr, "g": self.g, "u_t": self.u_t.tolist(), "v": self.v.tolist(),
            "F_t_table": self.F_t_table.tolist(), "u_b": self.u_b.tolist(), "F_b_table": self.F_b_table.tolist(),
            "meta": self.meta,
        }

    @classmethod
    def from_dict(cls, d: dict) -> NominalModel:
        """Build from :meth:`to_dict` output or a config section (same keys).

        Parameters
        ----------
        d : dict
            mass, rho_air, c_d, area, T, u_t, v, F_t_table, u_b, F_b_table [, crr, g, meta].
        """
        need = ("mass", "rho_air", "c_d", "area", "T", "u_t", "v", "F_t_table", "u_b", "F_b_table")
        missing = [k for k in need if k not in d]
        if missing:
            raise ConfigError(f"nominal model: missing {', '.join(missing)}")
        extra = set(d) - set(need) - {"crr", "g", "meta"}
        if extra:
            raise ConfigError(f"nominal model: unknown keys {sorted(extra)}")
        try:
            return cls(float(d["mass"]), float(d["rho_air"]), float(d["c_d"]), float(d["area"]), float(d["T"]),
                       np.asarray(d["u_t"], float), np.asarray(d["v"], float), np.asarray(d["F_t_table"], float),
                       np.asarray(d["u_b"], float), np.asarray(d["F_b_table"], float), float(d.get("crr", 0.0)),
                       float(d.get("g", G_STD)), dict(d.get("meta", {})))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"nominal model: non-numeric entry ({exc})") from None

    def save(self, path) -> Path:
        """Write ``.json`` or ``.npz`` (no pickle).

        Parameters
        ----------
        path : path-like
            Target file; its suffix picks the format.
        """
        path = Path(path)
        if path.suffix == ".json":
            path.write_text(json.dumps(self.to_dict(), indent=1))
        elif path.suffix == ".npz":
            d = self.to_dict()
            meta = json.dumps(d.pop("meta"))
            np.savez(path, meta=np.array(meta), **{k: np.asarray(v) for k, v in d.items()})
        else:
            raise ConfigError(f"nominal model: save to .json or .npz, not {path.suffix!r}")
        return path

    @classmethod
    def load(cls, path) -> NominalModel:
        """Read what :meth:`save` wrote.

        Parameters
        ----------
        path : path-like
            A ``.json`` or ``.npz`` file.
        """
        path = Path(path)
        if path.suffix == ".json":
            try:
                return cls.from_dict(json.loads(path.read_text()))
            except json.JSONDecodeError as exc:
                raise ConfigError(f"{path}: not valid JSON: {exc}") from None
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
            meta = json.loads(str(d.pop("meta")))
            d = {k: (float(v) if v.ndim == 0 else v) for k, v in d.items()}
            d["meta"] = meta
            return cls.from_dict(d)
        raise ConfigError(f"nominal model: load .json or .npz, not {path.suffix!r}")
