"""A run-time controller as an FMI 2.0 co-simulation source FMU in C, with no Python at run time.

The FMU holds the C port of the controller kernel (:func:`ulmlpv.design.scheduled.controller_kernel`),
of the actuation layer (:func:`ulmlpv.simulation.actuation.actuation_step`) and of the nominal
inverse of the reference (:meth:`ulmlpv.vehicle.nominal.NominalModel.u_nomref`), in ``sources/``
(``ulmlpv_kernel.c``, ``ulmlpv_fmi2.c``), and the design as static data (``ulmlpv_data.c``: the
kernel's parameter vector, the actuation layer's, the nominal model's tables, each double
written exactly, as a C99 hexadecimal literal). The parameter layouts are written from the
Python constants into ``ulmlpv_layout.h``, so the two cannot drift apart. With a C compiler
present the sources are compiled for linux64 at export (``-O2 -ffp-contract=off``: no fused
multiply-add, the operation order of the Python kernel), and the FMU then gives the in-process
kernel's doubles bit for bit (:func:`replay` is the reference; ``ulmlpv export-fmu`` checks it).

Interface (modelDescription.xml; one controller sample per communication step of exactly
the design's sample time h, the outputs fed through from this step's inputs):

=====================  =========  ======  ==========================================================
name                   causality  unit    meaning
=====================  =========  ======  ==========================================================
v_ref                  input      m/s     reference speed at t
a_ref                  input      m/s2    reference acceleration at t
jerk_ref               input      m/s3    reference jerk at t (the nominal inverse's actuator lead)
v_m                    input      m/s     measured speed
a_m                    input      m/s2    measured acceleration (an accelerometer: includes g sin(grade))
gear                   input      -       engaged gear (Integer)
shift_in_progress      input      -       the gearbox is shifting (Boolean, the TCU's flag)
pedal_applied          input      %       with external_pedal_feedback: the pedal applied over the last step
pedal                  output     %       the applied pedal: saturated, through the actuation layer (+ throttle)
throttle, brake        output     1       the pedal's two sides, 0..1
pedal_command          output     %       the controller's command, saturated, before the actuation layer
u_lpv, u_ulm, u_ff     output     %       the command's parts
rho_b, rho_pd          output     N/%,    the scheduling point (pedal gain, speed)
                                  m/s
delta_hat              output     m/s2    the ULM's estimate
ulm_hold               output     1       the shift hold's weight
u_nomref               output     %       the nominal reference pedal
=====================  =========  ======  ==========================================================
"""

from __future__ import annotations

import hashlib
import math
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ulmlpv import boundary
from ulmlpv.design import scheduled
from ulmlpv.design.scheduled import OUT_NAMES, KernelController, controller_kernel
from ulmlpv.errors import ConfigError, NumericalError
from ulmlpv.simulation import actuation
from ulmlpv.vehicle.nominal import NominalModel

__all__ = ["ExportedFmu", "Recording", "check_export_tools", "compile_flags", "compiler", "export_fmu", "fmi_headers",
           "nominal_block", "replay", "run_fmu"]

#: The C sources shipped with the package (``ulmlpv/export/c``) that every FMU carries.
KERNEL_SOURCES = ("ulmlpv_kernel.c", "ulmlpv_kernel.h", "ulmlpv_fmi2.c")
#: The most scheduling parameters the C kernel takes (its per-axis scratch arrays).
MAX_SCHEDULING_PARAMETERS = 8

# the nominal model's block: scalars, then the table sizes, then the tables
(NOM_MASS, NOM_T, NOM_RHO, NOM_CD, NOM_AREA, NOM_CRR, NOM_G, NOM_NUT, NOM_NV, NOM_NUB) = range(10)
NOM_DATA = 10


def compile_flags() -> list[str]:
    """The compiler flags of the exported binary: optimised, without floating-point contraction."""
    return ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared"]


