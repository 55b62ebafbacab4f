"""Small compiled numerical helpers shared by the plant components and the controller kernel.

Tables live in flat float64 parameter arrays with a fixed capacity and an explicit
count, so every helper takes ``(xs, ys, n)`` and only reads the first ``n`` entries.
All lookups clamp at the table ends (no extrapolation): a plant must not invent torque
outside the range its data covers.
"""

from __future__ import annotations

import math

from ulmlpv.jit import njit


@njit(cache=True)
def _segment(xs, n, x):
    """Index i with xs[i] <= x < xs[i+1] (clamped to [0, n-2]). Tables are short: linear scan."""
    i = 0
    while i < n - 2 and x >= xs[i + 1]:
        i += 1
    return i


@njit(cache=True)
def bracket(xs, n, x):
    """Segment index and fraction of x in xs[:n], clamped to the table (the one table search).

    Parameters
    ----------
    xs : ndarray
        Strictly increasing breakpoints; only ``xs[:n]`` is read.
    n : int
        Number of breakpoints, >= 2.
    x : float
        Query point (same units as ``xs``).

    Returns
    -------
    i, t : int, float
        ``xs[i] <= x <= xs[i + 1]`` and t = (x - xs[i]) / (xs[i + 1] - xs[i]) in [0, 1]
        (i = 0, t = 0 below the table; i = n - 2, t = 1 above it).
    """
    if x <= xs[0]:
        return 0, 0.0
    if x >= xs[n - 1]:
        return n - 2, 1.0
    i = _segment(xs, n, x)
    return i, (x - xs[i]) / (xs[i + 1] - xs[i])


@njit(cache=True)
def interp1(xs, ys, n, x):
    """Linear interpolation of (xs[:n], ys[:n]) at x, clamped at both ends.

    Returns
    -------
    y, dy_dx : float
        Value and slope (slope 0 outside the table).
    """
    if n == 1:
        return ys[0], 0.0
    if x <= xs[0]:
        return ys[0], 0.0
    if x >= xs[n - 1]:
        return ys[n - 1], 0.0
    i = _segment(xs, n, x)
    h = xs[i + 1] - xs[i]
    s = (ys[i + 1] - ys[i]) / h
    return ys[i] + s * (x - xs[i]), s


@njit(cache=True)
def interp2(xs, nx, ys, ny, z, x, y):
    """Bilinear interpolation of a row-major table z[i*ny + j] over (xs[:nx], ys[:ny]).

    Clamped at the edges. Returns the value only.

    Parameters
    ----------
    xs, ys : ndarray
        Strictly increasing breakpoints of the first and second coordinate.
    nx, ny : int
        Number of breakpoints read from ``xs`` and ``ys``.
    z : ndarray
        Table values, row-major, at least nx * ny entries.
    x, y : float
        Query point (units of ``xs`` and ``ys``).
    """
    i, fx = bracket(xs, nx, x)
    if ny == 1:
        return (1.0 - fx) * z[i] + fx * z[i + 1]
    j, fy = bracket(ys, ny, y)
    z00 = z[i * ny + j]
    z01 = z[i * ny + j + 1]
    z10 = z[(i + 1) * ny + j]
    z11 = z[(i + 1) * ny + j + 1]
    return (1.0 - fx) * ((1.0 - fy) * z00 + fy * z01) + fx * ((1.0 - fy) * z10 + fy * z11)


@njit(cache=True)
def smooth_coulomb(t_max, x, x_eps):
    """Friction torque t_max * tanh(x / x_eps) opposing a slip x, and its slope d/dx.

    Smooth through zero so the implicit plant step stays well posed at standstill and lock-up.
    """
    if t_max <= 0.0:
        return 0.0, 0.0
    th = math.tanh(x / x_eps)
    return t_max * th, t_max / x_eps * (1.0 - th * th)


@njit(cache=True)
def clip(x, lo, hi):
    """``x`` limited to [lo, hi].

    Parameters
    ----------
    x : float
        Value.
    lo, hi : float
        Lower and upper limit (lo <= hi).
    """
    return lo if x < lo else (hi if x > hi else x)


