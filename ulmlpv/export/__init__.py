"""Controllers out of ulmlpv: the run-time controller as an FMI 2.0 co-simulation source FMU in C.

:func:`export_fmu` writes it, :func:`replay` is the in-process reference it must equal bit for
bit, :func:`run_fmu` runs it through fmpy (docs/plants.md, "The controller as an FMU").
"""

from ulmlpv.export.fmu import ExportedFmu, Recording, export_fmu, replay, run_fmu

__all__ = ["ExportedFmu", "Recording", "export_fmu", "replay", "run_fmu"]