@dataclass(frozen=True)
class Recording:
    """A controller's input sequence, one entry per controller sample.

    Parameters
    ----------
    v_ref, a_ref, jerk_ref : ndarray, shape (n,)
        The reference (m/s, m/s^2, m/s^3).
    v_m, a_m : ndarray, shape (n,)
        The measurements (m/s, m/s^2).
    gear : ndarray, shape (n,)
        The engaged gear (whole numbers).
    shift : ndarray, shape (n,)
        1 while the gearbox shifts, else 0.
    """

    v_ref: np.ndarray
    a_ref: np.ndarray
    jerk_ref: np.ndarray
    v_m: np.ndarray
    a_m: np.ndarray
    gear: np.ndarray
    shift: np.ndarray

    def __len__(self) -> int:
        return len(self.v_ref)

    @classmethod
    def from_run(cls, profile, data) -> Recording:
        """The inputs a controller saw in a simulated run.

        Parameters
        ----------
        profile : Profile
            The run's reference at the controller's sample time.
        data : mapping
            The run's logged signals (:attr:`ulmlpv.simulation.closed_loop.SimResult.data`): ``v_m``,
            ``a_m``, ``gear``, ``shift``.
        """
        n = min(len(profile.t), len(data["v_m"]))
        return cls(*(np.ascontiguousarray(np.asarray(a, float)[:n]) for a in (
            profile.v, profile.a, profile.jerk, data["v_m"], data["a_m"], data["gear"], data["shift"])))


#: The columns of :func:`replay` and :func:`run_fmu`, in order: the FMU's Real outputs.
OUTPUTS = ("pedal", "throttle", "brake", "pedal_command", *OUT_NAMES, "u_nomref")


def nominal_block(nm: NominalModel) -> np.ndarray:
    """The nominal model as the C kernel's ``u_nomref`` reads it (``NOM_*`` slots, then the tables).

    Parameters
    ----------
    nm : NominalModel
        The identified nominal model.
    """
    head = np.zeros(NOM_DATA)
    head[[NOM_MASS, NOM_T, NOM_RHO, NOM_CD, NOM_AREA, NOM_CRR, NOM_G]] = (
        nm.mass, nm.T, nm.rho_air, nm.c_d, nm.area, nm.crr, nm.g)
    head[[NOM_NUT, NOM_NV, NOM_NUB]] = len(nm.u_t), len(nm.v), len(nm.u_b)
    return np.concatenate([head, nm.u_t, nm.v, np.asarray(nm.F_t_table, float).ravel(), nm.u_b, nm.F_b_table])


def replay(controller: KernelController, recording: Recording, *, actuation_params=None,
           nominal: NominalModel | None = None) -> np.ndarray:
    """The in-process controller on a recorded input sequence: what its exported FMU must give.

    The closed loop's own sequence of calls (:mod:`ulmlpv.simulation.closed_loop`): the kernel,
    then the saturation and the actuation layer, the applied pedal fed back to the next sample,
    u_nomref of the whole reference computed at once.

    Parameters
    ----------
    controller : KernelController
        The run-time controller.
    recording : Recording
        Its inputs.
    actuation_params : ndarray, optional
        The actuation layer (:func:`ulmlpv.simulation.actuation.actuation_params`); None passes through.
    nominal : NominalModel, optional
        The nominal model of the controller's feedforward (needed iff it has one).

    Returns
    -------
    ndarray, shape (n, len(OUTPUTS))
        The FMU's Real outputs per sample, columns :data:`OUTPUTS`.
    """
    ap = actuation.actuation_params(False) if actuation_params is None else np.asarray(actuation_params, float)
    n = len(recording)
    u_nomref = _nominal_reference(controller, recording, nominal)
    cs = np.ascontiguousarray(controller.initial_state(float(recording.v_ref[0])), float).copy()
    ast = actuation.initial_state()
    meas = np.zeros(boundary.M_EXTRA + 1)
    out = np.zeros(1 + len(OUT_NAMES))
    rows = np.zeros((n, len(OUTPUTS)))
    u_prev = 0.0
    for k in range(n):
        meas[boundary.M_T] = k * controller.h
        meas[boundary.M_VREF], meas[boundary.M_AREF] = recording.v_ref[k], recording.a_ref[k]
        meas[boundary.M_VM], meas[boundary.M_AM] = recording.v_m[k], recording.a_m[k]
        meas[boundary.M_GEAR], meas[boundary.M_WE] = recording.gear[k], 0.0
        meas[boundary.M_UPREV], meas[boundary.M_SHIFT] = u_prev, recording.shift[k]
        meas[boundary.M_EXTRA] = u_nomref[k]
        controller_kernel(cs, controller.params, meas, out)
        u = float(actuation.actuation_step(ast, ap, float(out[0]), controller.h))
        rows[k, :4] = (u, max(u, 0.0) / 100.0, max(-u, 0.0) / 100.0,
                       min(max(float(out[0]), -boundary.PEDAL_LIMIT_PCT), boundary.PEDAL_LIMIT_PCT))
        rows[k, 4:4 + len(OUT_NAMES)] = out[1:]
        rows[k, -1] = u_nomref[k]
        u_prev = u
    return rows


