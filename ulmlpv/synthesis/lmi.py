"""LMI problems as data: variables, affine matrix functions, coefficient extraction.

An LMI problem here is

    minimise  c^T x
    s.t.      F_j(x) = F_j0 + sum_k x_k F_jk  >= 0      (symmetric, PSD)
              g(x)   = g_0  + G x             >= 0      (elementwise)
              e(x)   = e_0  + E x             =  0      (elementwise)

with x the stacked vector of all decision variables. Each ``F_j`` is written once as an
ordinary numpy function of named matrix variables (``X``, ``Ahat``, ...) that also works on
a leading batch axis. The coefficient matrices ``F_jk`` are obtained by evaluating that
function on the basis of each variable in one vectorised call, which is exact because the
function is affine. The same function evaluated at the solution gives the a-posteriori
eigenvalue check, so the model the solver sees and the model that is verified are the same
object. Nothing in this module talks to a solver (see :mod:`ulmlpv.synthesis.solve`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = ["Variable", "LMIProblem", "bblock", "sym_basis", "svec_index", "transpose", "scalar_eye"]

FloatArray = NDArray[np.float64]
#: Coefficients below this (denormal rounding of the basis evaluation) are exact zeros.
_DENORMAL = 1e-300


@dataclass(frozen=True)
class Variable:
    """One named decision variable.

    Parameters
    ----------
    name : str
    kind : {"sym", "full", "scalar"}
    shape : tuple of int
        ``(n, n)`` for "sym", ``(p, q)`` for "full", ``()`` for "scalar".
    offset : int
        Position of the first entry in the stacked vector ``x``.
    """

    name: str
    kind: str
    shape: tuple
    offset: int

    @property
    def size(self) -> int:
        if self.kind == "sym":
            n = self.shape[0]
            return n * (n + 1) // 2
        if self.kind == "full":
            return int(self.shape[0] * self.shape[1])
        return 1

    def basis(self) -> np.ndarray:
        """Basis matrices, shape ``(size, *shape)``; ``x_k`` multiplies ``basis[k]``."""
        if self.kind == "sym":
            return sym_basis(self.shape[0])
        if self.kind == "full":
            p, q = self.shape
            return np.eye(p * q).reshape(p * q, p, q)
        return np.ones((1,))

    def value(self, x: np.ndarray) -> np.ndarray | float:
        """The variable's value from the stacked vector ``x``."""
        v = x[self.offset:self.offset + self.size]
        if self.kind == "sym":
            return np.tensordot(v, sym_basis(self.shape[0]), axes=1)
        if self.kind == "full":
            return v.reshape(self.shape)
        return float(v[0])


def sym_basis(n: int) -> np.ndarray:
    """Basis of symmetric n x n matrices, shape ``(n(n+1)/2, n, n)``, upper triangle by rows."""
    iu, ju = np.triu_indices(n)
    k = np.arange(iu.size)
    out = np.zeros((iu.size, n, n))
    out[k, iu, ju] = 1.0
    out[k, ju, iu] = 1.0
    return out


def svec_index(m: int) -> tuple[NDArray[np.int_], NDArray[np.int_], FloatArray]:
    """Row/column indices and weights of Clarabel's svec.

    The svec of a symmetric matrix is its upper triangle, column-major, with the
    off-diagonal entries scaled by sqrt(2) (so that it preserves the inner product).

    Parameters
    ----------
    m : int
        Size of the symmetric matrix.

    Returns
    -------
    rows, cols : ndarray of int, shape (m (m + 1) / 2,)
    weights : ndarray, shape (m (m + 1) / 2,)
    """
    r, c = [], []
    for j in range(m):
        for i in range(j + 1):
            r.append(i)
            c.append(j)
    rows = np.asarray(r, dtype=int)
    cols = np.asarray(c, dtype=int)
    w = np.where(rows == cols, 1.0, np.sqrt(2.0))
    return rows, cols, w


def transpose(M: Any) -> Any:
    """Transpose of the last two axes (a batch of matrices stays a batch).

    Parameters
    ----------
    M : ndarray, shape (..., p, q)
        A matrix or a batch of matrices.
    """
    return np.swapaxes(M, -1, -2)


def scalar_eye(g: Any, k: int) -> Any:
    """``g * I_k`` for a scalar ``g`` or a batch of scalars of shape ``(b, 1, 1)``.

    Parameters
    ----------
    g : float or ndarray
        The scalar (a number, a 0-d array, or a batch as the LMI functions receive it).
    k : int
        Size of the identity.
    """
    return np.asarray(g)[..., None, None] * np.eye(k) if np.ndim(g) == 0 else g * np.eye(k)


