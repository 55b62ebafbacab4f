"""The ``export-fmu`` stage: a scenario's run-time controller as an FMI 2.0 source FMU, verified.

The controller is the one ``ulmlpv simulate`` runs (the cached design, the scenario's run-time
settings and actuation layer, the identified nominal model for the feedforward). Before the
FMU is published it is checked (:func:`verify_export`): a closed-loop run of the in-process
controller on the scenario's truth plant along its first profile is recorded, the recording is
replayed through the in-process kernel (which must give the run's pedal exactly) and through
the exported FMU in fmpy; the two must agree bit for bit (or within :data:`AGREEMENT`, where a
nominal model with rolling resistance meets a C library whose ``tanh`` rounds otherwise than
numpy's). The entry holds ``<controller>.fmu`` and ``export.json`` (what was exported and what
the check found).
"""

from __future__ import annotations

import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.design.lpv import load_controller
from ulmlpv.design.vehicle import CONTROLLERS, runtime_controllers
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.experiments.profiles import make_profile, profile_specs
from ulmlpv.experiments.runs import Context, StageOutcome
from ulmlpv.experiments.stages import designs_needed, stage_config, synth_stage
from ulmlpv.export.fmu import OUTPUTS, Recording, compile_flags, compiler, export_fmu, replay, run_fmu
from ulmlpv.io import write_json
from ulmlpv.simulation.actuation import from_config
from ulmlpv.simulation.closed_loop import simulate
from ulmlpv.simulation.profiles import Profile
from ulmlpv.vehicle.nominal import NominalModel
from ulmlpv.vehicle.scenario import build_vehicle

__all__ = ["EXPORTABLE", "ExportCheck", "export_stage", "verify_export"]

#: The controllers ``export-fmu`` writes: every controller of the comparison.
EXPORTABLE = tuple(c for c in CONTROLLERS if c != "lpv_only_untuned")
#: The verification run is at most this long, s (a drive cycle is cut).
VERIFY_MAX_S = 300.0
#: The largest |FMU - in-process| of any output accepted when they are not bit-identical (% or SI).
AGREEMENT = 1e-9


@dataclass(frozen=True)
class ExportCheck:
    """What :func:`verify_export` found.

    Parameters
    ----------
    samples : int
        Controller samples replayed.
    profile : str
        The profile of the recorded run.
    replay_matches_run : bool
        The in-process replay gives the recorded run's applied pedal bit for bit.
    bit_identical : bool or None
        Every output of the FMU equals the in-process replay's, bit for bit (None: not run,
        the FMU has no binary).
    max_abs_difference : dict
        Per output, the largest |FMU - in-process| (0.0 when bit-identical).
    """

    samples: int
    profile: str
    replay_matches_run: bool
    bit_identical: bool | None
    max_abs_difference: dict


def _compiler_identity() -> str | None:
    cc = compiler()
    if cc is None:
        return None
    try:
        done = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return cc
    return f"{cc}: {(done.stdout.splitlines() or [''])[0]}"


def check_exportable(controller: str) -> None:
    """``--controller`` is one :data:`EXPORTABLE` names (before any work).

    Raises
    ------
    ConfigError
        Another name.
    """
    if controller not in EXPORTABLE:
        raise ConfigError(f"--controller {controller}: not a controller of the comparison",
                          hint=f"one of {', '.join(EXPORTABLE)}")


