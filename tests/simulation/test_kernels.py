"""The package's controller kernels go into the cached closed loop by number, so numba's disk
cache serves every process; any other kernel still runs (through the uncached loop), with the
same results as the Python loop would give it."""

import numpy as np
from numba import njit

import ulmlpv.simulation.closed_loop as cl
from ulmlpv.design.scheduled import controller_kernel
from ulmlpv.simulation import PIDriver, constant_profile, simulate, simulate_batch
from ulmlpv.simulation.drivers import pi_kernel
from ulmlpv.simulation.faults import biased_accel_kernel
from ulmlpv.simulation.kernels import BUILTIN_KERNELS, UNKNOWN, kernel_id
from ulmlpv.vehicle import Vehicle


@njit
def own_pi_kernel(cs, cp, meas, out):
    """The PI driver's kernel, compiled again under another name: a kernel the loops do not know."""
    pi_kernel(cs, cp, meas, out)


def test_numbers_follow_the_registry_order():
    assert [kernel_id(k) for k in (controller_kernel, pi_kernel, biased_accel_kernel)] == [0, 1, 2]
    assert len(BUILTIN_KERNELS) == 3
    assert kernel_id(own_pi_kernel) == UNKNOWN


def test_the_cached_loop_is_typed_without_a_dispatcher():
    veh = Vehicle.from_preset("sedan")
    simulate(veh, PIDriver(), constant_profile(12.0, 2.0), seed=3)
    assert cl._run_core.signatures, "the built-in kernel did not go through the cached loop"
    for sig in cl._run_core.signatures:
        assert str(sig[2]) == "int64" and str(sig[3]) == "none", sig  # (kid, kernel) of _loop


def test_an_unknown_kernel_gives_the_numbers_of_the_known_one():
    veh = Vehicle.from_preset("sedan")
    prof = constant_profile(15.0, 3.0)
    known = PIDriver()
    own = PIDriver()
    own.kernel = own_pi_kernel
    a = simulate(veh, known, prof, seed=5)
    b = simulate(veh, own, prof, seed=5)
    assert any("Dispatcher" in str(sig[3]) for sig in cl._run_core_any.signatures)
    for c in a.data:
        np.testing.assert_array_equal(a[c], b[c], err_msg=c)
    # the parallel batch takes only known kernels; an unknown one falls back to the sequential loop
    pa = simulate_batch(veh, known, [prof, prof], seeds=[5, 6], parallel=True)
    pb = simulate_batch(veh, own, [prof, prof], seeds=[5, 6], parallel=True)
    for x, y in zip(pa, pb):
        np.testing.assert_array_equal(x["u"], y["u"])
    np.testing.assert_array_equal(pa[0]["u"], a["u"])
