"""The identification bench for any plant: the chassis-dyno tests through ``reset``/``step``.

A plant that only offers the :class:`~ulmlpv.vehicle.interface.TruthPlant` protocol has no
roller that holds its speed; ``reset(v)`` is the roller instead. Each test point is

    reset(v_j);  hold pedal u for settle_s;  F_net = m mean(a) over the last average_s,
    v_bar = mean(v) over the same window

and the row of one pedal, F_net(u, v_bar_j), is interpolated back onto the speed grid
(``v_bar`` drifts from v_j by at most a_max settle_s, which is why the settle time is
short: the bench picks it from the measured actuator lag, see
:func:`~ulmlpv.vehicle.identification.identify_nominal`). The bench runs on a flat
road without wind (``grade``/``wind`` attributes, if the plant has them, are zeroed for
the tests and restored), reads only the plant's own measurement ``v`` and ``a``, and
names what the plant lacks when a test is impossible.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ulmlpv.errors import ConfigError


def plant_name(plant) -> str:
    """The name a message gives a plant: its ``name`` attribute, else its class name.

    Parameters
    ----------
    plant : object
        A truth plant (:class:`~ulmlpv.vehicle.interface.TruthPlant`).
    """
    return getattr(plant, "name", None) or type(plant).__name__


def plant_mass(plant, mass: float | None) -> float:
    """The mass the bench converts acceleration to force with (kg): ``mass``, else ``plant.mass``."""
    if mass is not None:
        return float(mass)
    m = getattr(plant, "mass", None)
    if isinstance(m, (int, float)) and math.isfinite(m) and m > 0:
        return float(m)
    raise ConfigError(
        f"identification of plant {plant_name(plant)}: the bench needs the vehicle mass to turn the measured "
        "acceleration into force, and the plant has no positive 'mass' attribute (kg)",
        hint="give the plant a 'mass' attribute, or set nominal.mass_kg in the scenario",
    )


class _Flat:
    """Zero the plant's grade/wind for the bench and restore them afterwards."""

    def __init__(self, plant):
        self.plant = plant
        self.saved = {k: getattr(plant, k) for k in ("grade", "wind") if hasattr(plant, k)}

    def __enter__(self):
        for k in self.saved:
            setattr(self.plant, k, 0.0)
        return self

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            setattr(self.plant, k, v)
        return False


def _read(m, plant, where: str) -> tuple[float, float]:
    try:
        v, a = float(m.v), float(m.a)
    except AttributeError as exc:
        raise ConfigError(
            f"identification of plant {plant_name(plant)}: {where} returned {type(m).__name__}, "
            f"which lacks {exc.name!r}",
            hint="step() must return a measurement with v (m/s) and a (m/s^2); see ulmlpv.vehicle.interface",
        ) from None
    except (TypeError, ValueError):
        raise ConfigError(f"identification of plant {plant_name(plant)}: {where} returned non-numeric v or a") from None
    return v, a