def bblock(rows: list[list[Any]]) -> FloatArray:
    """``np.block`` that broadcasts a leading batch axis.

    Parameters
    ----------
    rows : list of list
        Block rows; entries are arrays of shape ``(..., p, q)``, and ``0`` or ``None``
        means a zero block whose size is inferred from its row and column neighbours.
    """
    batch = ()
    heights: list[int | None] = [None] * len(rows)
    widths: list[int | None] = [None] * len(rows[0])
    for i, row in enumerate(rows):
        for j, blk in enumerate(row):
            if isinstance(blk, np.ndarray) and blk.ndim >= 2:
                heights[i] = blk.shape[-2]
                widths[j] = blk.shape[-1]
                if blk.ndim > 2:
                    batch = np.broadcast_shapes(batch, blk.shape[:-2])
    hs = [h for h in heights if h is not None]
    ws = [w for w in widths if w is not None]
    if len(hs) < len(heights) or len(ws) < len(widths):
        raise ValueError("every block row and column needs at least one sized block")
    out = np.zeros(batch + (sum(hs), sum(ws)))
    r0 = 0
    for i, row in enumerate(rows):
        c0 = 0
        for j, blk in enumerate(row):
            if isinstance(blk, np.ndarray) and blk.ndim >= 2:
                out[..., r0:r0 + hs[i], c0:c0 + ws[j]] = blk
            c0 += ws[j]
        r0 += hs[i]
    return out


def _append_rows(lists: tuple[list, list, list], name: str, M: np.ndarray, m0: np.ndarray) -> None:
    """Append affine rows ``m0 + M x`` (sparse M, dense m0) and their label to ``lists``."""
    import scipy.sparse as sp

    mats, consts, names = lists
    mats.append(sp.csc_matrix(np.atleast_2d(M)))
    consts.append(np.atleast_1d(np.asarray(m0, dtype=float)))
    names.append(name)


@dataclass
class _LMI:
    name: str
    func: Callable
    size: int
    coeff: sp.csc_matrix  # svec(F_k) as columns, shape (m(m+1)/2, nv)
    const: np.ndarray     # svec(F_0)
    var_names: list


