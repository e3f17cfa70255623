"""The optimiser of ``echinus calibrate``: CMA-ES (optional, global) then robust Gauss-Newton
(Levenberg-Marquardt on the soft-L1 loss, box bounds), each population simulated at once on BatchWorld.

The Gauss-Newton part uses no BLAS, LAPACK or NumPy transcendental kernel (echinus.util.exact: fsum
sums, Cholesky and Jacobi in a fixed order), so the same runs give the same fit to the last bit on
every x86-64 machine (docs/results/README.md); CMA-ES (off by default) does not promise that.

Intervals: from the Gauss-Newton Hessian at the optimum, cov = s^2 (J^T W J)^-1 with W the robust
weights and s^2 the weighted residual variance; a parameter is identifiable when its 95 % half-width
is below ``IDENTIFIABLE`` (relative for scale parameters, absolute for gains and yaw terms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.calibration.problem import RESTITUTION0, START_SIGMA, Params, Problem, decode, param_names, value_of
from echinus.util import exact

F_SCALE = 2.0  # soft-L1 knee, in residual units (sigma): windows that roll the other way count ~linearly


# theta steps for the finite differences and the bounds of the search (see calibration.problem for theta)
STEP = {"mu_s": 0.01, "k_n": 0.05, "gain": 0.002, "imu_yaw_offset": 0.002, "imu_yaw_rate": 2e-5,
        "restitution": 0.05, "k_s_ratio": 0.05, "start_tilt": 0.002, "start_xy": 0.002}


BOUND = {"mu_s": 0.7, "k_n": 2.0, "gain": 0.25, "imu_yaw_offset": 0.3, "imu_yaw_rate": 2e-3,
         "restitution": 1.2, "k_s_ratio": 1.5, "start_tilt": 0.05, "start_xy": 0.05}


START_PRIOR = START_SIGMA  # [rad] per axis: prior of a window's start tilt (--fit-starts): the rest-phase IMU's error


START_XY_PRIOR = 0.01  # [m] per axis: prior of a window's start x-y shift (--fit-starts): one camera frame's noise


START_NAMES = ("start_tilt_x", "start_tilt_y", "start_x", "start_y")  # a window's nuisances (--fit-starts), in order


IDENTIFIABLE = {"mu_s": 0.05, "k_n": 0.25, "gain": 0.01, "imu_yaw_offset": math.radians(1.0),
                "imu_yaw_rate": math.radians(1.0) / 60.0, "restitution": 0.25, "k_s_ratio": 0.25}


def param_kind(name: str) -> str:
    """The parameter class of a theta name (every leg gain is "gain", every start tilt "start_tilt"): the
    key of STEP, BOUND, IDENTIFIABLE."""
    if name.startswith("leg_gain"):
        return "gain"
    return "start_tilt" if name.startswith("start_tilt") else "start_xy" if name.startswith("start_") else name


@dataclass
class FitResult:
    theta: NDArray[np.float64]  # full theta (n + 6)
    params: Params
    names: list[str]
    ci: dict[str, tuple[float, float]]  # 95 % intervals of the physical values
    identifiable: dict[str, tuple[bool, str]]
    cost0: float
    cost: float
    evaluations: int
    history: list[float] = field(default_factory=list)
    start_tilts: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))  # (W, 2) [rad], --fit-starts
    start_xy: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))  # (W, 2) [m], --fit-starts
    ci_sandwich: dict[str, tuple[float, float]] = field(default_factory=dict)  # --window-ci: window_intervals
    ci_bootstrap: dict[str, tuple[float, float]] = field(default_factory=dict)


class CountingResidual:
    """The fit's residual of theta vectors (rows), counting evaluations and updating a progress bar.
    ``fit_starts``: theta goes on past the physical block (n + 6) with each window's start tilt (x, y)
    [rad] (``start_xy``: and its x-y shift [m], START_NAMES), and the residual with one prior row per
    nuisance (tilt / START_PRIOR, shift / START_XY_PRIOR)."""

    def __init__(self, problem: Problem, progress: Any, fit_starts: bool = False, start_xy: bool = False) -> None:
        self.pb, self.bar, self.n = problem, progress, 0
        self.k = problem.n + 6  # the physical block of theta
        self.per = 4 if start_xy else 2  # nuisances per window
        self.starts = self.per * len(problem.windows) if fit_starts else 0
        self.prior = np.tile([START_PRIOR, START_PRIOR, START_XY_PRIOR, START_XY_PRIOR][:self.per],
                             len(problem.windows))

    def residuals(self, thetas: NDArray[np.float64]) -> NDArray[np.float64]:
        T = np.atleast_2d(thetas)
        ps = [decode(t[:self.k], self.pb.contact0, self.pb.n) for t in T]
        if self.starts:
            tilt = T[:, self.k:]
            r = np.hstack([self.pb.residuals(ps, tilt.reshape(len(T), -1, self.per)), tilt / self.prior])
        else:
            r = self.pb.residuals(ps)
        self.n += len(ps)
        if self.bar is not None:
            self.bar.update(len(ps))
        return r


def robust_cost(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Soft-L1 cost per row: sum of 2 f^2 (sqrt(1 + (r/f)^2) - 1) (= the squared residual when small)."""
    a = np.asarray(r, dtype=np.float64)
    terms = 2.0 * F_SCALE**2 * (np.sqrt(1.0 + (a / F_SCALE) ** 2) - 1.0)  # elementwise IEEE: kernel-free
    out = exact.fsum_rows(np.atleast_2d(terms))
    return out if a.ndim > 1 else np.asarray(out[0])


