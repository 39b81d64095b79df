"""A MathematicalProgram in Clarabel's standard form, solved by the `clarabel` package.

Clarabel solves  min qᵀx  s.t.  A x + s = b,  s ∈ K  (zero, nonnegative and scaled
upper-triangular PSD cones). Drake 1.51 links Clarabel with its QDLDL factorisation on one
thread only; the package's supernodal `faer` factorisation solves the same program
faster when the KKT system holds dense Gram blocks, as SOS programs' do (timings in
docs/benchmarks.md). The standard form here is the one Drake builds — the iterates agree
with Drake's to the solver's last digits — so statuses mean the same."""

from __future__ import annotations

import importlib.util
import math
import time

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError

__all__ = ["clarabel_available", "conic_form", "solve_clarabel"]

DEFAULTS = {"direct_solve_method": "faer", "max_threads": 1, "verbose": False}


def clarabel_available() -> bool:
    return importlib.util.find_spec("clarabel") is not None


class _Rows:
    """Rows of A (coordinates) and b for one cone kind, appended in order."""

    def __init__(self):
        self.parts, self.count = [], 0

    def add(self, A, cols, rhs, sign=1.0):
        A = sp.coo_matrix(A)
        self.parts.append((A.row + self.count, cols[A.col], sign * A.data,
                           np.asarray(rhs, dtype=float)))
        self.count += A.shape[0]

    def inequality(self, A, cols, lo, hi):
        """lo ≤ A x ≤ hi as s = hi − A x ≥ 0 and s = A x − lo ≥ 0 (finite sides only)."""
        A = sp.csr_matrix(A)
        for side, sign in ((hi, 1.0), (lo, -1.0)):
            keep = np.isfinite(side)
            if keep.any():
                self.add(A[keep], cols, sign * side[keep], sign)


def conic_form(prog):
    """(q, cost constant, A, b, cones) of `prog`: linear costs, linear equalities and
    inequalities, bounding boxes and PSD constraints — what `sos.program` and `sos.exact`
    build. Anything else raises SolverError."""
    import clarabel
    kinds = (prog.linear_equality_constraints(), prog.linear_constraints(),
             prog.bounding_box_constraints(), prog.positive_semidefinite_constraints())
    if len(prog.GetAllConstraints()) != sum(map(len, kinds)):
        raise SolverError("the clarabel package backend takes linear and PSD constraints "
                          "only; use solver='clarabel-drake'")
    if len(prog.GetAllCosts()) != len(prog.linear_costs()):
        raise SolverError("the clarabel package backend takes linear costs only; use "
                          "solver='clarabel-drake'")

    def index(binding):
        return np.asarray(prog.FindDecisionVariableIndices(binding.variables()), dtype=int)

    n = prog.num_vars()
    q, constant = np.zeros(n), 0.0
    for b in prog.linear_costs():
        np.add.at(q, index(b), b.evaluator().a())
        constant += b.evaluator().b()
    zero, nonneg = _Rows(), _Rows()
    for b in prog.linear_equality_constraints():
        e = b.evaluator()
        zero.add(e.get_sparse_A(), index(b), e.lower_bound())
    for b in prog.linear_constraints():
        e = b.evaluator()
        nonneg.inequality(e.get_sparse_A(), index(b), e.lower_bound(), e.upper_bound())
    for b in prog.bounding_box_constraints():
        e = b.evaluator()
        nonneg.inequality(sp.identity(len(b.variables())), index(b), e.lower_bound(),
                          e.upper_bound())
    psd, psd_dims = _Rows(), []
    for b in prog.positive_semidefinite_constraints():
        m, cols = b.evaluator().matrix_rows(), index(b)      # the matrix, column-major
        pairs = [(i, j) for j in range(m) for i in range(j + 1)]
        data = [-1.0 if i == j else -math.sqrt(2.0) for i, j in pairs]   # s = svec(X)
        A = sp.coo_matrix((data, (range(len(pairs)), [i + j * m for i, j in pairs])),
                          shape=(len(pairs), m * m))
        psd.add(A, cols, np.zeros(len(pairs)))
        psd_dims.append(m)
    blocks, cones, offset = [], [], 0
    for rows, cone in ((zero, clarabel.ZeroConeT), (nonneg, clarabel.NonnegativeConeT)):
        if rows.count:
            blocks += [(r + offset, c, d, rhs) for r, c, d, rhs in rows.parts]
            cones.append(cone(rows.count))
            offset += rows.count
    blocks += [(r + offset, c, d, rhs) for r, c, d, rhs in psd.parts]
    cones += [clarabel.PSDTriangleConeT(m) for m in psd_dims]
    offset += psd.count
    if not blocks:
        return q, constant, sp.csc_matrix((0, n)), np.zeros(0), []
    R, C, D, B = (np.concatenate(part) for part in zip(*blocks))
    return q, constant, sp.csc_matrix((D, (R, C)), shape=(offset, n)), B, cones


def solve_clarabel(prog, options: dict | None = None):
    """(raw status, x in prog.decision_variables() order, cost, seconds)."""
    import clarabel
    q, constant, A, b, cones = conic_form(prog)
    settings = clarabel.DefaultSettings()
    for key, val in {**DEFAULTS, **(options or {})}.items():
        if not hasattr(settings, key):
            raise SolverError(f"unknown Clarabel setting {key!r}")
        setattr(settings, key, val)
    t = time.perf_counter()
    sol = clarabel.DefaultSolver(sp.csc_matrix((len(q), len(q))), q, A, b, cones,
                                 settings).solve()
    return str(sol.status), np.asarray(sol.x, dtype=float), sol.obj_val + constant, \
        time.perf_counter() - t
