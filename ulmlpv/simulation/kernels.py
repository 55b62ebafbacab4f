"""The controller kernels the cached closed loops call by number.

A compiled loop that receives its controller kernel as a function argument is typed by
that dispatcher object, and numba's on-disk cache key then holds an object that differs in
every process: the loop was compiled again in each process that ran it (2-3 s on this
machine, paid by every pool worker) and its cache index grew by one entry per process.
The loops therefore call the package's own kernels by a small integer (a plain int64 in
the signature, the same in every process); a kernel of anyone else's still runs, through
an uncached copy of the loop that takes it as an argument (:mod:`closed_loop`).
"""

from __future__ import annotations

from ulmlpv.design.scheduled import controller_kernel
from ulmlpv.jit import njit
from ulmlpv.simulation.drivers import pi_kernel
from ulmlpv.simulation.faults import biased_accel_kernel

#: The kernels known by number, in numbering order (the number is the position).
BUILTIN_KERNELS = (controller_kernel, pi_kernel, biased_accel_kernel)
#: The number of a kernel the loops do not know.
UNKNOWN = -1


def kernel_id(kernel) -> int:
    """The number of ``kernel`` in :data:`BUILTIN_KERNELS`, or :data:`UNKNOWN`.

    Parameters
    ----------
    kernel : numba dispatcher
        A controller's ``kernel`` (:class:`ulmlpv.boundary.Controller`).
    """
    for i, k in enumerate(BUILTIN_KERNELS):
        if kernel is k:
            return i
    return UNKNOWN


@njit(cache=True)
def call_builtin(kid, cstate, cparams, meas, out):
    """Run built-in kernel number ``kid`` (the :class:`ulmlpv.boundary.Controller` kernel call).

    Parameters
    ----------
    kid : int
        The kernel's number (:func:`kernel_id`), 0 .. len(BUILTIN_KERNELS) - 1.
    cstate : ndarray
        Controller state, updated in place.
    cparams : ndarray
        Controller parameters.
    meas : ndarray
        Measurement vector (:mod:`ulmlpv.boundary` layout).
    out : ndarray
        Controller output, written.
    """
    if kid == 0:
        controller_kernel(cstate, cparams, meas, out)
    elif kid == 1:
        pi_kernel(cstate, cparams, meas, out)
    else:
        biased_accel_kernel(cstate, cparams, meas, out)