def robust_lm(fun: Any, jac: Any, x0: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
              scale: NDArray[np.float64], max_nfev: int) -> NDArray[np.float64]:
    """Minimise robust_cost(fun(x)) within [lo, hi]: iteratively reweighted Gauss-Newton (soft-L1 weights
    w = 1 / sqrt(1 + (r/f)^2)) in a trust region of radius delta in x / ``scale`` (Levenberg-Marquardt:
    the damping found by bisection so that the step fits; steps projected on the box; delta starts at 1,
    is quartered after a poor step and doubled after a good one that reached it, as SciPy's trf).
    ``max_nfev`` counts the evaluations of ``fun`` (the first included, as SciPy's least_squares)."""
    sc = np.asarray(scale, dtype=np.float64)
    x = np.clip(np.asarray(x0, dtype=np.float64), lo, hi)
    r = fun(x)
    nfev, cost = 1, float(robust_cost(r))
    J, delta = jac(x), 1.0
    while nfev < max_nfev:
        sw = np.sqrt(1.0 / np.sqrt(1.0 + (r / F_SCALE) ** 2))
        Js = J * sw[:, None] * sc[None, :]  # the weighted Jacobian in y = x / scale
        A, g = exact.gram(Js), exact.tmatvec(Js, sw * r)
        y = _trust_step(A, g, delta)
        if y is None:
            break
        xn = np.clip(x + y * sc, lo, hi)
        y = (xn - x) / sc
        ny = exact.norm(y)
        if ny < 1e-8:
            break
        # robust_cost ~ 2 (r W r) locally: predicted decrease -(2 g.y + y.A.y)
        pred = -(2.0 * exact.dot(g, y) + exact.dot(y, exact.matvec(A, y)))
        rn = fun(xn)
        nfev += 1
        cn = float(robust_cost(rn))
        ratio = (cost - cn) / pred if pred > 0.0 else -1.0
        if ratio < 0.25:
            delta = 0.25 * ny
        elif ratio > 0.75 and ny > 0.95 * delta:
            delta *= 2.0
        if cn < cost:
            small = cost - cn < 1e-8 * cost
            x, r, cost = xn, rn, cn
            if small or nfev >= max_nfev:
                break
            J = jac(x)
    return x


