"""FMI costs: an FMU plant's step against the built-in plant's, the exported controller's step in a C host.

Prints two tables, each against a reference measured in the same run:

* plant, per 1 ms plant step: the built-in sedan in the compiled closed loop (PI driver, WLTC),
  the test FMU car (``tests/plants/fmu/car.c``, built here with the system compiler) through
  ulmlpv's :class:`~ulmlpv.vehicle.fmu.FmuPlant`, and the same FMU's bare fmpy calls
  (``setReal``, ``doStep``, ``getReal``) for the adapter's own share;
* controller, per 10 ms controller sample: scenarios/paper.yaml's LPV+ULM controller as the
  in-process numba kernel (in a compiled loop) and as the exported FMU, in a C host that loads the
  shared object without Python (``tests/plants/fmu/host.c``) and through fmpy, all three on the
  same recorded closed-loop run (and the outputs checked identical).

Usage: ``python benchmarks/bench_fmu.py [--steps 20000] [--repeat 50]`` (the controller needs
the LPV+ULM design of scenarios/paper.yaml: cached, or synthesised first, about 30 s).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "plants"))


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def plant_rows(folder: Path, steps: int) -> list[tuple[str, float]]:
    """(what, us per 1 ms step) of the three plants."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmu_car import build_car_fmu

    from ulmlpv.config.schema import FmuPlantConfig
    from ulmlpv.simulation import PIDriver, drive_cycle, simulate
    from ulmlpv.vehicle import Vehicle
    from ulmlpv.vehicle.fmu import FmuPlant

    veh = Vehicle.from_preset("sedan")
    pi = PIDriver(h=0.01)
    prof = drive_cycle("wltc_class3b")
    simulate(veh, pi, prof, seed=0)  # compiles (or loads the cache)
    builtin = _best(lambda: simulate(veh, pi, prof, seed=0)) / round((prof.duration + prof.dt) / 1e-3)

    fmu = build_car_fmu(folder)
    cfg = FmuPlantConfig.model_validate({"fmu": str(fmu), "inputs": {"throttle": "gas", "brake": "brake"},
                                         "outputs": {"speed": "v", "acceleration": "a"}, "start_speed": "v0",
                                         "mass": "mass"})
    plant = FmuPlant(cfg)
    plant.reset(10.0)
    u = 20.0 * np.sin(np.arange(steps) * 1e-3)

    def adapter():
        plant.reset(10.0)
        for k in range(steps):
            plant.step(float(u[k]), 1e-3)

    adapted = _best(adapter) / steps
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier="car", instanceName="bare")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()

    def bare():
        t = 0.0
        for k in range(steps):
            slave.setReal([vr["gas"], vr["brake"]], [max(u[k], 0.0) / 100.0, max(-u[k], 0.0) / 100.0])
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=1e-3)
            slave.getReal([vr["v"], vr["a"]])
            t += 1e-3

    raw = _best(bare) / steps
    slave.freeInstance()
    return [("built-in sedan, compiled closed loop (PI driver, WLTC)", builtin * 1e6),
            ("test FMU car through FmuPlant (fmpy)", adapted * 1e6),
            ("the same FMU, bare fmpy setReal/doStep/getReal", raw * 1e6)]


