"""Linear algebra whose every bit is the same on every x86-64 machine (docs/results/README.md).

NumPy picks its SIMD kernels and OpenBLAS its dot/gemm kernels by CPU, so ``a @ b``, ``np.linalg.*`` and
NumPy's transcendental ufuncs may differ in the last bits between two machines, and a fit that iterates
on them (``echinus calibrate``) carries that difference into its result. Here every sum is ``math.fsum``
(correctly rounded: independent of order and kernel), every product or quotient an IEEE elementwise
operation, and the small dense algebra (n <= ~30) runs in Python floats in a fixed order. Only what a
fit or a decision depends on needs this; plotting and reporting may use NumPy freely.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def dot(a: Any, b: Any) -> float:
    """sum_i a_i b_i, correctly rounded from the exact products' rounded values (a, b 1-D)."""
    return math.fsum((np.asarray(a, dtype=np.float64) * np.asarray(b, dtype=np.float64)).tolist())


def norm(a: Any) -> float:
    """Euclidean norm of a 1-D vector."""
    return math.sqrt(dot(a, a))


def fsum_rows(x: Any) -> Array:
    """Per row of a 2-D array: its sum, correctly rounded."""
    return np.array([math.fsum(r) for r in np.asarray(x, dtype=np.float64).tolist()], dtype=np.float64)


def matvec(A: Any, x: Any) -> Array:
    """A @ x (A (m, n), x (n,)) with each entry an fsum."""
    return fsum_rows(np.asarray(A, dtype=np.float64) * np.asarray(x, dtype=np.float64)[None, :])


def gram(A: Any) -> Array:
    """A^T A (A (m, n)), each entry an fsum over the m rows (symmetric by construction). An fsum is the
    exact sum rounded once (and 0.0 for only zeros), so each entry sums over the rows where both
    columns are nonzero: the same bits, and block-sparse columns (calibrate --fit-starts) cost little."""
    a = np.asarray(A, dtype=np.float64)
    m, n = a.shape
    cols = [a[:, i] for i in range(n)]
    nz = [np.flatnonzero(c) for c in cols]
    g = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            if len(nz[i]) == m and len(nz[j]) == m:
                g[i, j] = g[j, i] = math.fsum((cols[i] * cols[j]).tolist())
            else:
                k = nz[i] if len(nz[j]) == m else nz[j] if len(nz[i]) == m else np.intersect1d(nz[i], nz[j],
                                                                                             assume_unique=True)
                g[i, j] = g[j, i] = math.fsum((cols[i][k] * cols[j][k]).tolist())
    return g


def tmatvec(A: Any, y: Any) -> Array:
    """A^T y (A (m, n), y (m,)), each entry an fsum."""
    a = np.asarray(A, dtype=np.float64)
    return fsum_rows((a * np.asarray(y, dtype=np.float64)[:, None]).T)


def cholesky_solve(A: Any, b: Any) -> Array | None:
    """x with A x = b for a symmetric positive definite A (n, n), by Cholesky in a fixed order; None when
    A is not numerically positive definite."""
    a = np.asarray(A, dtype=np.float64).tolist()
    n = len(a)
    L = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = math.fsum([a[i][j]] + [-L[i][k] * L[j][k] for k in range(j)])
            if i == j:
                if not s > 0.0:
                    return None
                L[i][i] = math.sqrt(s)
            else:
                L[i][j] = s / L[j][j]
    y = [0.0] * n
    bb = [float(v) for v in np.asarray(b, dtype=np.float64)]
    for i in range(n):
        y[i] = math.fsum([bb[i]] + [-L[i][k] * y[k] for k in range(i)]) / L[i][i]
    x = [0.0] * n
    for i in reversed(range(n)):
        x[i] = math.fsum([y[i]] + [-L[k][i] * x[k] for k in range(i + 1, n)]) / L[i][i]
    return np.array(x, dtype=np.float64)


def eigh(A: Any, sweeps: int = 100) -> tuple[Array, Array]:
    """Eigenvalues (ascending) and eigenvectors (columns) of a symmetric A (n, n): cyclic Jacobi
    rotations in a fixed order until the off-diagonal part is below 1e-30 of the norm (or ``sweeps``)."""
    a = [list(map(float, r)) for r in np.asarray(A, dtype=np.float64)]
    n = len(a)
    v = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    scale = math.fsum(x * x for r in a for x in r)
    for _ in range(sweeps):
        off = math.fsum(a[i][j] * a[i][j] for i in range(n) for j in range(n) if i != j)
        if off <= 1e-30 * scale or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                if a[p][q] == 0.0:
                    continue
                theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # A <- A J (columns p, q)
                    akp, akq = a[k][p], a[k][q]
                    a[k][p], a[k][q] = c * akp - s * akq, s * akp + c * akq
                for k in range(n):  # A <- J^T A (rows p, q)
                    apk, aqk = a[p][k], a[q][k]
                    a[p][k], a[q][k] = c * apk - s * aqk, s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = v[k][p], v[k][q]
                    v[k][p], v[k][q] = c * vkp - s * vkq, s * vkp + c * vkq
    w = [a[i][i] for i in range(n)]
    order = sorted(range(n), key=lambda i: (w[i], i))
    return (np.array([w[i] for i in order], dtype=np.float64),
            np.array([[v[k][i] for i in order] for k in range(n)], dtype=np.float64).reshape(n, n))


def pinv_sym(A: Any, rcond: float = 1e-15) -> Array:
    """Pseudo-inverse of a symmetric positive semi-definite A: eigenvalues below rcond x the largest
    (in absolute value) count as zero."""
    w, V = eigh(A)
    n = len(w)
    big = max((abs(x) for x in w), default=0.0)
    inv = [1.0 / x if abs(x) > rcond * big and x != 0.0 else 0.0 for x in w.tolist()]
    out = np.empty((n, n))
    vl = V.tolist()
    for i in range(n):
        for j in range(i, n):
            out[i, j] = out[j, i] = math.fsum(vl[i][k] * inv[k] * vl[j][k] for k in range(n))
    return out


def lstsq(A: Any, B: Any) -> Array:
    """Least-squares solution of A X = B (A (m, n) of full column rank, n small; B (m,) or (m, k)) by the
    normal equations, fsum and Cholesky; columns of A are scaled to unit norm first (conditioning)."""
    a = np.asarray(A, dtype=np.float64)
    b = np.asarray(B, dtype=np.float64)
    s = np.array([norm(a[:, i]) for i in range(a.shape[1])])
    s[s == 0.0] = 1.0
    an = a / s[None, :]
    g = gram(an)
    cols = [b] if b.ndim == 1 else [b[:, k] for k in range(b.shape[1])]
    out = []
    for c in cols:
        x = cholesky_solve(g, tmatvec(an, c))
        if x is None:
            raise np.linalg.LinAlgError("exact.lstsq: A has no full column rank")
        out.append(x / s)
    return out[0] if b.ndim == 1 else np.stack(out, axis=1)


__all__ = ["cholesky_solve", "dot", "eigh", "fsum_rows", "gram", "lstsq", "matvec", "norm", "pinv_sym", "tmatvec"]