def _nominal_reference(controller: KernelController, recording: Recording, nominal) -> np.ndarray:
    if not controller.uses_feedforward:
        return np.zeros(len(recording))
    if nominal is None:
        raise ValueError(f"controller {controller.name!r} uses the nominal feedforward: pass its nominal model")
    return np.asarray(nominal.u_nomref(recording.v_ref, recording.a_ref, recording.jerk_ref), float).reshape(-1)


# ----------------------------------------------------------------------------- writing the FMU
def _c_double(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"non-finite value {x} in the controller's data")
    return x.hex()


def _c_array(name: str, values: np.ndarray) -> str:
    vals = [_c_double(v) for v in np.asarray(values, float).ravel()]
    rows = [", ".join(vals[i:i + 4]) for i in range(0, len(vals), 4)] or ["0.0"]
    return f"const double {name}[{max(len(vals), 1)}] = {{\n    " + ",\n    ".join(rows) + "\n};\n"


def layout_header() -> str:
    """``ulmlpv_layout.h``: the parameter and state slots of the kernels, from the Python constants."""
    names = {
        "boundary": (boundary, ["M_T", "M_VREF", "M_AREF", "M_VM", "M_AM", "M_GEAR", "M_WE", "M_UPREV", "M_SHIFT",
                                "M_EXTRA", "PEDAL_LIMIT_PCT"]),
        "design.scheduled": (scheduled, [
            "H_NX", "H_NV", "H_NP", "H_USE_ULM", "H_CFF", "H_CADD", "H_PHI", "H_AP", "H_BAND", "H_H", "H_UFLOOR",
            "H_SHIFT_HOLD", "H_ALPHA_RATIO", "H_MASS", "H_ACC_MODE", "H_NY", "H_OFF", "O_BOUNDS", "O_A", "O_B", "O_C",
            "O_D", "O_TG", "O_TGRID", "O_BG", "O_BGRID", "O_RHO_EXTRA", "O_FILT", "O_TABLE", "H_SHIFT_RELEASE",
            "H_PEDAL_CT", "H_PEDAL_CB", "H_NTG_U", "H_NTG_V", "H_NBG", "H_GAIN_SMOOTH", "S_ZU0", "S_ZN0",
            "S_UNOM_PREV", "S_MODE", "S_DH_HELD", "S_HOLD_TIMER", "S_GEAR_PREV", "S_ZU1", "S_ZN1", "S_ZA0", "S_ZA1",
            "S_ZR0", "S_ZR1", "S_SA_PREV", "S_AREF_PREV", "S_B_LPV", "S_PU_T", "S_PU_B", "S_PN_T", "S_PN_B",
            "N_CSTATE_EXTRA"]),
        "simulation.actuation": (actuation, ["A_ON", "A_TAU", "A_BRK_ON", "A_BRK_OFF", "A_THR_ON", "A_THR_OFF",
                                             "A_THR_UP", "A_THR_DN", "A_BRK_UP", "A_BRK_DN", "A_TIPOUT", "N_ASTATE",
                                             "LONG_AGO_S"]),
    }
    lines = ["/* Written by ulmlpv.export.fmu from the Python layout constants: do not edit. */",
             "#ifndef ULMLPV_LAYOUT_H", "#define ULMLPV_LAYOUT_H", ""]
    for origin, (module, keys) in names.items():
        lines.append(f"/* ulmlpv.{origin} */")
        for k in keys:
            v = getattr(module, k)
            lines.append(f"#define {k} {_c_double(v) if isinstance(v, float) else int(v)}")
        lines.append("")
    # the actuation state slots are S_* in Python too: renamed AS_* here
    lines += [f"#define AS_{k} {getattr(actuation, 'S_' + k)}" for k in ("UF", "UA", "MODE", "TOFF")]
    lines += [f"#define ACC_ESTIMATED {scheduled.ACC_MODES['estimated']}",
              f"#define ULMLPV_MAX_PAR {MAX_SCHEDULING_PARAMETERS}", ""]
    lines += [f"#define {k} {globals()[k]}" for k in ("NOM_MASS", "NOM_T", "NOM_RHO", "NOM_CD", "NOM_AREA", "NOM_CRR",
                                                      "NOM_G", "NOM_NUT", "NOM_NV", "NOM_NUB", "NOM_DATA")]
    return "\n".join([*lines, "", "#endif", ""])


