"""ulmlpv: polytopic LPV H-infinity control with an error-based ultra-local model.

The package is laid out as the pipeline it implements, one way (each layer imports only
from the layers to its left; ``python tests/architecture/import_graph.py`` checks it)::

    errors, io, boundary -> config -> synthesis -> vehicle -> ulm -> design -> simulation
        -> report -> experiments -> cli

Every import sits at the top of its module, except in :mod:`ulmlpv.cli` (each command
imports its stage when it runs, so that ``ulmlpv --help`` starts quickly) and for the heavy
optional packages (matplotlib, pandas, pyarrow, dask).
"""

from ulmlpv import blas_kernel

# before anything loads numpy: the same OpenBLAS kernels on every x86-64 machine
blas_kernel.pin()

__version__ = "0.1.0"