#: A state that decays towards zero is set to exactly zero below this magnitude. IEEE
#: subnormals (below 2.2e-308) take a microcode assist in every operation they enter: a brake
#: pressure left at 2.5e-322 by its lag in throttle-only driving made the whole plant step
#: about 2x slower (benchmarks/bench_simulation.py). No physical state of the plant is this small.
SUBNORMAL_FLOOR = 1e-300


@njit(cache=True)
def lag_step(y, target, c):
    """One step of a first-order lag, ``y + (target - y) c``, exactly 0 below :data:`SUBNORMAL_FLOOR`.

    Parameters
    ----------
    y : float
        The lag's state.
    target : float
        Its input.
    c : float
        Blend factor (:func:`lag_factor`).
    """
    y = y + (target - y) * c
    return y if abs(y) >= SUBNORMAL_FLOOR else 0.0


@njit(cache=True)
def lag_factor(dt, tau):
    """Exact discrete first-order-lag blend factor 1 - exp(-dt/tau) (tau <= 0: no lag).

    Parameters
    ----------
    dt : float
        Step, s.
    tau : float
        Time constant of the lag, s.
    """
    if tau <= 0.0:
        return 1.0
    return 1.0 - math.exp(-dt / tau)


@njit(cache=True)
def delay_steps(delay, dt, nbuf):
    """Whole plant steps of a transport delay, limited to what a ring buffer of nbuf holds.

    Parameters
    ----------
    delay : float
        Transport delay, s.
    dt : float
        Plant step, s.
    nbuf : int
        Length of the ring buffer.
    """
    if delay <= 0.0 or dt <= 0.0:
        return 0
    k = int(delay / dt + 0.5)
    return k if k < nbuf else nbuf - 1


@njit(cache=True)
def ring_read(buf, idx, nbuf, k):
    """Value written k pushes ago (k = 0: the latest) in a ring buffer whose next slot is idx.

    Parameters
    ----------
    buf : ndarray
        The ring buffer, length ``nbuf``.
    idx : int
        Index of the next slot to be written.
    nbuf : int
        Length of the buffer.
    k : int
        Age of the value read, in pushes (0 <= k < nbuf).
    """
    j = idx - 1 - k
    while j < 0:
        j += nbuf
    return buf[j]


@njit(cache=True, inline="always")
def _eliminate(a, b, n):
    """Gaussian elimination with partial pivoting of the n x n system a x = b, in place (x in b)."""
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        if p != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = t
            t = b[k]
            b[k] = b[p]
            b[p] = t
        piv = a[k, k]
        for i in range(k + 1, n):
            f = a[i, k] / piv
            if f != 0.0:
                for j in range(k, n):
                    a[i, j] -= f * a[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= a[k, j] * b[j]
        b[k] = s / a[k, k]


@njit(cache=True)
def lu_solve(a, b):
    """Solve the small system a @ x = b in place by Gaussian elimination with partial pivoting.

    For the controller's trapezoidal update (n ~ 10; the plant's 4 x 4 step has :func:`solve4`):
    at these sizes a LAPACK ``dgesv`` call costs about 1.2 us of overhead (bench_simulation.py).

    Parameters
    ----------
    a : ndarray, shape (n, n)
        The matrix, overwritten by its elimination.
    b : ndarray, shape (n,)
        The right-hand side, overwritten by the solution.

    Nothing is returned, on purpose: a compiled function called both from the plant step,
    compiled without reference counting (``_nrt=False``), and from NRT code gets one cached
    machine code, and a returned array is a new reference in one convention and not in the
    other (when the plant and the controller shared this function and it returned ``b``, the
    controller's right-hand side was freed twice: glibc aborts in compare after a synth had
    cached the plant's copy).
    """
    _eliminate(a, b, a.shape[0])


@njit(cache=True)
def solve4(a, b):
    """:func:`lu_solve` for the plant's 4 x 4 implicit step: the constant size lets the loops unroll
    (the generic size cost the PI-driven WLTC 3-4 %). Nothing is returned, as for :func:`lu_solve`.

    Parameters
    ----------
    a : ndarray, shape (4, 4)
        The matrix, overwritten.
    b : ndarray, shape (4,)
        The right-hand side, overwritten by the solution.
    """
    _eliminate(a, b, 4)