@dataclass(frozen=True)
class ExportedFmu:
    """An exported controller FMU.

    Parameters
    ----------
    path : Path
        The ``.fmu`` file.
    model_identifier : str
        Its FMI model identifier (the shared object's name).
    guid : str
        Its GUID (a hash of its data).
    h : float
        The sample time it was designed for, s (its only communication step).
    compiled : bool
        Whether it carries a linux64 binary (else sources only: compile them in the importing tool).
    n_parameters : int
        Doubles of the controller's parameter vector.
    """

    path: Path
    model_identifier: str
    guid: str
    h: float
    compiled: bool
    n_parameters: int


#: (name, value reference, type, causality, unit, description) of the FMU's variables, in order.
_REAL_IN = [("v_ref", 0, "m/s", "reference speed"), ("a_ref", 1, "m/s2", "reference acceleration"),
            ("jerk_ref", 2, "m/s3", "reference jerk"), ("v_m", 3, "m/s", "measured speed"),
            ("a_m", 4, "m/s2", "measured longitudinal acceleration (accelerometer, includes g sin(grade))"),
            ("pedal_applied", 5, "%", "pedal applied over the previous step (read with external_pedal_feedback)")]
_REAL_OUT = [("pedal", 10, "%", "applied pedal, signed (+ throttle, - brake): saturated, through the actuation layer"),
             ("throttle", 11, "1", "throttle pedal, 0..1"), ("brake", 12, "1", "brake pedal, 0..1"),
             ("pedal_command", 13, "%", "controller command, saturated, before the actuation layer"),
             ("u_lpv", 14, "%", "LPV part of the command"), ("u_ulm", 15, "%", "ULM part of the command"),
             ("u_ff", 16, "%", "nominal feedforward part of the command"),
             ("rho_b", 17, "N/%", "scheduled pedal-to-force gain"), ("rho_pd", 18, "m/s", "scheduled speed"),
             ("delta_hat", 19, "m/s2", "ULM estimate of the lumped disturbance"),
             ("ulm_hold", 20, "1", "weight of the shift hold of the estimate"),
             ("u_nomref", 21, "%", "nominal reference pedal")]
_UNITS = {"m/s": 'm="1" s="-1"', "m/s2": 'm="1" s="-2"', "m/s3": 'm="1" s="-3"', "%": 'factor="0.01"', "1": "",
          "N/%": 'kg="1" m="1" s="-2" factor="100"'}


def model_description(model_id: str, guid: str, h: float, description: str, sources: list[str]) -> str:
    """The FMU's ``modelDescription.xml`` (FMI 2.0, co-simulation, source code and binary).

    Parameters
    ----------
    model_id : str
        The model identifier (the binary's name).
    guid : str
        The GUID, ``{...}``.
    h : float
        The one communication step, s.
    description : str
        The model's description.
    sources : list of str
        The C files to compile, relative to ``sources/``.
    """
    units = "\n".join(f'    <Unit name="{u}">' + (f"<BaseUnit {b}/>" if b else "") + "</Unit>"
                      for u, b in _UNITS.items())
    rows, outputs, index = [], [], 0

    def var(name: str, vr: int, causality: str, variability: str, text: str, body: str, initial: str = "") -> None:
        nonlocal index
        index += 1
        init = f' initial="{initial}"' if initial else ""
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" '
                    f'variability="{variability}"{init} description={quoteattr(text)}>{body}</ScalarVariable>')
        if causality == "output":
            outputs.append(index)

    for name, vr, unit, text in _REAL_IN:
        var(name, vr, "input", "continuous", f"{text}, {unit}", f'<Real unit="{unit}" start="0.0"/>')
    var("gear", 0, "input", "discrete", "engaged gear", '<Integer start="0"/>')
    var("shift_in_progress", 0, "input", "discrete", "the gearbox is shifting (the TCU's flag)",
        '<Boolean start="false"/>')
    var("external_pedal_feedback", 1, "parameter", "fixed",
        "read the applied pedal from the input pedal_applied instead of the own output pedal",
        '<Boolean start="false"/>', initial="exact")
    for name, vr, unit, text in _REAL_OUT:
        var(name, vr, "output", "discrete", f"{text}, {unit}", f'<Real unit="{unit}"/>')
    files = "\n".join(f'      <File name="{f}"/>' for f in sources)
    unknowns = "\n".join(f'      <Unknown index="{i}"/>' for i in outputs)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{model_id}" guid="{guid}"
  description={quoteattr(description)}
  generationTool="ulmlpv export-fmu" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{model_id}" needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true"
    providesDirectionalDerivative="false">
    <SourceFiles>
{files}
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
{units}
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="errors: a refused step, a non-finite input or command"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stepSize="{h!r}"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{unknowns}
    </Outputs>
    <InitialUnknowns>
{unknowns}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def fmi_headers() -> Path | None:
    """The FMI 2.0 headers fmpy ships (``pip install 'ulmlpv[fmi]'``), or None."""
    try:
        import fmpy  # lazy: optional (tests/architecture/import_graph.py)
    except ImportError:
        return None
    folder = Path(fmpy.__file__).parent / "c-code"
    return folder if (folder / "fmi2Functions.h").is_file() else None


