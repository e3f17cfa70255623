"""echinus.util.exact (the calibration's fixed-order algebra) against NumPy/LAPACK on the same inputs: equal
to rounding, and order-free where it promises it (fsum sums)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from echinus.util import exact


def test_sums_are_correctly_rounded_whatever_the_order() -> None:
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=1000) * 10.0 ** rng.integers(-8, 8, 1000), rng.normal(size=1000)
    d = exact.dot(a, b)
    p = rng.permutation(1000)
    assert exact.dot(a[p], b[p]) == d  # fsum: the same bits in any order (a BLAS dot is not)
    assert d == math.fsum((a * b).tolist())
    A = rng.normal(size=(300, 5))
    np.testing.assert_allclose(exact.gram(A), A.T @ A, rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(exact.gram(A), exact.gram(A).T)
    np.testing.assert_allclose(exact.tmatvec(A, a[:300]), A.T @ a[:300], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(exact.matvec(A, b[:5]), A @ b[:5], rtol=1e-12, atol=1e-12)


def test_solves_and_eigen_decomposition_agree_with_lapack() -> None:
    rng = np.random.default_rng(5)
    M = rng.normal(size=(40, 8))
    H = M.T @ M
    g = rng.normal(size=8)
    np.testing.assert_allclose(exact.cholesky_solve(H, g), np.linalg.solve(H, g), rtol=1e-10)
    assert exact.cholesky_solve(-H, g) is None  # not positive definite: refused, not garbage
    w, V = exact.eigh(H)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(H), rtol=1e-12)
    np.testing.assert_allclose(V @ np.diag(w) @ V.T, H, atol=1e-10)
    np.testing.assert_allclose(V.T @ V, np.eye(8), atol=1e-13)
    # singular (rank 5): the pseudo-inverse, as numpy's
    S = M[:, :5] @ rng.normal(size=(5, 8))
    Hs = S.T @ S
    np.testing.assert_allclose(exact.pinv_sym(Hs, rcond=1e-10), np.linalg.pinv(Hs, rcond=1e-10, hermitian=True),
                               rtol=1e-6, atol=1e-9 * float(np.abs(np.linalg.pinv(Hs, hermitian=True)).max()))
    t = np.arange(-30.0, 1.0)
    A = np.stack([np.ones_like(t), t], axis=1)
    Y = rng.normal(size=(31, 3))
    np.testing.assert_allclose(exact.lstsq(A, Y), np.linalg.lstsq(A, Y, rcond=None)[0], rtol=1e-10, atol=1e-14)
    with pytest.raises(np.linalg.LinAlgError):
        exact.lstsq(np.ones((5, 2)), np.ones(5))


def test_gram_over_the_common_support_is_the_full_fsum_to_the_bit() -> None:
    """gram sums each entry over the rows where both columns are nonzero (block-sparse Jacobians): the
    same bits as the fsum over every row, signed zeros and underflowing products included."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3000, 24))
    A[rng.random(A.shape) < 0.3] = 0.0
    A[:, 3] = 0.0
    A[:, 4] = -0.0
    A[:1500, 7] = 0.0
    A[:, 9] *= 1e-200  # products with column 9 underflow to (signed) zero
    A[:, 12] = rng.normal(size=3000)  # dense columns take the plain path
    n = A.shape[1]
    ref = np.array([[math.fsum((A[:, i] * A[:, j]).tolist()) for j in range(n)] for i in range(n)])
    np.testing.assert_array_equal(exact.gram(A).view(np.int64), ref.view(np.int64))
