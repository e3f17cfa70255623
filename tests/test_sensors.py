"""Sensors: rates, noise statistics, drift, latency, dropout, determinism from the seed, bad input."""

import math

import numpy as np
import pytest

import echinus as ec
from echinus.control.sensors import Camera, Imu
from echinus.util.quat import quat_angle, quat_exp, quat_mul


def poll(sensor, truth, t_end=10.0, dt=1e-3):
    out = []
    for n in range(int(round(t_end / dt)) + 1):
        r = sensor.read(n * dt, truth)
        if r is not None:
            out.append(r)
    return out


def test_imu_rate_and_exact_without_noise():
    q = quat_exp([0.3, -0.2, 0.5])
    rs = poll(Imu(np.random.default_rng(0)), q, 10.0)
    assert len(rs) == 1001  # samples at k / 100 Hz, k = 0..1000
    np.testing.assert_allclose(np.diff([r.time for r in rs]), 0.01, atol=1e-12)
    np.testing.assert_allclose(rs[-1].value, q, atol=1e-15)


def test_imu_noise_statistics():
    imu = Imu(np.random.default_rng(1), noise=0.01)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    ang = np.array([quat_angle(r.value, q) for r in poll(imu, q, 20.0)])
    # the angle of an isotropic 3-D Gaussian rotation vector: E[a^2] = 3 sigma^2; 2001 samples give
    # a relative standard error of sqrt(2/3 / 2001) = 1.8 %, so 6 % is > 3 sigma.
    assert np.mean(ang**2) == pytest.approx(3 * 0.01**2, rel=0.06)


def test_imu_yaw_drift():
    imu = Imu(np.random.default_rng(0), yaw_drift=0.01)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    rs = poll(imu, q, 10.0)
    # after 10 s of 0.01 rad/s the reading is the truth yawed by 0.1 rad about world z
    np.testing.assert_allclose(rs[-1].value, quat_mul(quat_exp([0, 0, 0.1]), q), atol=1e-15)
    assert quat_angle(rs[-1].value, q) == pytest.approx(0.1, abs=1e-12)


def test_camera_rate_latency_dropout():
    cam = Camera(np.random.default_rng(2), rate=30.0, latency=0.1)
    p = np.array([1.0, 2.0, 0.2])
    rs = poll(cam, p, 10.0)
    assert len(rs) == 298  # captures at k/30 for k = 0..300, delivered 0.1 s later, up to t = 10 s
    assert all(r.received == pytest.approx(r.time + 0.1) for r in rs)
    np.testing.assert_array_equal(rs[0].value, [1.0, 2.0])
    lossy = poll(Camera(np.random.default_rng(3), dropout=0.2), p, 100.0)
    # 3001 captures, keep probability 0.8: expect 2401 +- 22 (1 sigma); allow 4 sigma
    assert abs(len(lossy) - 0.8 * 3001) < 4 * math.sqrt(3001 * 0.2 * 0.8)


def test_camera_noise_statistics_and_latency_uses_capture_truth():
    cam = Camera(np.random.default_rng(4), noise=0.005)
    xs = np.array([r.value for r in poll(cam, (0.0, 0.0), 100.0)])
    # 3001 samples per axis: std error of the std ~ 1.3 %; 5 % tolerance
    assert np.std(xs, axis=0) == pytest.approx([0.005, 0.005], rel=0.05)
    assert np.abs(np.mean(xs, axis=0)).max() < 4 * 0.005 / math.sqrt(3001)
    cam = Camera(np.random.default_rng(0), rate=10.0, latency=0.25)
    got = []
    for n in range(101):  # truth moves at 1 m/s along x
        r = cam.read(n * 0.01, (n * 0.01, 0.0))
        if r is not None:
            got.append(r)
    # delivered at 0.25, 0.35, ..., with the positions captured at 0.0, 0.1, ...
    assert [round(r.received, 6) for r in got] == [0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95]
    np.testing.assert_allclose([r.value[0] for r in got], [r.time for r in got], atol=1e-12)


def test_determinism_from_seed():
    def run(seed):
        imu = Imu(np.random.default_rng(seed), noise=0.02, yaw_drift=0.001)
        cam = Camera(np.random.default_rng(seed + 1), noise=0.01, dropout=0.1, latency=0.05)
        a = [r.value for r in poll(imu, (1, 0, 0, 0), 2.0)]
        b = [r.value for r in poll(cam, (0.5, 0.5), 2.0)]
        return np.concatenate([np.ravel(a), np.ravel(b)])

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))


def test_slow_polling_returns_newest_sample():
    imu = Imu(np.random.default_rng(0))
    assert imu.read(0.0, (1, 0, 0, 0)).time == 0.0
    assert imu.read(0.005, (1, 0, 0, 0)) is None
    assert imu.read(0.0555, (1, 0, 0, 0)).time == pytest.approx(0.05)


@pytest.mark.parametrize(
    "make, key",
    [
        (lambda g: Imu(g, rate=0), "imu.rate"),
        (lambda g: Imu(g, noise=-1), "imu.noise"),
        (lambda g: Camera(g, latency=-0.1), "camera.latency"),
        (lambda g: Camera(g, dropout=1.0), "camera.dropout"),
        (lambda g: Camera(g, noise=float("nan")), "camera.noise"),
        (lambda g: Imu(42), "imu.rng"),
    ],
)
def test_bad_sensor_params(make, key):
    with pytest.raises(ec.ConfigError, match=key):
        make(np.random.default_rng(0))


def test_batched_imu_errors_equal_one_by_one():
    # The compiled loop draws the IMU's errors for a whole chunk at once; they must be the very
    # numbers K single samples would give (same stream, same arithmetic).
    for drift in (0.002, -0.0013, 0.0):
        a = Imu(np.random.default_rng(3), 100.0, 0.01, drift)
        b = Imu(np.random.default_rng(3), 100.0, 0.01, drift)
        t = np.arange(500) * 0.01
        batched = a.errors(t)
        single = np.array([np.concatenate(b.error(x)) for x in t])
        np.testing.assert_array_equal(batched, single)
    with pytest.raises(ValueError, match="new sample"):
        a.errors([1.0, 1.001])
