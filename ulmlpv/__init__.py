"""ulmlpv: polytopic LPV H-infinity control with an error-based ultra-local model.

The package is laid out as the pipeline it implements::

    config -> synthesis -> vehicle -> ulm -> design -> simulation -> experiments -> cli

Each layer imports only from the layers to its left. Heavy dependencies
(cvxpy, control, matplotlib, pandas, numba) are imported inside the
functions that need them, so that ``ulmlpv --help`` starts quickly.
"""

__version__ = "0.1.0"