@dataclass
class LMIProblem:
    """A linear objective with LMI and elementwise-linear constraints, kept as data.

    Build with :meth:`sym`, :meth:`full`, :meth:`scalar`, then :meth:`add_lmi`
    (``F(vars) >= 0``), :meth:`add_linear`, :meth:`add_equality` and :meth:`minimise`.
    """

    variables: dict = field(default_factory=dict)
    lmis: list = field(default_factory=list)
    lin_G: list = field(default_factory=list)
    lin_g0: list = field(default_factory=list)
    lin_names: list = field(default_factory=list)
    eq_E: list = field(default_factory=list)
    eq_e0: list = field(default_factory=list)
    eq_names: list = field(default_factory=list)
    objective: dict = field(default_factory=dict)
    nv: int = 0

    # -- variables ---------------------------------------------------------------------
    def _add(self, name, kind, shape):
        if name in self.variables:
            raise ValueError(f"variable {name!r} already defined")
        v = Variable(name, kind, tuple(shape), self.nv)
        self.variables[name] = v
        self.nv += v.size
        return v

    def sym(self, name: str, n: int) -> Variable:
        """Declare a symmetric ``n x n`` matrix variable.

        Parameters
        ----------
        name : str
            Variable name (the keyword the LMI functions receive).
        n : int
            Size.
        """
        return self._add(name, "sym", (n, n))

    def full(self, name: str, p: int, q: int) -> Variable:
        """Declare a full ``p x q`` matrix variable.

        Parameters
        ----------
        name : str
            Variable name (the keyword the LMI functions receive).
        p, q : int
            Rows and columns.
        """
        return self._add(name, "full", (p, q))

    def scalar(self, name: str) -> Variable:
        """Declare a scalar variable.

        Parameters
        ----------
        name : str
            Variable name (the keyword the LMI functions receive).
        """
        return self._add(name, "scalar", ())

    # -- constraints -------------------------------------------------------------------
    def _zero_vars(self, names):
        out = {}
        for nm in names:
            v = self.variables[nm]
            out[nm] = np.zeros(v.shape) if v.kind != "scalar" else np.zeros(())
        return out

    def add_lmi(self, name: str, func: Callable, var_names: list[str]) -> None:
        """Add ``func(**vars) >= 0`` (PSD).

        The coefficients are extracted by evaluating ``func`` once at zero and once on the
        basis of each variable (module doc); an LMI of size 0 is dropped.

        Parameters
        ----------
        name : str
            Label of the LMI in :meth:`lmi_eigs` and in the certificate checks.
        func : callable
            Takes the variables named in ``var_names`` as keyword arguments, each either of
            its own shape or with one leading batch axis (scalars then have shape
            ``(b, 1, 1)``), and returns a symmetric array ``(..., m, m)`` affine in them.
        var_names : list of str
            The variables ``func`` depends on (declared before).
        """
        zeros = self._zero_vars(var_names)
        F0 = np.asarray(func(**zeros), dtype=float)
        m = F0.shape[-1]
        if m == 0:  # an empty matrix is PSD: nothing to constrain (order-0 plants)
            return
        ri, ci, w = svec_index(m)
        const = F0[ri, ci] * w
        blocks = []
        for nm in var_names:
            v = self.variables[nm]
            basis = v.basis()
            b = basis.shape[0]
            args = {k: (z[None] if np.ndim(z) else np.zeros((b, 1, 1))) for k, z in zeros.items()}
            args[nm] = basis if v.kind != "scalar" else np.ones((1, 1, 1))
            Fk = np.asarray(func(**args), dtype=float) - F0
            Fk = np.broadcast_to(Fk, (b, m, m))
            S = Fk[:, ri, ci] * w  # (b, nsvec)
            blocks.append((v.offset, S))
        nsv = ri.size
        # assemble column blocks densely then sparsify: the blocks are small and mostly sparse
        dense = np.zeros((nsv, self.nv))
        for off, S in blocks:
            dense[:, off:off + S.shape[0]] += S.T
        dense[np.abs(dense) < _DENORMAL] = 0.0
        import scipy.sparse as sp

        coeff = sp.csc_matrix(dense)
        self.lmis.append(_LMI(name, func, m, coeff, const, list(var_names)))

    def add_linear(self, name: str, G: np.ndarray, g0: np.ndarray) -> None:
        """Add ``g0 + G x >= 0`` elementwise.

        Parameters
        ----------
        name : str
            Label of the constraint.
        G : ndarray, shape (k, nv)
            Coefficients on the stacked variable vector.
        g0 : ndarray, shape (k,)
            Constant term.
        """
        _append_rows((self.lin_G, self.lin_g0, self.lin_names), name, G, g0)

    def add_equality(self, name: str, E: np.ndarray, e0: np.ndarray) -> None:
        """Add ``e0 + E x = 0`` elementwise.

        Parameters
        ----------
        name : str
            Label of the constraint.
        E : ndarray, shape (k, nv)
            Coefficients on the stacked variable vector.
        e0 : ndarray, shape (k,)
            Constant term.
        """
        _append_rows((self.eq_E, self.eq_e0, self.eq_names), name, E, e0)

    def selector(self, var: str, index=None) -> np.ndarray:
        """Row vector ``e`` with ``e @ x`` = the scalar variable (or one entry of a matrix).

        Parameters
        ----------
        var : str
            A scalar or full variable.
        index : (int, int), optional
            The entry of a full variable.
        """
        v = self.variables[var]
        e = np.zeros(self.nv)
        if v.kind == "scalar":
            e[v.offset] = 1.0
        elif v.kind == "full":
            i, j = index
            e[v.offset + i * v.shape[1] + j] = 1.0
        else:
            raise ValueError("use trace_row for symmetric variables")
        return e

    def trace_row(self, var: str) -> np.ndarray:
        """Row vector ``e`` with ``e @ x`` = trace of symmetric variable ``var``."""
        v = self.variables[var]
        e = np.zeros(self.nv)
        iu, ju = np.triu_indices(v.shape[0])
        e[v.offset + np.flatnonzero(iu == ju)] = 1.0
        return e

    def minimise(self, c: np.ndarray) -> None:
        """Set the objective ``min c @ x``.

        Parameters
        ----------
        c : ndarray, shape (nv,)
            Objective row (built from :meth:`selector` and :meth:`trace_row`).
        """
        self.objective = {"c": np.asarray(c, dtype=float)}

    # -- evaluation --------------------------------------------------------------------
    def values(self, x: np.ndarray) -> dict[str, Any]:
        """Named variable values at ``x``.

        Parameters
        ----------
        x : ndarray, shape (nv,)
            The point (stacked variables).
        """
        return {nm: v.value(x) for nm, v in self.variables.items()}

    def lmi_eigs(self, x: np.ndarray) -> dict[str, dict[str, float]]:
        """For each LMI ``F >= 0``: minimum eigenvalue and that divided by ``max(1, ||F||)``.

        Computed from the original functions, not from the solver's slack.

        Parameters
        ----------
        x : ndarray, shape (nv,)
            The point (stacked variables).
        """
        vals = self.values(x)
        out = {}
        for lmi in self.lmis:
            F = np.asarray(lmi.func(**{k: vals[k] for k in lmi.var_names}), dtype=float)
            F = 0.5 * (F + F.T)
            ev = np.linalg.eigvalsh(F)
            scale = max(1.0, float(np.max(np.abs(ev))))
            out[lmi.name] = {"min_eig": float(ev[0]), "rel_margin": float(ev[0] / scale)}
        return out
