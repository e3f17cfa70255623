"""studies/sysid_compare.py: the pieces of the side-by-side study (docs/calibration.md, "Side by side with
mujoco.sysid"). Skips without MuJoCo's sysid extra (``pip install 'echinus[sysid]'``); with it, a tiny
identification on echinus's MJCF: one leg's gain from a short run, recovered by ``mujoco.sysid``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from study_loader import load_study

sysid = pytest.importorskip("mujoco.sysid", reason="MuJoCo's sysid extra is not installed (pip install "
                            "'echinus[sysid]')")
if not hasattr(sysid, "optimize"):  # mujoco.sysid imports empty when the extra's dependencies are missing
    pytest.skip("mujoco.sysid without its dependencies (pip install 'echinus[sysid]')", allow_module_level=True)


sc = load_study("sysid_compare")


def test_theta_scaling_round_trips_and_uses_calibrates_steps() -> None:
    from echinus.calibration.fit import STEP
    from echinus.calibration.problem import param_names

    names = param_names(12)
    p = sc.Params(0.55, 27000.0, np.linspace(0.97, 1.03, 12), 0.01, 1.4e-4)
    q = sc._params(sc._theta(p, names), 12)
    assert q.mu_s == pytest.approx(p.mu_s, rel=1e-12) and q.k_n == pytest.approx(p.k_n, rel=1e-12)
    np.testing.assert_allclose(q.gains, p.gains, rtol=0, atol=1e-12)
    assert (q.yaw0, q.yaw_rate) == (p.yaw0, p.yaw_rate)
    # mujoco.minimize steps eps * max(1, |x|): with x = theta / (100 STEP) and eps = 0.01 that is STEP
    assert sc._scales(["mu_s", "leg_gain_3", "imu_yaw_rate"]) * sc.EPS == pytest.approx(
        [STEP["mu_s"], STEP["gain"], STEP["imu_yaw_rate"]])
    for name, th in (("mu_s", 0.1), ("k_n", -0.2), ("leg_gain_0", 0.02), ("imu_yaw_offset", 0.01)):
        assert sc._physical(name, th) == pytest.approx(value_of_theta(name, th))


def value_of_theta(name: str, th: float) -> float:
    return {"mu_s": 0.6 * math.exp(th), "k_n": 2e4 * math.exp(th)}.get(name, 1.0 + th if "gain" in name else th)


def _rollout(gains: list[float], u: np.ndarray) -> np.ndarray:
    """Centre, attitude and leg 0's stroke every 10 ms of the study's MuJoCo model (sc.mujoco_model) with
    leg 0's gain = each of ``gains``, all rolled out at once from the same resting start."""
    import mujoco
    import mujoco.rollout as mjr

    from echinus.sim.mujoco_world import set_state

    spec = sc.SPEC
    models, x0 = [], []
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    for g in gains:
        m = sc.mujoco_model(sc.Params(0.6, 2e4, np.r_[g, np.ones(spec.n_legs - 1)], 0.0, 0.0))
        d = mujoco.MjData(m)
        set_state(m, d, spec, (0.0, 0.0, spec.rest_height()))
        x = np.empty(mujoco.mj_stateSize(m, full))
        mujoco.mj_getState(m, d, x, full)
        models.append(m)
        x0.append(x)
    st, _ = mjr.rollout(models, [mujoco.MjData(models[0])], np.array(x0), np.tile(u, (len(models), 1, 1)))
    return np.asarray(st[:, 9::10, 1:9])  # FULLPHYSICS: time, then qpos = centre (3), quaternion (4), leg 0


def _identify(measured: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """mujoco.sysid on one parameter, leg 0's gain g = 1 + 0.2 x, x in [-1, 1], from g = 1: (fit, 95 % half-width)."""
    from mujoco import minimize

    def residual(x: np.ndarray, _p: Any) -> tuple[list[np.ndarray], None, None]:
        cols = np.atleast_1d(x).reshape(1, -1)
        r = (_rollout(list(1.0 + 0.2 * cols[0]), u) - measured).reshape(cols.shape[1], -1) / 1e-3  # 1 mm units
        return [r.T if np.ndim(x) > 1 else r[0]], None, None

    params = sysid.ParameterDict()
    params.add(sysid.Parameter("leg_gain_0", nominal=0.0, min_value=-1.0, max_value=1.0))
    opt, _ = sysid.optimize(params, residual, optimizer="mujoco", verbose=False, max_iters=10, eps=1e-3)
    x = opt.as_vector()
    r = residual(x, opt)[0][0]
    J = minimize.jacobian_fd(residual=lambda z: residual(z, opt)[0][0], x=x.reshape(-1, 1), r=r.reshape(-1, 1),
                             eps=1e-3, n_res=0)[0]
    _, half = sysid.calculate_intervals([r], np.asarray(J))
    return float(1.0 + 0.2 * x[0]), float(0.2 * half[0])


def _extend_leg0() -> np.ndarray:
    spec = sc.SPEC
    u = np.zeros((400, spec.n_legs))  # 0.4 s at dt = 1 ms: 0.1 s at rest, then leg 0 out at full speed
    u[100:, 0] = spec.leg_speed
    return u


def test_sysid_recovers_a_leg_gain_on_echinus_mjcf() -> None:
    # The data come from the model being fitted (gain 1.03 on the servo's gainprm, the study's mapping),
    # with the exact start and no noise: the residual is zero at the truth, so what is left is the
    # solver's stop (gradient below 1e-8 on a residual in mm units), far below the 3 % it starts off.
    u = _extend_leg0()
    measured = _rollout([1.03], u)[0]
    assert measured[-1, 7] > 0.01  # leg 0 did extend (>= 1 cm of its stroke): the gain shows in the data
    g, half = _identify(measured, u)
    assert g == pytest.approx(1.03, abs=1e-6)
    assert half < 1e-6


def test_sysid_interval_holds_the_gain_under_white_noise() -> None:
    # 0.3 mm Gaussian noise on every sample (seeded): exactly the method's assumption (independent,
    # equal-variance residuals, the model class right), so the t-interval is valid; the fit is held to 3
    # half-widths (99.7 % under that assumption) and the interval must be informative (< 1 % of the gain).
    u = _extend_leg0()
    clean = _rollout([1.03], u)[0]
    noisy = clean + np.random.default_rng(20260).normal(0.0, 3e-4, clean.shape)
    g, half = _identify(noisy, u)
    assert 0.0 < half < 0.01
    assert abs(g - 1.03) <= 3.0 * half