def controller_rows(folder: Path, repeat: int) -> tuple[list[tuple[str, float]], int, bool]:
    """(what, ns per sample), the samples, and whether all three gave the same outputs."""
    from fmu_car import compiler

    import ulmlpv
    from ulmlpv.boundary import M_EXTRA
    from ulmlpv.config import load_scenario
    from ulmlpv.design.scheduled import controller_kernel
    from ulmlpv.design.vehicle import runtime_controllers
    from ulmlpv.experiments.profiles import make_profile, profile_specs
    from ulmlpv.export import Recording, export_fmu, replay, run_fmu
    from ulmlpv.export.fmu import fmi_headers
    from ulmlpv.jit import njit
    from ulmlpv.simulation import simulate
    from ulmlpv.vehicle.scenario import build_vehicle

    scen = ROOT / "scenarios" / "paper.yaml"
    sc = load_scenario(scen).scenario
    d = ulmlpv.synth(scen)
    nm = ulmlpv.identify(scen)
    ctrl = runtime_controllers(sc, {"lpv_ulm": d.controller}, nm, ["lpv_ulm"])["lpv_ulm"]
    spec = profile_specs(sc)[0]
    prof = make_profile(sc, spec)
    res = simulate(build_vehicle(sc, seed=spec.noise_seed), ctrl, prof, seed=spec.noise_seed)
    rec = Recording.from_run(prof, res.data)
    ref = replay(ctrl, rec, nominal=nm)
    n = len(rec)

    # the in-process kernel in a compiled loop, fed the recorded measurements and the replay's pedal
    meas = np.zeros((n, M_EXTRA + 1))
    meas[:, 1], meas[:, 2], meas[:, 3], meas[:, 4] = rec.v_ref, rec.a_ref, rec.v_m, rec.a_m
    meas[:, 5], meas[:, 8] = rec.gear, rec.shift
    meas[1:, 7] = ref[:-1, 0]
    meas[:, M_EXTRA] = ref[:, -1]

    @njit
    def loop(cs, p, meas, out):
        for k in range(meas.shape[0]):
            controller_kernel(cs, p, meas[k], out)

    out = np.zeros(8)
    loop(ctrl.initial_state(rec.v_ref[0]), ctrl.params, meas[:10], out)  # compiles
    kernel = min(_best(lambda: loop(ctrl.initial_state(rec.v_ref[0]), ctrl.params, meas, out))
                 for _ in range(3)) / n

    exported = export_fmu(ctrl, folder / "lpv_ulm.fmu", nominal=nm)
    t0 = time.perf_counter()
    via_fmpy = run_fmu(exported.path, rec)
    fmpy_s = (time.perf_counter() - t0) / n
    exe = folder / "host"
    subprocess.run([compiler(), "-std=c99", "-O2", f"-I{fmi_headers()}", str(ROOT / "tests/plants/fmu/host.c"),
                    "-o", str(exe), "-ldl"], check=True)
    with zipfile.ZipFile(exported.path) as z:
        z.extractall(folder / "x")
    so = folder / "x" / "binaries" / "linux64" / f"{exported.model_identifier}.so"
    np.column_stack([rec.v_ref, rec.a_ref, rec.jerk_ref, rec.v_m, rec.a_m, rec.gear, rec.shift,
                     np.zeros(n)]).astype("<f8").tofile(folder / "in.bin")
    done = subprocess.run([str(exe), str(so), exported.guid, repr(exported.h), str(folder / "in.bin"),
                           str(folder / "out.bin"), str(repeat)], capture_output=True, text=True, check=True)
    c_host = float(done.stdout.strip())
    via_c = np.fromfile(folder / "out.bin", "<f8").reshape(n, -1)
    same = bool(np.array_equal(via_fmpy, ref) and np.array_equal(via_c, ref))
    return ([("in-process numba kernel, compiled loop (reference)", kernel * 1e9),
             ("exported FMU in a C host (FMI calls included)", c_host),
             ("exported FMU through fmpy (FMI calls from Python)", fmpy_s * 1e9)], n, same)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="FMU plant steps timed")
    ap.add_argument("--repeat", type=int, default=50, help="runs of the recorded sequence in the C host")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        plants = plant_rows(folder, args.steps)
        ctrls, n, same = controller_rows(folder, args.repeat)
    ref = plants[0][1]
    print("plant, per 1 ms step")
    print(f"| {'plant':<56} | {'us/step':>8} | {'x built-in':>10} |")
    print(f"|{'-' * 58}|{'-' * 10}:|{'-' * 11}:|")
    for what, us in plants:
        print(f"| {what:<56} | {us:>8.2f} | {us / ref:>10.1f} |")
    ref = ctrls[0][1]
    print(f"\ncontroller, per 10 ms sample ({n} samples of a recorded run; outputs identical: {same})")
    print(f"| {'controller':<56} | {'ns/sample':>9} | {'x kernel':>8} |")
    print(f"|{'-' * 58}|{'-' * 10}:|{'-' * 9}:|")
    for what, ns in ctrls:
        print(f"| {what:<56} | {ns:>9.0f} | {ns / ref:>8.1f} |")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
