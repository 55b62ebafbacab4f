"""One closed-loop run of a stage, as a typed task that can cross process boundaries.

A stage's runs are :class:`SimTask` values (plain data: the scenario as JSON, file paths,
names, a profile spec, flags), so that any worker process can run them. A task's result is
:func:`summarise_run`'s summary: tracking metrics (m/s), effort (pedal activity %/s,
throttle/brake switches), divergence and oscillation flags, drivability events, and with
``keep_series`` the logged signals. A run depends only on (plant, controller, profile,
noise seed): the same task gives the same numbers in any process.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ulmlpv.config.schema import Scenario
from ulmlpv.design.lpv import load_controller
from ulmlpv.design.vehicle import runtime_controllers
from ulmlpv.experiments.profiles import ProfileSpec, make_profile
from ulmlpv.experiments.statistics import pedal_activity, pedal_switches
from ulmlpv.experiments.truth import truth_run
from ulmlpv.simulation.actuation import from_config
from ulmlpv.simulation.closed_loop import SimResult, simulate
from ulmlpv.simulation.events import brake_near_upshifts
from ulmlpv.simulation.metrics import fraction_after_events, mae, max_abs, rms, switch_times, time_outside_band
from ulmlpv.simulation.profiles import Profile
from ulmlpv.vehicle.nominal import NominalModel
from ulmlpv.vehicle.scenario import build_vehicle

#: A closed loop that switches between throttle and brake more than this often (per second, on
#: average) or keeps the pedal saturated more than this fraction of the time is a limit cycle:
#: the "too small alpha" oscillation of paper §2.3. Normal runs here: 0.1-0.25 switches/s.
OSCILLATION_SWITCH_RATE = 1.0
OSCILLATION_SATURATION = 0.3
#: A pedal at or beyond this magnitude (%) counts as saturated.
SATURATED_PEDAL_PCT = 99.9
#: a throttle/brake switch this soon after a gear change (s) is counted as following the shift
SHIFT_WINDOW_S = 0.5
#: Floor of a run's duration (s), so that the switch rate of an empty run is defined.
MIN_DURATION_S = 1e-9


@dataclass(frozen=True)
class SimTask:
    """One (controller, profile) run of a stage.

    Parameters
    ----------
    scenario : dict
        The validated scenario as JSON (``Scenario.model_dump(mode="json")``), shared by
        every task of a stage (the batched route groups tasks by this object).
    nominal : str
        Path of the identified nominal model (``nominal.json``).
    synth_dirs : dict
        Synthesis folder by design name or controller name (a tuned baseline has its own);
        empty for the iP controller.
    controller : str
        Controller name (:data:`ulmlpv.design.vehicle.CONTROLLERS`).
    profile : RandomSpec or CycleSpec
        The reference profile and the run's noise seed.
    keep_series : bool
        Keep the logged signals in the summary (``series``).
    truth : dict, optional
        Robustness truth changes (:func:`ulmlpv.experiments.truth.truth_changes`); empty or
        None for the scenario's own plant.
    """

    scenario: dict
    nominal: str
    synth_dirs: dict
    controller: str
    profile: ProfileSpec
    keep_series: bool = False
    truth: dict | None = None

    @property
    def noise_seed(self) -> int:
        """The run's noise seed (the profile spec's)."""
        return int(self.profile.noise_seed)


def tasks_for(sc: Scenario, nominal: Path | str, synth_dirs: dict, controllers, specs, keep=False,
              truth: dict | None = None) -> list[SimTask]:
    """Every (profile, controller) task of a stage, profile-major, on one shared scenario JSON.

    Parameters
    ----------
    sc : Scenario
        The scenario the runs use.
    nominal : path
        The nominal model file.
    synth_dirs : dict
        Synthesis folders (see :class:`SimTask`).
    controllers : sequence of str
        Controller names, in the order each profile runs them.
    specs : sequence of RandomSpec and CycleSpec
        The profiles.
    keep : bool or callable
        Keep the logged series; a callable ``keep(k)`` decides per profile position k.
    truth : dict, optional
        Truth changes of every task (robustness).
    """
    sc_json = sc.model_dump(mode="json")
    keep_of = keep if callable(keep) else (lambda k: bool(keep))
    return [SimTask(sc_json, str(nominal), synth_dirs, n, sp, keep_of(k), truth)
            for k, sp in enumerate(specs) for n in controllers]


def task_setup(task: SimTask):
    """(scenario, run-time controller, actuation parameters) of a task: what every run of one
    controller in a stage shares.

    Parameters
    ----------
    task : SimTask
        Any task of the controller.
    """
    sc = Scenario.model_validate(task.scenario)
    nm = NominalModel.load(task.nominal)
    designs = {}
    if task.controller != "ip":
        designs = {n: load_controller(Path(p) / "controller.npz") for n, p in task.synth_dirs.items()}
    ctrl = runtime_controllers(sc, designs, nm, [task.controller])[task.controller]
    return sc, ctrl, from_config(sc.simulation.actuation)


def simulate_task(task: SimTask) -> dict:
    """One run's summary (:func:`summarise_run`); module-level so that it can run in a worker process.

    Parameters
    ----------
    task : SimTask
        The run. Its ``truth`` changes (robustness) change only the truth plant and its sensors.
    """
    sc, ctrl, actuation = task_setup(task)
    prof = make_profile(sc, task.profile)
    seed = task.noise_seed
    if not task.truth:
        veh = build_vehicle(sc, seed=seed)
        res = simulate(veh, ctrl, prof, seed=seed, dt=sc.simulation.plant_dt, actuation=actuation)
    else:
        res = truth_run(sc, ctrl, prof, seed, task.truth, actuation)
    return summarise_run(res, prof, task.controller, task.keep_series)


def summarise_run(res: SimResult, prof: Profile, name: str, keep: bool) -> dict:
    """The metrics of one run (see the module docstring), as plain data.

    Parameters
    ----------
    res : SimResult
        The run's logs.
    prof : Profile
        Its reference profile (the ``source`` trace of a drive cycle sets the band).
    name : str
        Controller name.
    keep : bool
        Keep the logged signals under ``series``.
    """
    d = res.data
    ok = np.isfinite(d["e"])
    e = d["e"][ok]
    out = {
        "controller": name,
        "profile": prof.name,
        "diverged": bool(res.diverged),
        "diverged_at": res.diverged_at,
        "divergence_signal": res.divergence_signal,
        "mae": mae(e) if e.size else float("nan"),
        "rms": rms(e) if e.size else float("nan"),
        "max": max_abs(e) if e.size else float("nan"),
        "pedal_activity": pedal_activity(d["u"][ok], float(prof.dt)),
        "mean_abs_u": float(np.mean(np.abs(d["u"][ok]))) / 100.0 if ok.any() else float("nan"),
        "switches": pedal_switches(d["u"][ok]),
    }
    duration = max(float(d["t"][ok][-1] - d["t"][0]), MIN_DURATION_S) if ok.any() else MIN_DURATION_S
    out["duration_s"] = duration
    out["switch_rate"] = out["switches"] / duration
    out["saturated_fraction"] = float(np.mean(np.abs(d["u"][ok]) >= SATURATED_PEDAL_PCT)) if ok.any() else 1.0
    out["oscillating"] = bool(out["switch_rate"] > OSCILLATION_SWITCH_RATE
                              or out["saturated_fraction"] > OSCILLATION_SATURATION)
    out["switches_after_shift"], out["time_after_shift"] = switches_after_shift(d, ok)
    # drivability: brake > 5 % while the reference accelerates within +-1 s of an upshift
    n_ok = min(len(d["t"]), len(prof.a))
    ev = brake_near_upshifts(d["t"][:n_ok], d["gear"][:n_ok], d["brake"][:n_ok], prof.a[:n_ok])
    out["upshifts"] = ev["upshifts"]
    out["shift_brake_events"] = ev["events"]
    if prof.source is not None and not res.diverged:
        t_src, v_src = prof.source
        out["outside_band"] = time_outside_band(d["t"], d["v"], t_src, v_src)
    else:
        # random profiles: the same +-2 mph / +-1 s band around the reference itself
        out["outside_band"] = time_outside_band(d["t"][ok], d["v"][ok], prof.t, prof.v) if not res.diverged else 1.0
    if keep:
        out["series"] = {k: np.asarray(v) for k, v in d.items()}
    return out


def switches_after_shift(d: dict, ok: np.ndarray) -> tuple[float | None, float]:
    """Fractions of the throttle/brake switches, and of the time, within :data:`SHIFT_WINDOW_S` after a gear change.

    The second is the chance level: with shifts every 0.25 s every switch follows one.

    Parameters
    ----------
    d : dict of ndarray
        A run's logged columns (``t``, ``gear``, ``u``).
    ok : ndarray of bool
        The samples to count (the finite ones).

    Returns
    -------
    (float or None, float)
        The fraction of the switches (None when there is no switch) and the chance level.
    """
    t, gear = d["t"][ok], d["gear"][ok]
    shifts = t[1:][np.diff(gear) != 0]
    f = fraction_after_events(switch_times(t, d["u"][ok]), shifts, SHIFT_WINDOW_S)
    chance = fraction_after_events(t, shifts, SHIFT_WINDOW_S) if t.size else 0.0
    return (None if not np.isfinite(f) else f), float(chance)
