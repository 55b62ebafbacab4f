"""Failed runs: which runs failed, why, what to try, and the evidence kept in the run folder.

A run *fails* when it diverges (a non-finite signal, or the speed leaving the physical range)
or oscillates (:data:`~ulmlpv.experiments.tasks.OSCILLATION_SWITCH_RATE`,
:data:`~ulmlpv.experiments.tasks.OSCILLATION_SATURATION`: the "too small alpha" limit cycle
of paper §2.3). A stage whose runs fail raises the :class:`~ulmlpv.errors.DivergenceError`
of :func:`divergence_error` (exit 3) after :func:`keep_failed_runs` has written the metrics
of every run and the logs of the failing ones into the run folder (never into the cache).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ulmlpv.errors import DivergenceError
from ulmlpv.experiments.parallel import run_tasks
from ulmlpv.experiments.runs import Context
from ulmlpv.experiments.tasks import OSCILLATION_SWITCH_RATE, SHIFT_WINDOW_S, SimTask, simulate_task
from ulmlpv.io import write_rows

#: Controllers with a ULM loop (the only ones whose oscillation alpha explains).
ULM_CONTROLLERS = ("lpv_ulm", "ip")
#: at most this many failing runs are re-run to keep their logs (the first ones, in task order)
MAX_FAILED_LOGS = 10
#: The columns of ``runs.csv`` in the run folder of a failed stage.
FAILED_RUN_COLUMNS = ("controller", "profile", "diverged", "diverged_at", "divergence_signal", "oscillating",
                      "switch_rate", "saturated_fraction", "switches_after_shift", "time_after_shift", "mae", "rms",
                      "max", "outside_band", "pedal_activity", "switches")
#: Most switches follow a gear change (this fraction at least) ...
SHIFT_EXCITED_FRACTION = 0.5
#: ... and at least this many times as often as chance.
SHIFT_EXCITED_OVER_CHANCE = 2.0


def shift_excited(r: dict) -> bool:
    """Whether a run's switches mostly follow gear changes, at least twice as often as chance.

    Parameters
    ----------
    r : dict
        A run summary (:func:`ulmlpv.experiments.tasks.summarise_run`).
    """
    f, chance = r.get("switches_after_shift"), r.get("time_after_shift") or 0.0
    return f is not None and f >= SHIFT_EXCITED_FRACTION and f >= SHIFT_EXCITED_OVER_CHANCE * chance


def describe_failure(r: dict) -> str:
    """How a failed run failed, in one sentence.

    Parameters
    ----------
    r : dict
        A diverged or oscillating run summary.
    """
    if r["diverged"]:
        return f"diverged at t = {r['diverged_at']:.3f} s ({r['divergence_signal']})"
    text = (f"oscillates: {r['switch_rate']:.2f} throttle/brake switches per second, pedal saturated "
            f"{100 * r['saturated_fraction']:.0f} % of the time")
    if shift_excited(r):
        text += (f"; {100 * r['switches_after_shift']:.0f} % of the switches come within {SHIFT_WINDOW_S} s after a "
                 f"gear change (against {100 * r['time_after_shift']:.0f} % of the time): the shifts excite it")
    return text


def unstable_runs(runs: list[dict], controllers=None) -> list[dict]:
    """The diverged or oscillating runs, of the given controllers only if any are given.

    Parameters
    ----------
    runs : list of dict
        Run summaries.
    controllers : collection of str, optional
        Only these controllers' runs count.
    """
    return [r for r in runs if (r["diverged"] or r["oscillating"])
            and (controllers is None or r["controller"] in controllers)]


def failure_hint(bad: list[dict]) -> str | None:
    """The hint that fits the failures: the "too small alpha" one only for an oscillating
    ULM loop (paper §2.3), not for a non-finite signal or a reference the car cannot follow.

    Parameters
    ----------
    bad : list of dict
        The failed run summaries.
    """
    if any(b["oscillating"] and not b["diverged"] and b["controller"] in ULM_CONTROLLERS
           and b["switch_rate"] > OSCILLATION_SWITCH_RATE for b in bad):
        return "a too small ulm.alpha makes the ULM loop oscillate (paper §2.3); try a larger alpha"
    if any(b["oscillating"] and not b["diverged"] for b in bad):
        return "the pedal stays saturated: the reference asks for more than the vehicle can do"
    if any(b["diverged"] and "finite" in str(b.get("divergence_signal")) for b in bad):
        return "a signal became NaN or infinite: check the plant's measurements and the controller's inputs"
    if any(b["diverged"] for b in bad):
        return "the speed left the physical range: check that the reference is one the vehicle can follow"
    return None


def divergence_error(runs: list[dict], controllers=None) -> DivergenceError | None:
    """The error a stage raises for its failed runs, or None when none failed.

    Parameters
    ----------
    runs : list of dict
        Every run summary of the stage.
    controllers : collection of str, optional
        Only these controllers' failures fail the stage.
    """
    bad = unstable_runs(runs, controllers)
    if not bad:
        return None
    r = bad[0]
    shifty = [b for b in bad if shift_excited(b)]
    hint = None  # the general hint comes from failure_hint
    if shifty and len(shifty) * 2 >= len(bad):
        hint = (f"{len(shifty)} of the {len(bad)} failing runs switch mostly right after gear changes: the loop "
                "answers each shift's torque interruption with the pedal (a_m drops during the shift and the ULM "
                "passes it through 1/alpha); a larger ulm.alpha damps that answer")
    return DivergenceError(
        f"{len(bad)} of {len(runs)} runs failed; first: controller {r['controller']!r} on {r['profile']!r} "
        f"{describe_failure(r)}",
        hint=hint or failure_hint(bad),
        details={"runs": [{"controller": b["controller"], "profile": b["profile"], "failure": describe_failure(b)}
                          for b in bad]},
    )


def write_series_csv(stem: Path, series: dict) -> None:
    """One diagnostic run's logged signals as ``<stem>.csv``.

    Parameters
    ----------
    stem : Path
        The file path without its suffix.
    series : dict of ndarray
        The logged columns.
    """
    import pandas as pd

    pd.DataFrame(series).to_csv(stem.with_suffix(".csv"), index=False, float_format="%.6g")


def keep_failed_runs(ctx: Context, runs: list[dict], tasks: list[SimTask] | None = None,
                     err: DivergenceError | None = None) -> Path | None:
    """A failed run stage keeps its evidence in the run folder (never in the cache).

    ``<run>/runs.csv``: the metrics of every completed run; ``<run>/diverged/``: the logged
    series of the diverged or oscillating runs. A run that was not logged (``compare`` logs
    only the first profile) is re-run with logging from its task: runs are bit-for-bit
    reproducible from their seeds, so the log is the failing run's own. At most
    :data:`MAX_FAILED_LOGS` are re-run.

    Parameters
    ----------
    ctx : Context
        The command's context (its run record names the run folder; none: nothing is kept).
    runs : list of dict
        Every run summary of the stage, in task order.
    tasks : list of SimTask, optional
        The stage's tasks, to re-run unlogged failing runs.
    err : DivergenceError, optional
        The stage's error; its message gets the folder.

    Returns
    -------
    Path or None
        The ``diverged`` folder.
    """
    if ctx.record is None:
        return None
    folder = ctx.record.path.parent
    write_rows(folder / "runs.csv", runs, FAILED_RUN_COLUMNS)
    d = folder / "diverged"
    d.mkdir(parents=True, exist_ok=True)
    bad = [i for i, r in enumerate(runs) if r["diverged"] or r["oscillating"]]
    redo = [i for i in bad if "series" not in runs[i]][:MAX_FAILED_LOGS] if tasks is not None else []
    if redo:
        ctx.log(f"keeping the logs of {len(redo)} failing runs: re-running them with logging")
        again = run_tasks(simulate_task, [replace(tasks[i], keep_series=True) for i in redo], jobs=ctx.jobs,
                          label="logs", quiet=ctx.quiet)
        for i, r in zip(redo, again):
            runs[i]["series"] = r["series"]
    for i in bad:
        if "series" in runs[i]:
            write_series_csv(d / f"{runs[i]['controller']}__{runs[i]['profile']}", runs[i]["series"])
    if err is not None:
        err.message += f" (logs of the failing runs in {d}, metrics of all {len(runs)} runs in {folder / 'runs.csv'})"
        err.args = (err.message,)
    return d