def _trust_step(A: NDArray[np.float64], g: NDArray[np.float64], delta: float) -> NDArray[np.float64] | None:
    """y minimising 2 g.y + y.A.y with |y| <= delta: (A + lam I) y = -g, lam >= 0 the least (within a
    factor 1.25, found by bisection in log lam) that gives a step inside the region; all in a fixed order."""
    n = len(g)
    eye = np.eye(n)
    top = max(float(np.max(np.abs(np.diag(A)))), 1e-300)

    def solve(lam: float) -> NDArray[np.float64] | None:
        return exact.cholesky_solve(A + lam * eye, -g)

    y = solve(0.0)
    if y is not None and exact.norm(y) <= delta:
        return y
    lo_l, hi_l = 1e-12 * top, 1e12 * top + exact.norm(g) / delta
    y_hi = solve(hi_l)
    if y_hi is None:
        return None
    for _ in range(200):  # ratio hi/lo down to 1.25
        if hi_l <= 1.25 * lo_l:
            break
        mid = math.sqrt(lo_l * hi_l)
        ym = solve(mid)
        if ym is not None and exact.norm(ym) <= delta:
            hi_l, y_hi = mid, ym
        else:
            lo_l = mid
    return y_hi


def jacobian(ev: CountingResidual, th: NDArray[np.float64], free: list[int],
             steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """Forward-difference Jacobian of the residual at theta ``th`` over the ``free`` indices (steps by index).
    Start nuisances (--fit-starts) are block-sparse (a window's start moves only its rows and its prior
    row): one simulation moves every window's start along one of START_NAMES, and each column keeps its
    window's rows."""
    phys = [i for i in free if i < ev.k]
    pts = np.repeat(th[None], len(phys) + 1, axis=0)
    for c, i in enumerate(phys):
        pts[c + 1, i] += steps[i]
    tilt = [i for i in free if i >= ev.k]
    axes = sorted({(i - ev.k) % ev.per for i in tilt})
    for a in axes:
        p = th.copy()
        for i in tilt:
            if (i - ev.k) % ev.per == a:
                p[i] += steps[i]
        pts = np.vstack([pts, p[None]])
    r = ev.residuals(pts)
    if not tilt:
        return np.asarray(((r[1:] - r[0]) / steps[free][:, None]).T)
    J = np.zeros((r.shape[1], len(free)))
    J[:, :len(phys)] = ((r[1:len(phys) + 1] - r[0]) / steps[phys][:, None]).T
    owner = np.concatenate([ev.pb.row_window, np.full(ev.starts, -1)])
    m = len(ev.pb.row_window)
    for c, i in enumerate(tilt):
        j, a = divmod(i - ev.k, ev.per)
        d = r[1 + len(phys) + axes.index(a)] - r[0]
        col = np.where(owner == j, d, 0.0)
        col[m + i - ev.k] = d[m + i - ev.k]
        J[:, len(phys) + c] = col / steps[i]
    cols = phys + tilt  # the order of ``free`` where the tilts come last (as fit passes them)
    return J if cols == list(free) else J[:, [cols.index(i) for i in free]]


def hold_theta(hold: dict[str, float], c0: Any, n: int) -> dict[int, float]:
    """theta index -> value for parameters held at physical values ``hold`` (names of ``param_names``;
    ``leg_gains`` holds every gain). Raises ConfigError for an unknown name or a value out of range."""
    from echinus.util import validation as v

    names = param_names(n, extra=True)
    out: dict[int, float] = {}
    for k, val in hold.items():
        keys = [f"leg_gain_{i}" for i in range(n)] if k == "leg_gains" else [k]
        for key in keys:
            if key not in names:
                raise v.ConfigError(f"--hold {k}={val:g}: unknown parameter; allowed: leg_gains, {', '.join(names)}")
            i = names.index(key)
            if key in ("mu_s", "k_n", "restitution", "k_s_ratio"):
                ref = {"mu_s": c0.mu_s, "k_n": c0.k_n, "restitution": RESTITUTION0, "k_s_ratio": 1.0}[key]
                if not val > 0:
                    raise v.ConfigError(f"--hold {key}={val:g}: must be > 0")
                th = math.log(val / ref)
            else:
                th = val - 1.0 if key.startswith("leg_gain") else val
            if abs(th) > BOUND[param_kind(key)]:
                raise v.ConfigError(f"--hold {key}={val:g} is outside the search range of the fit")
            out[i] = th
    return out


def parse_hold(text: str) -> dict[str, float]:
    """``NAME=VALUE,...`` (``echinus calibrate --hold``) -> {name: value}; names are checked by hold_theta."""
    from echinus.util import validation as v

    out: dict[str, float] = {}
    for item in (x.strip() for x in text.split(",")):
        name, eq, val = item.partition("=")
        try:
            if item:
                out[name.strip()] = float(val) if eq else float("x")
        except ValueError:
            raise v.ConfigError(f"--hold {item!r}: give NAME=VALUE (e.g. imu_yaw_offset=0,leg_gains=1)") from None
    for key, x in out.items():  # nan or inf would reach the simulator and be blamed on its state
        v.finite(x, f"--hold {key}")
    return out


def fit(problem: Problem, cma_generations: int = 0, max_iter: int = 8, seed: int = 0, progress: Any = None,
        free_extra: bool = True, hold: dict[str, float] | None = None, fit_starts: bool = False,
        start_xy: bool = False, window_ci: int = 0) -> FitResult:
    """Fit theta to ``problem``; ``cma_generations`` > 0 runs CMA-ES first (seeded by ``seed``). ``hold``:
    parameters kept at given physical values (``hold_theta``), e.g. an IMU alignment measured otherwise.
    ``fit_starts``: each window's start tilt (x, y) fitted with the physical parameters as a nuisance,
    with a prior of START_PRIOR per axis; ``start_xy`` (with it): the start's x-y shift too, prior
    START_XY_PRIOR per axis (docs/calibration.md, "Fitted starts", "The bias"). ``window_ci`` > 0: also the
    window-clustered sandwich and bootstrap intervals (``window_intervals``, that many resamplings) in
    FitResult.ci_sandwich / ci_bootstrap; the fit itself is the same to the bit."""
    n = problem.n
    names = param_names(n, extra=True)
    W = len(problem.windows) if fit_starts else 0
    per = 4 if start_xy else 2
    names_all = names + [f"{s}_{j}" for j in range(W) for s in START_NAMES[:per]]
    steps = np.array([STEP[param_kind(k)] for k in names_all])
    bound = np.array([BOUND[param_kind(k)] for k in names_all])
    ev = CountingResidual(problem, progress, fit_starts, start_xy)
    th = np.zeros(len(names_all))
    cost0 = float(robust_cost(ev.residuals(th[None]))[0])
    held = hold_theta(hold or {}, problem.contact0, n)
    for i, val in held.items():
        th[i] = val
    history = [cost0]
    base = [i for i in range(n + 4) if i not in held]
    if cma_generations > 0:
        th = _cma(ev, th, base, bound, cma_generations, seed, history)
    tilts = list(range(len(names), len(names_all)))  # last in every free list (jacobian's block-sparse columns)

    def run_lsq(th: NDArray[np.float64], free: list[int]) -> NDArray[np.float64]:
        def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
            t = th.copy()
            t[free] = x
            r = ev.residuals(t[None])[0]
            history.append(float(robust_cost(r)))
            return r

        def jac(x: NDArray[np.float64]) -> NDArray[np.float64]:
            t = th.copy()
            t[free] = x
            return jacobian(ev, t, free, steps)

        out = th.copy()
        out[free] = robust_lm(fun, jac, th[free], -bound[free], bound[free], steps[free] * 5, max_iter)
        return out

    th = run_lsq(th, base + tilts)
    keep: dict[str, Any] = {}
    ci, ident = intervals(ev, th, names_all, steps, [i for i in range(len(names)) if i not in held] + tilts, keep)
    extra = [i for i in (n + 4, n + 5) if ident[names[i]][0] and i not in held]
    phys = base
    if free_extra and extra:  # restitution / k_s seen in the data: fit them too
        th = run_lsq(th, base + extra + tilts)
        ci, ident = intervals(ev, th, names_all, steps, base + extra + tilts, keep)
        phys = base + extra
    sand: dict[str, tuple[float, float]] = {}
    boot: dict[str, tuple[float, float]] = {}
    if window_ci > 0:  # intervals with the window as the unit, beside the Gauss-Newton ones
        sand, boot = window_intervals(ev, keep["J"], keep["r"], th, names, phys, window_ci)
    for i in held:
        ident[names[i]] = (False, f"held at {value_of(decode(th, problem.contact0, n), names[i]):.6g} (--hold)")
    cost = float(robust_cost(ev.residuals(th[None]))[0])
    k = len(names)
    st = th[k:].reshape(-1, ev.per)
    return FitResult(th[:k], decode(th[:k], problem.contact0, n), names, ci, ident, cost0, cost, ev.n, history,
                     st[:, :2], st[:, 2:4] if start_xy else np.zeros((0, 2)), sand, boot)


def intervals(ev: CountingResidual, th: NDArray[np.float64], names: list[str], steps: NDArray[np.float64],
              free: list[int], keep: dict[str, Any] | None = None,
              ) -> tuple[dict[str, tuple[float, float]], dict[str, tuple[bool, str]]]:
    """95 % intervals (Gauss-Newton, robust weights) for every physical parameter (the first ev.k of
    ``names``; start tilts past them are nuisances: in the Hessian, not reported); parameters outside
    ``free`` are assessed with the others held (their own column only). ``keep``: receives the Jacobian
    ("J", every column of ``names``) and the residual ("r") at ``th`` (for ``window_intervals``)."""
    allidx = list(range(len(names)))
    J = jacobian(ev, th, allidx, steps)
    r = ev.residuals(th[None])[0]
    if keep is not None:
        keep["J"], keep["r"] = J, r
    w = 1.0 / np.sqrt(1.0 + (r / F_SCALE) ** 2)  # soft-L1 IRLS weights
    Jw = J * np.sqrt(w)[:, None]
    s2 = math.fsum((w * r * r).tolist()) / max(1, len(r) - len(free))
    Jf = Jw[:, free]
    Hinv = exact.pinv_sym(exact.gram(Jf))  # fixed-order algebra: the same bits on every machine
    cov = Hinv * s2
    sd = np.zeros(len(names))
    sd[free] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    norms = np.array([exact.norm(Jw[:, i]) for i in allidx])
    unseen = norms <= 1e-12 * max(float(norms.max()), 1e-300)  # the residual does not move with it at all
    sd[unseen] = math.inf  # (pinv would give such a direction zero variance: "identifiable" by mistake)
    for i in allidx:
        if i not in free:  # conditional on the fitted ones: 1 / the information not explained by them
            a = Jw[:, i]
            u = exact.tmatvec(Jf, a)
            info = exact.dot(a, a) - exact.dot(u, exact.matvec(Hinv, u))  # a.a - a.(Jf H^-1 Jf^T a)
            sd[i] = math.sqrt(s2 / info) if info > 0 else math.inf
    p = decode(th, ev.pb.contact0, ev.pb.n)
    ci: dict[str, tuple[float, float]] = {}
    ident: dict[str, tuple[bool, str]] = {}
    for i, k in enumerate(names[:ev.k]):
        h = 1.96 * sd[i]
        val = value_of(p, k)
        if k in ("mu_s", "k_n", "restitution", "k_s_ratio"):
            ci[k] = (val * math.exp(-h), val * math.exp(h)) if math.isfinite(h) else (0.0, math.inf)
            width = math.expm1(h) if math.isfinite(h) else math.inf
            what = f"95 % half-width {100 * width:.1f} % of the value"
        else:
            ci[k] = (val - h, val + h)
            width = h
            what = f"95 % half-width {width:.3g}"
        lim = IDENTIFIABLE[param_kind(k)]
        ok = bool(width < lim)
        reason = (f"{what} < {lim:.3g}" if ok else
                  "the residual does not change with it at all (e.g. a leg that never moved in the windows)"
                  if unseen[i] else f"{what} >= {lim:.3g}: the recorded attitudes and positions barely change with it"
                  + ("" if i in free else "; held at nominal"))
        ident[k] = (ok, reason)
    return ci, ident


def window_scores(ev: CountingResidual, J: NDArray[np.float64], r: NDArray[np.float64], phys: list[int],
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per window j, its share of the Gauss-Newton problem in the physical parameters ``phys`` (theta
    indices < ev.k) with its own start nuisances (--fit-starts) eliminated: (H (W, p, p), u (W, p)) with
    H_j = A_j - B_j D_j^-1 B_j^T and u_j = g_j - B_j D_j^-1 h_j, from the robust-weighted Jacobian ``J``
    (every theta column) and residual ``r`` of window j's rows (its samples and its nuisances' prior rows):
    A, B, D the blocks of Jw^T Jw, g, h of Jw^T rw. A window's nuisances touch only its rows, so sum_j H_j
    is the Schur complement of the whole Hessian and -H^-1 sum_j u_j the Gauss-Newton step: each window's
    part of it is additive (the bootstrap over windows, and studies/calibration_bias.py's per-window bias)."""
    w = 1.0 / np.sqrt(1.0 + (r / F_SCALE) ** 2)
    sw = np.sqrt(w)
    Jw, rw = J * sw[:, None], sw * r
    W = len(ev.pb.windows)
    owner = np.concatenate([ev.pb.row_window, (np.arange(ev.starts) // ev.per) if ev.starts else np.zeros(0, int)])
    owner = owner[:len(r)]
    H, u = np.empty((W, len(phys), len(phys))), np.empty((W, len(phys)))
    for j in range(W):
        rows = np.flatnonzero(owner == j)
        nuis = list(range(ev.k + ev.per * j, ev.k + ev.per * (j + 1))) if ev.starts else []
        Jp = Jw[rows][:, phys]
        A, g = exact.gram(Jp), exact.tmatvec(Jp, rw[rows])
        if nuis:
            Jn = Jw[rows][:, nuis]
            D, h = exact.gram(Jn), exact.tmatvec(Jn, rw[rows])
            B = np.array([[exact.dot(Jp[:, a], Jn[:, b]) for b in range(len(nuis))] for a in range(len(phys))])
            Dinv = exact.pinv_sym(D)
            BD = np.array([exact.matvec(Dinv, B[a]) for a in range(len(phys))])  # B D^-1 (D symmetric)
            A = A - np.array([[exact.dot(BD[a], B[b]) for b in range(len(phys))] for a in range(len(phys))])
            g = g - exact.matvec(BD, h)
        H[j], u[j] = 0.5 * (A + A.T), g
    return H, u


def _exp(x: float) -> float:
    """exp, inf past the float range (an interval the windows do not bound)."""
    return math.exp(x) if x < 700.0 else math.inf


WINDOW_CI_SEED = 0  # the bootstrap's resampling seed (PCG64 integers: the same draws on every machine)


def window_intervals(ev: CountingResidual, J: NDArray[np.float64], r: NDArray[np.float64], th: NDArray[np.float64],
                     names: list[str], phys: list[int], replicates: int,
                     ) -> tuple[dict[str, tuple[float, float]], dict[str, tuple[float, float]]]:
    """95 % intervals that treat each window, not each residual row, as the independent unit (``calibrate
    --window-ci N``; docs/calibration.md "Honest intervals"): a window's rows share its start error and
    any bias of its start, so they are one correlated block. (a) the cluster-robust sandwich
    H^-1 [W / (W - 1) sum_j (u_j - mean u)(u_j - mean u)^T] H^-1 (``window_scores``); (b) a bootstrap over
    windows: ``replicates`` resamplings of the W windows with replacement, each the one Gauss-Newton step
    -H_b^-1 sum_b (u_j - mean u) from the fit, the 2.5 and 97.5 % quantiles of theta. Both of the free
    physical parameters ``phys`` (names[:ev.k]); in theta, then mapped as the Gauss-Newton intervals are.
    Parameters not in ``phys`` get (nan, nan)."""
    H, u = window_scores(ev, J, r, phys)
    W, p = u.shape
    uc = u - np.array([math.fsum(u[:, a].tolist()) / W for a in range(p)])[None, :]
    Ht = exact.fsum_rows(H.reshape(W, -1).T).reshape(p, p)
    Hinv = exact.pinv_sym(Ht)
    meat = exact.gram(uc) * (W / max(1, W - 1))
    cov = np.array([exact.matvec(Hinv, exact.matvec(meat, Hinv[:, a])) for a in range(p)])
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    rng = np.random.default_rng(WINDOW_CI_SEED)
    Hf, steps = H.reshape(W, -1), np.empty((replicates, p))
    for b in range(replicates):
        c = rng.multinomial(W, np.full(W, 1.0 / W)).astype(np.float64)
        Hb = exact.tmatvec(Hf, c).reshape(p, p)
        gb = exact.tmatvec(uc, c)
        y = exact.cholesky_solve(Hb, -gb)
        steps[b] = exact.matvec(exact.pinv_sym(Hb), -gb) if y is None else y
    lo_q, hi_q = np.quantile(steps, 0.025, axis=0), np.quantile(steps, 0.975, axis=0)
    p_at = decode(th, ev.pb.contact0, ev.pb.n)
    sand: dict[str, tuple[float, float]] = {}
    boot: dict[str, tuple[float, float]] = {}
    for i, k in enumerate(names[:ev.k]):
        if i not in phys:
            sand[k] = boot[k] = (math.nan, math.nan)
            continue
        a = phys.index(i)
        val = value_of(p_at, k)
        h = 1.96 * float(sd[a])
        if not np.any(J[:, i] != 0.0):  # the residual does not move with it: unbounded, as Gauss-Newton says
            h, lo_q[a], hi_q[a] = math.inf, -math.inf, math.inf
        if k in ("mu_s", "k_n", "restitution", "k_s_ratio"):
            sand[k] = (val * _exp(-h), val * _exp(h))
            boot[k] = (val * _exp(float(lo_q[a])), val * _exp(float(hi_q[a])))
        else:
            sand[k] = (val - h, val + h)
            boot[k] = (val + float(lo_q[a]), val + float(hi_q[a]))
    return sand, boot


def _cma(ev: CountingResidual, th: NDArray[np.float64], free: list[int], bound: NDArray[np.float64], generations: int,
         seed: int, history: list[float]) -> NDArray[np.float64]:
    try:
        import cma
    except ImportError as e:  # pragma: no cover - the [calibrate] extra
        raise ImportError("CMA-ES needs the 'cma' package: pip install 'echinus[calibrate]'") from e
    scale = bound[free] / 4.0
    es = cma.CMAEvolutionStrategy(np.zeros(len(free)), 0.5, {
        "seed": int(seed) + 1, "bounds": [-4.0, 4.0], "verbose": -9, "maxiter": int(generations)})
    while not es.stop():
        xs = np.array(es.ask())
        pts = np.repeat(th[None], len(xs), axis=0)
        pts[:, free] = xs * scale
        c = robust_cost(ev.residuals(pts))
        es.tell(list(xs), list(c))
        history.append(float(np.min(c)))
    out = th.copy()
    out[free] = np.asarray(es.result.xbest) * scale
    return out


__all__ = ["CountingResidual", "FitResult", "fit", "jacobian", "param_kind",
           "hold_theta", "parse_hold", "intervals", "robust_cost", "robust_lm", "window_intervals", "window_scores"]