class PlantBench:
    """Bench tests on a plant through its ``reset(v0)`` / ``step(u, dt)`` (see the module docstring).

    Parameters
    ----------
    plant : TruthPlant
    mass : float
        kg, converts the measured acceleration to force.
    dt : float
        Plant step, s.
    progress : callable(done, total) or None
        Called after every test point.
    map_points : callable, optional
        ``map_points(points, n_steps, n_avg, mass, dt) -> [(F_net, v_bar, plant steps)]`` for the
        force map's points, (v0, u) each (:func:`ulmlpv.vehicle.identification.identify_nominal`); None: here,
        one after another.
    """

    #: ``map_points`` is used when the map would take longer than this here, s (estimated from the
    #: plant's time per step in the step tests): starting workers costs a few seconds.
    parallel_min_s = 20.0

    def __init__(self, plant, mass: float, dt: float = 1e-3, progress=None, map_points=None):
        self.plant, self.mass, self.dt = plant, float(mass), float(dt)
        self.progress = progress
        self.map_points = map_points
        self.seconds = 0.0  # wall time spent stepping the plant here
        self.done, self.total = 0, 0
        self.steps = 0

    def _start(self, v0: float) -> None:
        try:
            self.plant.reset(float(v0))
        except TypeError as exc:
            raise ConfigError(
                f"identification of plant {plant_name(self.plant)}: reset({v0}) failed ({exc}); the bench "
                "restarts the plant at each test speed",
                hint="reset must accept the start speed: def reset(self, v0: float = 0.0)",
            ) from None

    def run(self, v0: float, u_seq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured (v, a) after each step of the pedal sequence ``u_seq`` from ``reset(v0)``.

        Parameters
        ----------
        v0 : float
            Start speed, m/s.
        u_seq : ndarray
            Signed pedal (%) for each plant step of ``dt``.
        """
        t0 = time.perf_counter()
        self._start(v0)
        n = len(u_seq)
        v = np.empty(n)
        a = np.empty(n)
        step, dt = self.plant.step, self.dt
        for k in range(n):
            m = step(float(u_seq[k]), dt)
            if k == 0:
                v[0], a[0] = _read(m, self.plant, "step()")
                if abs(v[0] - v0) > 0.5 + 10.0 * dt * max(abs(a[0]), 1.0):
                    raise ConfigError(
                        f"identification of plant {plant_name(self.plant)}: reset({v0:g}) did not start the plant "
                        f"at {v0:g} m/s (measured {v[0]:.3g} m/s after one step)",
                        hint="reset(v0) must set the speed to v0: the bench uses it as its roller",
                    )
                continue
            v[k], a[k] = m.v, m.a
        self.steps += n
        self.seconds += time.perf_counter() - t0
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            raise ConfigError(f"identification of plant {plant_name(self.plant)}: non-finite v or a on the bench "
                              f"from {v0:g} m/s")
        return v, a

    def point(self, v0: float, u: float, n_steps: int, n_avg: int) -> tuple[float, float]:
        """(F_net, v_bar) of one settled test point: pedal u held n_steps from reset(v0).

        Parameters
        ----------
        v0 : float
            Start speed, m/s.
        u : float
            Signed pedal, %.
        n_steps : int
            Plant steps the pedal is held.
        n_avg : int
            Last steps averaged for the force (N) and the speed (m/s).
        """
        v, a = self.run(v0, np.full(n_steps, float(u)))
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.total)
        return self.mass * float(np.mean(a[-n_avg:])), float(np.mean(v[-n_avg:]))

    def points(self, points, n_steps: int, n_avg: int) -> list[tuple[float, float, int]]:
        """(F_net, v_bar, plant steps) of each (v0, u) test point, one after another on this plant
        (the work a ``map_points`` worker does on its own instance, :class:`PlantBench`).

        Parameters
        ----------
        points : sequence of (float, float)
            Start speed (m/s) and signed pedal (%) of each point.
        n_steps : int
            Plant steps each pedal is held.
        n_avg : int
            Last steps averaged.
        """
        out = []
        with _Flat(self.plant):
            for v0, u in points:
                f, vb = self.point(v0, u, n_steps, n_avg)
                out.append((f, vb, n_steps))
        return out

    def force_map(self, v_grid, pedals, settle_s: float, average_s: float) -> np.ndarray:
        """F_net (N) on the grid, shape (len(pedals), len(v_grid)), each row re-gridded from v_bar.

        Parameters
        ----------
        v_grid : array_like
            Start speeds of the test points, m/s.
        pedals : array_like
            Signed pedals of the rows, %.
        settle_s : float
            Time each point is held, s.
        average_s : float
            Final part of it averaged, s (shorter than ``settle_s``).
        """
        n_steps = int(round(settle_s / self.dt))
        n_avg = max(1, int(round(average_s / self.dt)))
        if n_avg >= n_steps:
            raise ConfigError("identification: average_s must be shorter than settle_s")
        v_grid = np.asarray(v_grid, float)
        out = np.zeros((len(pedals), len(v_grid)))
        points = len(pedals) * len(v_grid)
        here_s = self.seconds / max(self.steps, 1) * n_steps * points
        if self.map_points is not None and here_s > self.parallel_min_s:
            done = self.map_points([(float(v), float(u)) for u in pedals for v in v_grid], n_steps, n_avg,
                                   self.mass, self.dt)
            self.steps += sum(int(d[2]) for d in done)
            self.done += len(done)
            rows = [done[i * len(v_grid):(i + 1) * len(v_grid)] for i in range(len(pedals))]
        else:
            with _Flat(self.plant):
                rows = [[self.point(v, u, n_steps, n_avg) for v in v_grid] for u in pedals]
        for i, pts in enumerate(rows):
            f = np.array([p[0] for p in pts])
            vb = np.array([p[1] for p in pts])
            order = np.argsort(vb, kind="stable")
            out[i] = np.interp(v_grid, vb[order], f[order]) if len(v_grid) > 1 else f
        return out

    def step_trace(self, v0: float, u_seq) -> np.ndarray:
        """Force trace m a (N) of a pedal sequence from reset(v0) (a step test).

        Parameters
        ----------
        v0 : float
            Start speed, m/s.
        u_seq : array_like
            Signed pedal (%) for each plant step.
        """
        with _Flat(self.plant):
            _, a = self.run(v0, np.ascontiguousarray(u_seq, dtype=float))
        return self.mass * a


def fit_drag(v, f_coast) -> tuple[float, dict]:
    """k (N s^2/m^2) of a coast-down row: -F_net(0, v) = c0 + c1 v + k v^2, all >= 0 (least squares).

    Parameters
    ----------
    v : array_like
        Speeds of the row, m/s.
    f_coast : array_like
        Net force at zero pedal at those speeds, N (negative: the car slows).

    Returns
    -------
    k, record : float, dict
        The drag coefficient and the fit record (coefficients, rms residual, N).
    """
    v = np.asarray(v, float)
    y = -np.asarray(f_coast, float)
    A = np.column_stack([np.ones_like(v), v, v * v])
    from scipy.optimize import nnls  # lazy: see tests/architecture/import_graph.py
    coef, res = nnls(A, y)
    rms = float(res / math.sqrt(len(v)))
    return float(coef[2]), {"c0_N": float(coef[0]), "c1_Ns_per_m": float(coef[1]), "k_Ns2_per_m2": float(coef[2]),
                            "rms_residual_N": rms}
