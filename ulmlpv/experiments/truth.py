"""The changed truth plant of a robustness case: what the vehicle section of a scenario cannot say.

A case changes the truth vehicle through the scenario's ``vehicle`` section (preset, payload,
grade, friction, accelerometer noise: :func:`ulmlpv.experiments.cases.case_scenario`)
and, for what that section cannot express, through *truth changes* applied to one run:

``grade_step``  the road grade jumps to ``to_pct`` % at ``at_s`` s
``brake_fade``  the brake torque scaled by this factor
``accel_bias``  a constant offset (m/s^2) on the measured acceleration

The nominal model and the controllers never see any of it.
"""

from __future__ import annotations

import numpy as np

from ulmlpv.config.schema import RobustnessCase, Scenario
from ulmlpv.simulation.closed_loop import SimResult, simulate
from ulmlpv.simulation.faults import with_accel_bias
from ulmlpv.simulation.profiles import Profile
from ulmlpv.vehicle.presets import load_preset
from ulmlpv.vehicle.scenario import build_vehicle


def truth_changes(case: RobustnessCase) -> dict:
    """The truth changes of a case (see the module docstring) as plain data for a run's task.

    Parameters
    ----------
    case : RobustnessCase
        One entry of the scenario's ``robustness.cases``.
    """
    out: dict = {}
    if case.grade_step is not None:
        out["grade_step"] = case.grade_step.model_dump()
    if case.brake_fade is not None:
        out["brake_fade"] = float(case.brake_fade)
    if case.accel_bias is not None:
        out["accel_bias"] = float(case.accel_bias)
    return out


def grade_signal(t: np.ndarray, grade_pct: float, step: dict | None) -> np.ndarray:
    """Grade (rise/run) per controller sample: ``grade_pct``, then ``step['to_pct']`` from ``step['at_s']`` on.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times (s).
    grade_pct : float
        The road grade before the step (%).
    step : dict or None
        ``{"at_s": s, "to_pct": %}``; None for a constant grade.
    """
    g = np.full(np.shape(t), grade_pct / 100.0)
    if step:
        g[np.asarray(t) >= step["at_s"]] = step["to_pct"] / 100.0
    return g


def truth_run(sc: Scenario, ctrl, prof: Profile, seed: int, truth: dict, actuation=None) -> SimResult:
    """One closed-loop run on the changed truth plant, through the same actuation layer as every run.

    Parameters
    ----------
    sc : Scenario
        The scenario whose ``vehicle`` section is already the case's.
    ctrl : KernelController
        The run-time controller (unchanged by the case; an ``accel_bias`` wraps its input).
    prof : Profile
        The reference profile.
    seed : int
        The run's noise seed.
    truth : dict
        The case's :func:`truth_changes`.
    actuation : ndarray, optional
        The actuation layer's parameter vector (:func:`ulmlpv.simulation.actuation.from_config`).
    """
    over = {}
    if "brake_fade" in truth:
        base = load_preset(sc.vehicle.preset)["brakes"]["max_torque_nm"]
        over["brakes__max_torque_nm"] = truth["brake_fade"] * base
    veh = build_vehicle(sc, seed=seed, **over)
    if "accel_bias" in truth:
        ctrl = with_accel_bias(ctrl, truth["accel_bias"])
    grade = None
    if "grade_step" in truth:
        grade = grade_signal(prof.t, sc.vehicle.road.grade_pct, truth["grade_step"])
    return simulate(veh, ctrl, prof, seed=seed, dt=sc.simulation.plant_dt, grade=grade, actuation=actuation)
