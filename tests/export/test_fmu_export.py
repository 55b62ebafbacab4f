"""The controller exported as an FMI 2.0 source FMU: the in-process kernel's doubles, bit for bit.

Synthetic controllers exercise every run-time feature of the kernel (grid tables, a third
scheduling parameter, the 2-DOF input, the ULM's filter, acceleration modes, shift hold and
release, gain-following alpha, the pedal model, the gain lag, the nominal feedforward, the
actuation layer with its command filter, coasting band, rate limits and tip-out interlock).
A recorded input sequence that saturates, brakes, coasts and shifts is replayed through the
in-process kernel (:func:`ulmlpv.export.replay`), through the FMU in fmpy, and through a C host
(``tests/plants/fmu/host.c``) that loads the shared object without Python.
"""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

pytest.importorskip("fmpy", reason="the exporter needs the fmi extra (pip install 'ulmlpv[fmi]')")
sys.path.insert(0, str(ROOT / "tests" / "plants"))
from fmu_car import compiler  # noqa: E402

from ulmlpv.design.scheduled import GainTables, KernelController, UlmRuntime, VertexControllers, pack_params  # noqa: E402
from ulmlpv.export import Recording, export_fmu, replay, run_fmu  # noqa: E402
from ulmlpv.export.fmu import (
    OUTPUTS,  # noqa: E402
    fmi_headers,  # noqa: E402
)
from ulmlpv.simulation.actuation import actuation_params  # noqa: E402
from ulmlpv.vehicle.nominal import NominalModel  # noqa: E402

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler to build the exported FMU")

H = 0.01
ULM_FILTER = (np.array([[0.9, 0.05], [-0.05, 0.85]]), np.array([0.1, 0.05]), np.array([1.0, 0.2]),
              np.array([0.3, -0.1]))
ACTUATION = dict(command_tau=0.03, brake_on_pct=5.0, brake_off_pct=1.5, throttle_on_pct=3.0, throttle_off_pct=1.0,
                 throttle_rate_up=200.0, throttle_rate_down=300.0, brake_rate_up=200.0, brake_rate_down=300.0,
                 tip_out_brake_delay_s=0.3)
#: name -> (pack_params keywords, scheduling parameters, measurements, table axes or None, actuation layer on)
CASES = {
    "paper": (dict(ulm=UlmRuntime(filter=ULM_FILTER), alpha=5.0), 2, 1, None, False),
    "car": (dict(ulm=UlmRuntime(filter=ULM_FILTER, acceleration="filtered", shift_hold=0.0, shift_release=0.3,
                                alpha_gain_ratio=2.0, mass=1500.0, pedal_taus=(0.12, 0.08)), gain_tau=1.0),
            2, 1, None, True),
    "grid_2dof": (dict(ulm=UlmRuntime(filter=ULM_FILTER, acceleration="estimated", form="disturbance", shift_hold=0.2),
                       add_ff=True, rho_extra=0.1), 3, 2,
                  [[10.0, 60.0, 200.0], [1.0, 10.0, 20.0, 40.0], [0.05, 0.2]], True),
    "lpv_ff": (dict(add_ff=True), 2, 1, None, False),
}


def _nominal(crr: float = 0.0) -> NominalModel:
    u_t = np.array([0.0, 5.0, 20.0, 50.0, 100.0])
    v = np.array([0.0, 10.0, 20.0, 40.0])
    F_t = np.outer(u_t, [60.0, 55.0, 45.0, 30.0]) - np.array([150.0, 300.0, 400.0, 500.0])
    u_b = np.array([0.0, 10.0, 50.0, 100.0])
    return NominalModel.from_dict(dict(mass=1500.0, rho_air=1.2, c_d=0.3, area=2.2, T=0.12, crr=crr, u_t=u_t, v=v,
                                       F_t_table=F_t, u_b=u_b, F_b_table=-120.0 * u_b))


def _controller(case: str) -> tuple[KernelController, np.ndarray]:
    kw, npar, ny, axes, act = CASES[case]
    rng = np.random.default_rng(len(case))
    nv = int(np.prod([len(a) for a in axes])) if axes else 2**npar
    nx = 4
    A = np.stack([-np.diag([1.0, 2.0, 3.0, 4.0]) + 0.2 * rng.standard_normal((nx, nx)) for _ in range(nv)])
    B = rng.standard_normal((nv, nx, ny))
    C = 0.5 * rng.standard_normal((nv, 1, nx))
    D = rng.uniform(15.0, 25.0, (nv, 1, ny))  # pedal % per m/s of error: brakes when the car is too fast
    bounds = [[10.0, 200.0], [1.0, 40.0], [0.05, 0.2]][:npar]
    tables = GainTables(pedal=np.array([0.0, 5.0, 20.0, 50.0, 100.0]), speed=np.array([0.0, 10.0, 20.0, 40.0]),
                        throttle=rng.uniform(20.0, 80.0, (5, 4)), brake_pedal=np.array([0.0, 10.0, 50.0, 100.0]),
                        brake=np.array([150.0, 130.0, 120.0, 110.0]))
    p = pack_params(VertexControllers(A, B, C, D, bounds, axes), tables, h=H, **kw)
    nm = _nominal()
    ff = kw.get("add_ff") or kw.get("ulm") is not None
    ctrl = KernelController(case, H, p, u_nomref=(lambda prof: nm.u_nomref(prof.v, prof.a, prof.jerk)) if ff else None)
    return ctrl, actuation_params(True, **ACTUATION) if act else actuation_params(False)


