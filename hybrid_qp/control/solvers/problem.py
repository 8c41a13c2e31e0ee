"""The QP data type: ``min 1/2 x'Px + q'x  s.t.  G x <= h, A x = b, lb <= x <= ub``.

Conventions follow qpsolvers: the same eight items ``P q G h A b lb ub``, the same meaning of
an absent item (None), the same ``.npz`` layout for :meth:`QPProblem.save` /
:meth:`QPProblem.load`. Matrices are float64 dense arrays or canonical ``scipy.sparse`` CSC
matrices; vectors are float64 (length,) arrays. A problem is validated once, at
construction; malformed data raise :class:`~hybrid_qp.exceptions.QPProblemError` naming the
matrix (the same checks apply to a warm start, see :func:`check_vector`).

A controller that builds its problems from data of known shapes skips the checks with
:meth:`QPProblem.trusted` (about 100 us of a ~1 ms step); with ``HYBRID_QP_DEBUG=1`` in the
environment every problem is validated again.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeAlias

import numpy as np
import qpsolvers
import scipy.sparse as spa

from hybrid_qp.control.solvers.result import QPDuals
from hybrid_qp.exceptions import QPProblemError

__all__ = ["DEBUG", "SYMMETRY_RTOL", "Matrix", "QPProblem", "check_vector", "dense_to_csc"]

SYMMETRY_RTOL = 1e-8
"""``P`` is symmetric when ``|P - P'| <= SYMMETRY_RTOL * max(1, |P|)`` (round-off of J'J
products passes)."""

Matrix: TypeAlias = np.ndarray | spa.csc_matrix

DEBUG = os.environ.get("HYBRID_QP_DEBUG", "") not in ("", "0")
"""Validate even :meth:`QPProblem.trusted` problems (``HYBRID_QP_DEBUG=1``)."""


def _fail(name: str, message: str, value: Any = None) -> QPProblemError:
    """The error for item ``name`` of a problem under construction (source ``"QPProblem"``)."""
    return QPProblemError(message, source="QPProblem", field=name, value=value)


def _as_float(name: str, v: Any, what: str) -> np.ndarray:
    """``v`` as a float64 array; complex or non-numeric data name ``what`` it should be."""
    if np.iscomplexobj(v):
        raise _fail(name, "complex entries are not allowed", np.asarray(v).dtype)
    try:
        return np.asarray(v, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _fail(name, f"not a numeric {what} ({exc})", type(v).__name__) from None


def _check_matrix(name: str, M: Any, n_cols: int | None) -> Matrix:
    """Float64 dense (rows, n_cols) array or canonical CSC matrix; a 1-D array is one row."""
    if spa.issparse(M):
        if np.iscomplexobj(M.data):
            raise _fail(name, "complex entries are not allowed", M.dtype)
        S = spa.csc_matrix(M, dtype=float)
        if not S.has_canonical_format:
            S = S.copy()  # never sort or sum the caller's arrays in place
            S.sum_duplicates()
        shape = S.shape
        if not np.isfinite(S.data).all():
            raise _fail(name, "contains NaN or inf entries", shape)
        out: Matrix = S
    else:
        D = _as_float(name, M, "matrix")
        if D.ndim == 1:
            D = D.reshape(1, -1)
        if D.ndim != 2:
            raise _fail(name, f"expected a 2-D matrix, got {D.ndim}-D shape {D.shape}",
                        D.shape)
        shape = D.shape
        if not np.isfinite(D).all():
            raise _fail(name, "contains NaN or inf entries", shape)
        out = D
    if n_cols is not None and shape[1] != n_cols:
        raise _fail(name, f"shape {shape} has {shape[1]} columns, expected n = {n_cols} "
                          "(from P)", shape)
    return out


def check_vector(name: str, v: Any, length: int, allow: Literal["", "-inf", "+inf"] = ""
                 ) -> np.ndarray:
    """Float64 (length,) vector; ``allow`` names the one infinity it may contain.

    Raises:
        QPProblemError: ``v`` is not numeric, has another length, or holds NaN or a
            disallowed infinity; ``field`` is ``name``.
    """
    a = _as_float(name, v, "vector")
    if a.ndim == 2 and 1 in a.shape:
        a = a.reshape(-1)
    if a.ndim != 1 or a.shape[0] != length:
        raise _fail(name, f"shape {a.shape}, expected ({length},)", a.shape)
    if allow == "-inf":
        bad = np.isnan(a) | (a == np.inf)
    elif allow == "+inf":
        bad = np.isnan(a) | (a == -np.inf)
    else:
        bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        what = "NaN or inf" if not allow else f"NaN or {'+inf' if allow == '-inf' else '-inf'}"
        raise _fail(name, f"entry {i} is {a[i]} ({what} not allowed)", float(a[i]))
    return a


def _dense(M: Matrix) -> np.ndarray:
    """``M`` as a dense array (itself when it already is one)."""
    return M if isinstance(M, np.ndarray) else M.toarray()


def dense_to_csc(M: Matrix) -> spa.csc_matrix:
    """CSC of the nonzeros of ``M`` (about twice as fast as ``csc_matrix(M)`` for 40x32)."""
    if spa.issparse(M):
        return M
    m, n = M.shape
    MT = M.T
    mask = MT != 0
    idx = np.flatnonzero(mask)
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(mask.sum(axis=1), out=indptr[1:])
    return spa.csc_matrix((MT.ravel()[idx], (idx % m).astype(np.int32), indptr), shape=(m, n))


@dataclass(eq=False)
class QPProblem:
    """``min 1/2 x'Px + q'x  s.t.  G x <= h, A x = b, lb <= x <= ub`` (qpsolvers layout).

    Validated once at construction; treat it as immutable afterwards (converted copies of
    its matrices are cached on it for the backends).

    Attributes:
        P: (n, n) symmetric cost matrix, dense ndarray or ``scipy.sparse`` (stored as CSC).
        q: (n,) cost vector.
        G: (m_in, n) inequality matrix or None; a 1-D array is one row.
        h: (m_in,) inequality right-hand side or None (given iff ``G`` is).
        A: (m_eq, n) equality matrix or None; a 1-D array is one row.
        b: (m_eq,) equality right-hand side or None (given iff ``A`` is).
        lb: (n,) lower bounds or None; ``-inf`` entries mean unbounded below.
        ub: (n,) upper bounds or None; ``+inf`` entries mean unbounded above.

    Raises:
        QPProblemError: A shape mismatch, a missing half of a pair (``G`` without ``h``...),
            NaN/inf in ``P, q, G, h, A, b`` (infinities are allowed only in ``lb``/``ub``,
            and only of the right sign), ``lb > ub``, or a non-symmetric ``P``.
    """

    P: Matrix
    q: np.ndarray
    G: Matrix | None = None
    h: np.ndarray | None = None
    A: Matrix | None = None
    b: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        P = _check_matrix("P", self.P, None)
        n = P.shape[1]
        if P.shape[0] != n:
            raise _fail("P", f"shape {P.shape} is not square", P.shape)
        if n:
            asym = float(abs(P - P.T).max())
            scale = max(1.0, float(abs(P).max()))
            if asym > SYMMETRY_RTOL * scale:
                raise _fail("P", f"not symmetric (max |P - P'| = {asym:.3g}); pass (P + P')/2",
                            asym)
        self.P = P
        self.q = check_vector("q", self.q, n)
        for mat, vec in (("G", "h"), ("A", "b")):
            M, v = getattr(self, mat), getattr(self, vec)
            if (M is None) != (v is None):
                missing, given = (vec, mat) if v is None else (mat, vec)
                raise _fail(missing, f"missing while {given} is given", None)
            if M is not None:
                M = _check_matrix(mat, M, n)
                setattr(self, mat, M)
                setattr(self, vec, check_vector(vec, v, M.shape[0]))
        if self.lb is not None:
            self.lb = check_vector("lb", self.lb, n, allow="-inf")
        if self.ub is not None:
            self.ub = check_vector("ub", self.ub, n, allow="+inf")
        if self.lb is not None and self.ub is not None and (self.lb > self.ub).any():
            i = int(np.flatnonzero(self.lb > self.ub)[0])
            raise _fail("lb", f"lb[{i}] = {self.lb[i]} > ub[{i}] = {self.ub[i]}",
                        float(self.lb[i]))

    @classmethod
    def trusted(cls, P: np.ndarray, q: np.ndarray, G: np.ndarray | None = None,
                h: np.ndarray | None = None, A: np.ndarray | None = None,
                b: np.ndarray | None = None, lb: np.ndarray | None = None,
                ub: np.ndarray | None = None) -> QPProblem:
        """A problem from data its maker guarantees: float64 dense arrays of matching shapes,
        ``P`` symmetric, ``lb <= ub``. Not validated (validated under :data:`DEBUG`); NaN
        data reach the backend, whose failure the caller reports."""
        if DEBUG:
            return cls(P, q, G, h, A, b, lb, ub)
        self = object.__new__(cls)
        self.P, self.q, self.G, self.h, self.A, self.b, self.lb, self.ub = (P, q, G, h, A, b,
                                                                            lb, ub)
        self._cache = {}
        return self

    # -- sizes and checks --------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.q.shape[0])

    @property
    def n_eq(self) -> int:
        """Number of equality rows (rows of ``A``)."""
        return 0 if self.A is None else int(self.A.shape[0])

    @property
    def n_ineq(self) -> int:
        """Number of inequality rows (rows of ``G``)."""
        return 0 if self.G is None else int(self.G.shape[0])

    @property
    def is_sparse(self) -> bool:
        """True when any of ``P, G, A`` is stored as a sparse matrix."""
        return any(spa.issparse(M) for M in (self.P, self.G, self.A))

    def objective(self, x: np.ndarray) -> float:
        """Cost ``1/2 x'Px + q'x`` at ``x`` (n,)."""
        return float(0.5 * x @ (self.P @ x) + self.q @ x)

    def primal_residual(self, x: np.ndarray) -> float:
        """``max(|Ax - b|_inf, [Gx - h]^+, [lb - x]^+, [x - ub]^+)``; inf if ``x`` is not finite.

        Args:
            x: (n,) candidate solution.
        """
        if x.shape != (self.n,) or not np.isfinite(x).all():
            return float("inf")
        r = 0.0
        if self.A is not None and self.b is not None and self.b.size:
            r = max(r, float(np.abs(self.A @ x - self.b).max()))
        if self.G is not None and self.h is not None and self.h.size:
            r = max(r, float((self.G @ x - self.h).max()))
        if self.lb is not None and self.n:
            r = max(r, float((self.lb - x).max()))
        if self.ub is not None and self.n:
            r = max(r, float((x - self.ub).max()))
        return r

    def dual_residual(self, x: np.ndarray, duals: QPDuals) -> float:
        """Stationarity ``|P x + q + A'y + G'z + z_box|_inf``; inf if a needed dual is missing."""
        g = self.P @ x + self.q
        for M, lam in ((self.A, duals.y), (self.G, duals.z)):
            if M is not None:
                if lam is None:
                    return float("inf")
                g = g + M.T @ lam
        if self.lb is not None or self.ub is not None:
            if duals.z_box is None:
                return float("inf")
            g = g + duals.z_box
        return float(np.abs(g).max()) if g.size else 0.0

    # -- conversions -------------------------------------------------------------------
    def dense_matrices(self) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(P, G, A)`` as dense arrays (cached)."""
        if "dense" not in self._cache:
            self._cache["dense"] = tuple(None if M is None else _dense(M)
                                         for M in (self.P, self.G, self.A))
        return self._cache["dense"]

    def sparse_matrices(self) -> tuple[spa.csc_matrix, spa.csc_matrix | None,
                                       spa.csc_matrix | None]:
        """``(P, G, A)`` as CSC matrices of their nonzeros (cached)."""
        if "sparse" not in self._cache:
            self._cache["sparse"] = tuple(None if M is None else dense_to_csc(M)
                                          for M in (self.P, self.G, self.A))
        return self._cache["sparse"]

    def to_qpsolvers(self, sparse: bool | None = None) -> qpsolvers.Problem:
        """The same problem as a :class:`qpsolvers.Problem` (cached per format).

        Args:
            sparse: True for CSC matrices, False for dense, None to keep each matrix's
                storage.
        """
        key = f"qpsolvers:{sparse}"
        if key not in self._cache:
            if sparse is None:
                P, G, A = self.P, self.G, self.A
            elif sparse:
                P, G, A = self.sparse_matrices()
            else:
                P, G, A = self.dense_matrices()
            self._cache[key] = qpsolvers.Problem(P, self.q, G, self.h, A, self.b,
                                                 self.lb, self.ub)
        return self._cache[key]

    @classmethod
    def from_qpsolvers(cls, problem: qpsolvers.Problem) -> QPProblem:
        """Validate a :class:`qpsolvers.Problem` into a QPProblem."""
        return cls(*problem.unpack())

    def save(self, path: str | Path) -> Path:
        """Write the problem to ``.npz`` in the layout of :meth:`qpsolvers.Problem.save`.

        Keys ``P q G h A b lb ub``; matrices dense; an absent item is saved as
        ``np.array(None)``, which :meth:`qpsolvers.Problem.load` reads back as None.

        Args:
            path: Target file; ``.npz`` is appended if missing (as ``numpy.savez`` does).

        Returns:
            The path written.
        """
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_name(p.name + ".npz")
        self.to_qpsolvers(sparse=False).save(str(p))
        return p

    @classmethod
    def load(cls, path: str | Path) -> QPProblem:
        """Read a problem written by :meth:`save` or by :meth:`qpsolvers.Problem.save`.

        Raises:
            QPProblemError: The file cannot be read, or its data are malformed; the message
                names the file and the item.
        """
        p = Path(path)
        try:
            data = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise QPProblemError(f"cannot read problem file ({exc})", source=p) from None
        items: dict[str, Any] = {}
        with data:
            for key in ("P", "q", "G", "h", "A", "b", "lb", "ub"):
                try:
                    items[key] = data[key]
                except KeyError:
                    items[key] = None
                except ValueError:  # np.array(None): an object array, "absent" in qpsolvers
                    items[key] = None
        for key in ("P", "q"):
            if items[key] is None:
                raise QPProblemError("missing", source=p, field=key)
        try:
            return cls(**items)
        except QPProblemError as exc:
            raise QPProblemError(exc.message, source=p, field=exc.field,
                                 value=exc.value) from None