def verify_export(fmu: Path, ctrl, actuation_params, nominal: NominalModel, sc) -> ExportCheck:
    """Replay a recorded closed-loop run through the in-process controller and the exported FMU.

    Parameters
    ----------
    fmu : Path
        The exported FMU (with its binary).
    ctrl : KernelController
        The in-process controller it was exported from.
    actuation_params : ndarray
        Its actuation layer.
    nominal : NominalModel
        The nominal model of its feedforward.
    sc : Scenario
        The scenario (truth plant, first profile, noise seed).
    """
    spec = profile_specs(sc)[0]
    prof = make_profile(sc, spec)
    if prof.duration > VERIFY_MAX_S:
        m = int(np.searchsorted(prof.t, prof.t[0] + VERIFY_MAX_S, side="right"))
        prof = Profile(prof.t[:m], prof.v[:m], prof.a[:m], prof.jerk[:m], prof.name,
                       None if prof.grade is None else prof.grade[:m], None)
    seed = int(spec.noise_seed)
    res = simulate(build_vehicle(sc, seed=seed), ctrl, prof, seed=seed, dt=sc.simulation.plant_dt,
                   actuation=actuation_params)
    n = int(np.isfinite(res.data["u"]).sum())  # the samples run (a diverged run stops early)
    rec = Recording.from_run(prof.resample(ctrl.h) if abs(prof.dt - ctrl.h) > 1e-12 else prof,
                             {k: np.asarray(v)[:n] for k, v in res.data.items()})
    ref = replay(ctrl, rec, actuation_params=actuation_params, nominal=nominal if ctrl.uses_feedforward else None)
    matches_run = bool(np.array_equal(ref[:, 0], np.asarray(res.data["u"])[:len(rec)]))
    got = run_fmu(fmu, rec)
    diff = {name: float(np.max(np.abs(got[:, j] - ref[:, j]))) if len(rec) else 0.0
            for j, name in enumerate(OUTPUTS)}
    same = bool(np.array_equal(got, ref))
    return ExportCheck(samples=len(rec), profile=prof.name, replay_matches_run=matches_run, bit_identical=same,
                       max_abs_difference=diff)


def export_stage(ctx: Context, loaded: LoadedScenario, controller: str = "lpv_ulm") -> StageOutcome:
    """Export one controller of the scenario as an FMU (cached: the designs, the scenario's run-time
    sections and the compiler key the entry).

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.
    controller : str
        One of :data:`EXPORTABLE`.

    Raises
    ------
    NumericalError
        The FMU does not give the in-process controller's pedal (nothing is published).
    """
    check_exportable(controller)
    sc = loaded.scenario
    syn = synth_stage(ctx, loaded, names=designs_needed([controller]))
    cc = _compiler_identity()

    def write(folder: Path) -> dict:
        nm = NominalModel.load(syn.nominal_file)
        designs = {n: load_controller(Path(p) / "controller.npz") for n, p in syn.paths.items()}
        ctrl = runtime_controllers(sc, designs, nm, [controller])[controller]
        ap = from_config(sc.simulation.actuation)
        exported = export_fmu(ctrl, folder / f"{controller}.fmu", actuation_params=ap,
                              nominal=nm if ctrl.uses_feedforward else None,
                              description=f"ulmlpv {controller} of scenario {sc.name}: one sample per "
                                          f"{ctrl.h:g} s communication step")
        check = verify_export(exported.path, ctrl, ap, nm, sc) if exported.compiled else None
        if check is not None:
            worst = max(check.max_abs_difference.values(), default=0.0)
            # bit for bit, or (a rolling-resistance feedforward: numpy's tanh and the C library's may
            # round differently) within AGREEMENT of every output
            if not check.replay_matches_run or not (check.bit_identical or worst <= AGREEMENT):
                raise NumericalError(
                    f"export-fmu: the exported {controller} FMU does not reproduce the in-process controller "
                    f"(largest difference {worst:.3g} over {check.samples} samples of {check.profile}; the "
                    f"in-process replay {'matches' if check.replay_matches_run else 'does not match'} the run)",
                    hint="report it with the run folder: the C kernel and the Python kernel have drifted apart")
        summary = {
            "controller": controller, "fmu": exported.path.name, "model_identifier": exported.model_identifier,
            "guid": exported.guid, "h": exported.h, "compiled": exported.compiled, "compiler": cc,
            "compile_flags": compile_flags() if exported.compiled else None, "n_parameters": exported.n_parameters,
            "feedforward": ctrl.uses_feedforward, "check": asdict(check) if check is not None else None,
        }
        write_json(folder / "export.json", summary)
        return summary

    config = {"controller": controller, "compiler": cc, **stage_config(loaded, "export-fmu")}
    return ctx.run_stage("export-fmu", config, write, upstream=syn.keys)