def _recording(n: int = 3000) -> Recording:
    """A reference with accelerations and stops, measurements off it by steps (saturation, braking,
    coasting), noise, and a gearbox that shifts (TCU flag for 0.3 s around each change)."""
    rng = np.random.default_rng(11)
    t = H * np.arange(n)
    v_ref = 15.0 + 8.0 * np.sin(0.2 * t) + 3.0 * np.sin(0.9 * t)
    a_ref = 1.6 * np.cos(0.2 * t) + 2.7 * np.cos(0.9 * t)
    jerk = -0.32 * np.sin(0.2 * t) - 2.43 * np.sin(0.9 * t)
    offset = np.where((t % 7.0) < 1.5, 4.0, np.where((t % 11.0) < 1.0, -5.0, 0.0))
    v_m = v_ref + offset + 0.05 * rng.standard_normal(n)
    a_m = a_ref + 0.2 * rng.standard_normal(n) - 0.3 * offset
    gear = np.clip(1 + np.floor(v_m / 6.0), 1, 6)
    change = np.flatnonzero(np.diff(gear) != 0) + 1
    shift = np.zeros(n)
    for k in change:
        shift[max(k - 10, 0):k + 20] = 1.0
    return Recording(v_ref, a_ref, jerk, v_m, a_m, gear, shift)


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    """The C host, built once."""
    exe = tmp_path_factory.mktemp("host") / "host"
    subprocess.run([compiler(), "-std=c99", "-O2", f"-I{fmi_headers()}", str(ROOT / "tests/plants/fmu/host.c"),
                    "-o", str(exe), "-ldl"], check=True, capture_output=True, text=True)
    return exe


def _in_c_host(host: Path, fmu: Path, exported, rec: Recording, folder: Path) -> np.ndarray:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder / "unzipped")
    so = folder / "unzipped" / "binaries" / "linux64" / f"{exported.model_identifier}.so"
    rows = np.column_stack([rec.v_ref, rec.a_ref, rec.jerk_ref, rec.v_m, rec.a_m, rec.gear, rec.shift,
                            np.zeros(len(rec))])
    rows.astype("<f8").tofile(folder / "in.bin")
    done = subprocess.run([str(host), str(so), exported.guid, repr(exported.h), str(folder / "in.bin"),
                           str(folder / "out.bin")], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return np.fromfile(folder / "out.bin", "<f8").reshape(len(rec), len(OUTPUTS))


@pytest.mark.parametrize("case", list(CASES))
def test_the_fmu_gives_the_in_process_kernel_bit_for_bit_in_fmpy_and_in_a_c_host(case, host, tmp_path):
    ctrl, ap = _controller(case)
    rec = _recording()
    exported = export_fmu(ctrl, tmp_path / f"{case}.fmu", actuation_params=ap,
                          nominal=_nominal() if ctrl.uses_feedforward else None)
    assert exported.compiled and exported.n_parameters == ctrl.params.size
    ref = replay(ctrl, rec, actuation_params=ap, nominal=_nominal() if ctrl.uses_feedforward else None)
    # the sequence reaches every regime: saturation, throttle, brake, coast (with the layer), shifts
    assert np.any(np.abs(ref[:, OUTPUTS.index("pedal_command")]) == 100.0)
    assert np.any(ref[:, 0] > 5.0) and np.any(ref[:, 0] < -5.0)
    fmpy_rows = run_fmu(exported.path, rec)
    c_rows = _in_c_host(host, exported.path, exported, rec, tmp_path)
    for j, name in enumerate(OUTPUTS):  # name the first output that differs
        assert np.array_equal(fmpy_rows[:, j], ref[:, j]), (name, np.max(np.abs(fmpy_rows[:, j] - ref[:, j])))
        assert np.array_equal(c_rows[:, j], ref[:, j]), (name, np.max(np.abs(c_rows[:, j] - ref[:, j])))


def test_the_fmu_is_valid_self_contained_and_needs_no_python(tmp_path):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    ctrl, ap = _controller("car")
    exported = export_fmu(ctrl, tmp_path / "car.fmu", actuation_params=ap, nominal=_nominal())
    assert validate_fmu(str(exported.path)) == []
    md = read_model_description(str(exported.path))
    assert md.coSimulation.needsExecutionTool is False and float(md.defaultExperiment.stepSize) == H
    units = {v.name: v.unit for v in md.modelVariables if v.type == "Real"}
    assert units["v_ref"] == "m/s" and units["a_m"] == "m/s2" and units["pedal"] == "%" and units["rho_b"] == "N/%"
    causality = {v.name: v.causality for v in md.modelVariables}
    assert {k for k, c in causality.items() if c == "input"} == {
        "v_ref", "a_ref", "jerk_ref", "v_m", "a_m", "pedal_applied", "gear", "shift_in_progress"}
    assert {k for k, c in causality.items() if c == "output"} == set(OUTPUTS)
    names = set(zipfile.ZipFile(exported.path).namelist())
    assert {f"sources/{f}" for f in ("ulmlpv_kernel.c", "ulmlpv_fmi2.c", "ulmlpv_data.c", "ulmlpv_layout.h")} <= names
    so = f"binaries/linux64/{exported.model_identifier}.so"
    assert so in names
    if shutil.which("nm") is None:
        pytest.skip("no nm to list the shared object's symbols")
    with zipfile.ZipFile(exported.path) as z:
        z.extract(so, tmp_path)
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(tmp_path / so)], capture_output=True,
                               text=True, check=True).stdout
    assert "Py" not in undefined, undefined
    needed = {line.split()[-1].split("@")[0] for line in undefined.splitlines() if line.split()[:1] == ["U"]}
    assert needed <= {"calloc", "free", "malloc", "memset", "memcpy", "snprintf", "strcmp", "exp", "tanh"}, needed


