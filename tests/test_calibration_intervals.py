"""Intervals with the window as the unit (calibration.fit.window_scores, window_intervals; calibrate
--window-ci): checked on linear least-squares problems, where the Gauss-Newton algebra is exact, against
the dense normal equations and by Monte Carlo coverage."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np

from echinus.calibration.fit import window_intervals, window_scores
from echinus.model.contact import ContactParams

N_LEGS = 1  # theta: mu_s, k_n, leg_gain_0, yaw offset, yaw rate (+ restitution, k_s ratio: not fitted)
K = N_LEGS + 6
PHYS = list(range(N_LEGS + 4))


def _ev(W: int, rows: int, per: int) -> Any:
    """The parts of a CountingResidual that window_scores reads: W windows of ``rows`` rows each, ``per``
    start nuisances per window (0: none), their prior rows after the samples."""
    pb = SimpleNamespace(row_window=np.repeat(np.arange(W), rows), windows=[None] * W, contact0=ContactParams(),
                         n=N_LEGS)
    return SimpleNamespace(pb=pb, k=K, per=max(per, 1), starts=per * W)


def _design(rng: np.random.Generator, W: int, rows: int, per: int) -> np.ndarray:
    """A Jacobian over every theta column (physical block K, then per nuisances per window), block-sparse
    as calibrate's: a window's nuisances move only its rows and its prior rows."""
    m = W * rows
    J = np.zeros((m + per * W, K + per * W))
    J[:m, :len(PHYS)] = rng.normal(size=(m, len(PHYS)))
    for j in range(W):
        J[j * rows:(j + 1) * rows, K + per * j:K + per * (j + 1)] = rng.normal(size=(rows, per))
        J[m + per * j + np.arange(per), K + per * j + np.arange(per)] = 2.0  # prior rows: nuisance / 0.5
    return J


def test_window_shares_add_up_to_the_dense_gauss_newton_step() -> None:
    rng = np.random.default_rng(3)
    W, rows, per = 7, 15, 4
    ev = _ev(W, rows, per)
    J = _design(rng, W, rows, per)
    r = rng.normal(size=J.shape[0]) * 0.3  # small: the soft-L1 weights stay near 1 but not at it
    H, u = window_scores(ev, J, r, PHYS)
    w = np.sqrt(1.0 / np.sqrt(1.0 + (r / 2.0) ** 2))
    Jw, rw = J * w[:, None], r * w
    cols = PHYS + list(range(K, J.shape[1]))
    A = Jw[:, cols].T @ Jw[:, cols]
    step = -np.linalg.solve(A, Jw[:, cols].T @ rw)[:len(PHYS)]
    p = len(PHYS)
    schur = A[:p, :p] - A[:p, p:] @ np.linalg.solve(A[p:, p:], A[p:, :p])
    np.testing.assert_allclose(H.sum(axis=0), schur, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(-np.linalg.solve(H.sum(axis=0), u.sum(axis=0)), step, rtol=1e-8, atol=1e-10)


def _coverage(window_sd: float, trials: int, seed: int) -> dict[str, float]:
    """Coverage of the leg gain's 95 % intervals (Gauss-Newton as calibrate computes them, sandwich,
    bootstrap) on a linear problem with noise sd 1 per row plus a shared offset of sd ``window_sd`` along
    the window's own regressor (a start error that every row of the window sees)."""
    rng = np.random.default_rng(seed)
    W, rows = 30, 12
    ev = _ev(W, rows, 0)
    hits = {"gauss_newton": 0, "sandwich": 0, "bootstrap": 0}
    truth = np.zeros(len(PHYS))
    for _ in range(trials):
        X = rng.normal(size=(W * rows, len(PHYS)))
        z = np.repeat(rng.normal(size=W) * window_sd, rows)
        y = X @ truth + rng.normal(size=W * rows) + z * X[:, 2]
        th_hat = np.linalg.lstsq(X, y, rcond=None)[0]
        r = X @ th_hat - y
        J = np.zeros((len(r), K))
        J[:, :len(PHYS)] = X
        th = np.zeros(K)
        th[:len(PHYS)] = th_hat
        sand, boot = window_intervals(ev, J, r, th, ["mu_s", "k_n", "leg_gain_0", "imu_yaw_offset", "imu_yaw_rate",
                                                     "restitution", "k_s_ratio"], PHYS, 300)
        w = 1.0 / np.sqrt(1.0 + (r / 2.0) ** 2)
        s2 = float(np.sum(w * r * r)) / (len(r) - len(PHYS))
        Jw = X * np.sqrt(w)[:, None]
        sd = math.sqrt(s2 * np.linalg.inv(Jw.T @ Jw)[2, 2])
        g = 1.0 + th_hat[2]
        hits["gauss_newton"] += abs(th_hat[2]) <= 1.96 * sd
        hits["sandwich"] += sand["leg_gain_0"][0] <= 1.0 <= sand["leg_gain_0"][1]
        hits["bootstrap"] += boot["leg_gain_0"][0] <= 1.0 <= boot["leg_gain_0"][1]
        assert sand["leg_gain_0"][0] < g < sand["leg_gain_0"][1]
        assert math.isnan(sand["restitution"][0])  # not fitted: no interval
    return {k: v / trials for k, v in hits.items()}


def test_window_intervals_cover_where_gauss_newton_does_not() -> None:
    """With a shared error per window (sd 1 per row, 12 rows, window offset sd 0.6 along the gain's own
    regressor: the windows' variance 1 + 12 x 0.36 = 5.3 x what Gauss-Newton assumes), the Gauss-Newton
    95 % interval is 1 / sqrt(5.3) as wide as it should be, so it covers about 2 Phi(1.96 / 2.3) - 1 = 61 %;
    the window-clustered ones cover near 95 % (30 windows: a few points below it, the sandwich's small-
    sample bias; seeded: 61 / 91 / 90 %). 80 trials: a binomial sd of 3-5 points."""
    cov = _coverage(0.6, 80, 11)
    assert cov["gauss_newton"] < 0.78
    assert cov["sandwich"] >= 0.85
    assert cov["bootstrap"] >= 0.83


def test_window_intervals_agree_with_gauss_newton_on_independent_rows() -> None:
    """Without a shared window error both kinds are right, so both cover near 95 % (40 trials, seeded: 95 / 90 /
    88 %; binomial sd about 4 points)."""
    cov = _coverage(0.0, 40, 5)
    assert cov["gauss_newton"] >= 0.85
    assert cov["sandwich"] >= 0.83
    assert cov["bootstrap"] >= 0.8