def check_export_tools() -> None:
    """The exporter's tools are installed: fmpy (its FMI headers, the verification run).

    Raises
    ------
    ConfigError
        fmpy missing (exit 2, naming the extra to install).
    """
    if fmi_headers() is None:
        raise ConfigError("export-fmu needs fmpy (the FMI headers and the verification run)",
                          hint="pip install 'ulmlpv[fmi]'")


def compiler() -> str | None:
    """The system C compiler the exporter uses (``cc``, else ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")


def export_fmu(controller: KernelController, path: str | Path, *, actuation_params=None,
               nominal: NominalModel | None = None, description: str = "", compile: bool = True) -> ExportedFmu:
    """Write ``controller`` as an FMI 2.0 co-simulation source FMU (compiled for linux64 when it can be).

    Parameters
    ----------
    controller : KernelController
        The run-time controller (:func:`ulmlpv.design.runtime.runtime_controller`).
    path : path
        The ``.fmu`` file to write (its folder must exist; an existing file is replaced only once
        the new one is complete).
    actuation_params : ndarray, optional
        The actuation layer the controller drives the pedals through; None: saturation only.
    nominal : NominalModel, optional
        The nominal model of the controller's feedforward (needed iff it has one).
    description : str
        The FMU's description (modelDescription.xml).
    compile : bool
        Compile the linux64 binary (needs a C compiler and fmpy's FMI headers); the sources are
        always included.

    Returns
    -------
    ExportedFmu

    Raises
    ------
    ConfigError
        A controller the C kernel does not run (not the package's kernel, too many scheduling
        parameters), or a compiler that fails.
    """
    if controller.kernel is not controller_kernel:
        raise ConfigError(f"controller {controller.name!r} does not run ulmlpv's controller kernel: only ulmlpv's "
                          "controllers can be exported")
    p = np.ascontiguousarray(controller.params, float)
    npar = int(p[scheduled.H_NP])
    if npar > MAX_SCHEDULING_PARAMETERS:
        raise ConfigError(f"controller {controller.name!r}: {npar} scheduling parameters, the C kernel takes at most "
                          f"{MAX_SCHEDULING_PARAMETERS}")
    if controller.uses_feedforward and nominal is None:
        raise ValueError(f"controller {controller.name!r} uses the nominal feedforward: pass its nominal model")
    ap = actuation.actuation_params(False) if actuation_params is None else np.asarray(actuation_params, float)
    nom = nominal_block(nominal) if controller.uses_feedforward else np.zeros(NOM_DATA)
    h = float(controller.h)
    digest = hashlib.sha256()
    for block in (p, ap, nom, np.array([h])):
        digest.update(np.ascontiguousarray(block, "<f8").tobytes())
    guid = "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"
    model_id = "ulmlpv_" + "".join(ch if ch.isalnum() else "_" for ch in controller.name)
    nx = int(p[scheduled.H_NX])
    nv = int(p[scheduled.H_NV])
    ny = max(int(p[scheduled.H_NY]), 1)
    nwork = 2 * npar + nv + nx * nx + nx * ny + nx + 2 * ny + nx
    header = "\n".join([
        "/* Written by ulmlpv.export.fmu: the design's data. */", "#ifndef ULMLPV_DATA_H", "#define ULMLPV_DATA_H",
        f'#define ULMLPV_GUID "{guid}"', f"#define ULMLPV_H {_c_double(h)}",
        f"#define ULMLPV_NCS {nx + scheduled.N_CSTATE_EXTRA}", f"#define ULMLPV_NWORK {nwork}",
        f"#define ULMLPV_HAS_NOMREF {1 if controller.uses_feedforward else 0}",
        f"extern const double ULMLPV_CPARAMS[{p.size}];", f"extern const double ULMLPV_APARAMS[{ap.size}];",
        f"extern const double ULMLPV_NOMINAL[{nom.size}];", "#endif", ""])
    data = ("/* Written by ulmlpv.export.fmu: the design's data, every double exact. */\n"
            '#include "ulmlpv_data.h"\n\n' + _c_array("ULMLPV_CPARAMS", p) + _c_array("ULMLPV_APARAMS", ap)
            + _c_array("ULMLPV_NOMINAL", nom))
    target = Path(path)
    with tempfile.TemporaryDirectory(prefix=".ulmlpv-fmu-", dir=target.parent) as tmp:
        stage = Path(tmp) / "fmu"
        src = stage / "sources"
        src.mkdir(parents=True)
        shipped = resources.files("ulmlpv.export") / "c"
        for name in KERNEL_SOURCES:
            (src / name).write_bytes((shipped / name).read_bytes())
        (src / "ulmlpv_layout.h").write_text(layout_header())
        (src / "ulmlpv_data.h").write_text(header)
        (src / "ulmlpv_data.c").write_text(data)
        c_files = ["ulmlpv_kernel.c", "ulmlpv_fmi2.c", "ulmlpv_data.c"]
        text = description or f"ulmlpv controller {controller.name}: one sample per {h:g} s step"
        (stage / "modelDescription.xml").write_text(model_description(model_id, guid, h, text, c_files))
        compiled = False
        if compile:
            compiled = _compile(stage, model_id, c_files)
        tmp_fmu = Path(tmp) / "out.fmu"
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(stage.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(stage).as_posix())
        tmp_fmu.replace(target)
    return ExportedFmu(path=target, model_identifier=model_id, guid=guid, h=h, compiled=compiled,
                       n_parameters=int(p.size))


def _compile(stage: Path, model_id: str, c_files: list[str]) -> bool:
    cc, headers = compiler(), fmi_headers()
    if cc is None or headers is None:
        return False
    out = stage / "binaries" / "linux64" / f"{model_id}.so"
    out.parent.mkdir(parents=True)
    cmd = [cc, *compile_flags(), f"-I{headers}", f"-I{stage / 'sources'}",
           *(str(stage / "sources" / f) for f in c_files), "-o", str(out), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise ConfigError(f"export-fmu: the C compiler failed ({cc}, exit {done.returncode}): "
                          f"{done.stderr.strip()[:2000]}")
    return True


# ----------------------------------------------------------------------------- running the FMU
def run_fmu(fmu: str | Path, recording: Recording, *, external_pedal: np.ndarray | None = None) -> np.ndarray:
    """The exported controller FMU on a recorded input sequence, through fmpy (one process, no Python in the FMU).

    Per sample: set the inputs, read the outputs (the sample is computed), ``doStep(t, h)``.

    Parameters
    ----------
    fmu : path
        An FMU of :func:`export_fmu` with its linux64 binary.
    recording : Recording
        The inputs.
    external_pedal : ndarray, optional
        Run with ``external_pedal_feedback`` and this applied pedal (%) per sample.

    Returns
    -------
    ndarray, shape (n, len(OUTPUTS))
        The Real outputs per sample, columns :data:`OUTPUTS`.

    Raises
    ------
    NumericalError
        The FMU refused a call.
    """
    from fmpy import extract, read_model_description  # lazy: optional extra
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h = float(md.defaultExperiment.stepSize)
    unzipped = extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="ulmlpv-replay")
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        if external_pedal is not None:
            slave.setBoolean([vr["external_pedal_feedback"]], [True])
        slave.exitInitializationMode()
        ins = [vr[k] for k in ("v_ref", "a_ref", "jerk_ref", "v_m", "a_m", "pedal_applied")]
        outs = [vr[k] for k in OUTPUTS]
        n = len(recording)
        rows = np.zeros((n, len(OUTPUTS)))
        ext = np.zeros(n) if external_pedal is None else np.asarray(external_pedal, float)
        for k in range(n):
            slave.setReal(ins, [float(recording.v_ref[k]), float(recording.a_ref[k]), float(recording.jerk_ref[k]),
                                float(recording.v_m[k]), float(recording.a_m[k]), float(ext[k - 1]) if k else 0.0])
            slave.setInteger([vr["gear"]], [int(recording.gear[k])])
            slave.setBoolean([vr["shift_in_progress"]], [bool(recording.shift[k] > 0.5)])
            rows[k] = slave.getReal(outs)
            slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        slave.terminate()
    except Exception as exc:  # fmpy raises FMICallException with the failing call
        raise NumericalError(f"the controller FMU {Path(fmu).name} failed: {exc}") from None
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return rows