def test_the_sources_alone_compile_in_an_importing_tool(tmp_path):
    """Without the binary the FMU still carries everything a tool needs: its sources compile as shipped."""
    ctrl, ap = _controller("paper")
    exported = export_fmu(ctrl, tmp_path / "src.fmu", actuation_params=ap, nominal=_nominal(), compile=False)
    assert not exported.compiled
    with zipfile.ZipFile(exported.path) as z:
        assert not any(n.startswith("binaries/") for n in z.namelist())
        z.extractall(tmp_path / "x")
    src = tmp_path / "x" / "sources"
    done = subprocess.run([compiler(), "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-c",
                           f"-I{fmi_headers()}", f"-I{src}", *map(str, sorted(src.glob("*.c")))],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr


def test_another_step_size_a_wrong_guid_and_the_external_pedal(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    ctrl, ap = _controller("car")
    exported = export_fmu(ctrl, tmp_path / "car.fmu", actuation_params=ap, nominal=_nominal())
    md = read_model_description(str(exported.path))
    unzipped = extract(str(exported.path))
    wrong = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzipped,
                      modelIdentifier=exported.model_identifier, instanceName="wrong")
    with pytest.raises(Exception, match="Failed to instantiate"):  # fmpy's message for a NULL component
        wrong.instantiate()
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=exported.model_identifier,
                      instanceName="step")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    with pytest.raises(FMICallException):
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=2 * H)  # designed for H: refused
    slave.freeInstance()
    # the applied pedal fed back from outside equals the own feedback when it is the same pedal
    rec = _recording(800)
    own = run_fmu(exported.path, rec)
    external = run_fmu(exported.path, rec, external_pedal=own[:, 0])
    assert np.array_equal(own, external)
    # and a host that limits the pedal further changes what the next sample sees
    limited = run_fmu(exported.path, rec, external_pedal=np.clip(own[:, 0], -20.0, 20.0))
    assert not np.array_equal(limited[:, 0], own[:, 0])


def test_fmu_state_save_and_restore_repeats_the_samples(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    ctrl, ap = _controller("car")
    exported = export_fmu(ctrl, tmp_path / "car.fmu", actuation_params=ap, nominal=_nominal())
    md = read_model_description(str(exported.path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(exported.path)),
                      modelIdentifier=exported.model_identifier, instanceName="state")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    rec = _recording(400)

    def run(k0, k1):
        out = []
        for k in range(k0, k1):
            slave.setReal([vr[n] for n in ("v_ref", "a_ref", "jerk_ref", "v_m", "a_m")],
                          [rec.v_ref[k], rec.a_ref[k], rec.jerk_ref[k], rec.v_m[k], rec.a_m[k]])
            slave.setInteger([vr["gear"]], [int(rec.gear[k])])
            out.append(slave.getReal([vr["pedal"], vr["delta_hat"]]))
            slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        return np.array(out)

    run(0, 150)
    state = slave.getFMUstate()
    first = run(150, 400)
    slave.setFMUstate(state)
    again = run(150, 400)
    slave.freeFMUstate(state)
    slave.freeInstance()
    assert np.array_equal(first, again)


def test_a_nominal_model_with_rolling_resistance_agrees_to_rounding(tmp_path):
    """The feedforward's rolling term uses tanh: numpy's and the C library's may differ in the last bit."""
    ctrl, ap = _controller("lpv_ff")
    rec = _recording(1500)
    nm = _nominal(crr=0.012)
    exported = export_fmu(ctrl, tmp_path / "ff.fmu", actuation_params=ap, nominal=nm)
    ref = replay(ctrl, rec, actuation_params=ap, nominal=nm)
    got = run_fmu(exported.path, rec)
    j = OUTPUTS.index("u_nomref")
    assert np.max(np.abs(got[:, j] - ref[:, j])) <= 1e-12 * np.max(np.abs(ref[:, j]))
    assert np.max(np.abs(got[:, 0] - ref[:, 0])) <= 1e-9
