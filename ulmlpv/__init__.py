"""ulmlpv: polytopic LPV H-infinity control with an error-based ultra-local model.

The package is laid out as the pipeline it implements, one way (each layer imports only
from the layers to its left; ``python tests/architecture/import_graph.py`` checks it)::

    errors, io, boundary -> config -> synthesis -> vehicle -> ulm -> design -> simulation
        -> report -> experiments -> cli

The public API is :mod:`ulmlpv.api`, handed out here on first use (``ulmlpv.synth``,
``ulmlpv.simulate``, ... ; ``__all__``; named after the CLI's commands, since
``ulmlpv.design`` is the design layer) so that ``import ulmlpv`` stays light:

>>> import ulmlpv
>>> d = ulmlpv.synth("scenarios/paper.yaml")                          # doctest: +SKIP
>>> run = ulmlpv.simulate("scenarios/paper.yaml", d, profile="udds")  # doctest: +SKIP

Every import sits at the top of its module, except in :mod:`ulmlpv.cli` (each command
imports its stage when it runs, so that ``ulmlpv --help`` starts quickly), this module's
hand-out of the API, and for the heavy optional packages (matplotlib, pandas, pyarrow, dask).
"""

from ulmlpv import blas_kernel

# before anything loads numpy: the same OpenBLAS kernels on every x86-64 machine
blas_kernel.pin()

__version__ = "0.1.0"

#: The public API (:mod:`ulmlpv.api`), besides ``__version__``.
__all__ = ["Comparison", "Design", "ExportedController", "LoadedScenario", "Reduction", "Simulation", "__version__",
           "compare", "export_fmu", "identify", "load", "simulate", "synth"]


def __getattr__(name: str):
    """``ulmlpv.synth`` and the rest of :data:`__all__`, imported from :mod:`ulmlpv.api` on first use."""
    if name in __all__:
        from ulmlpv import api  # the API sits above every layer: imported only when asked for

        return getattr(api, name)
    raise AttributeError(f"module 'ulmlpv' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
