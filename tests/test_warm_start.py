"""The warm start from the climb study's fields (echinus.tuning.warm_start): the frame change is exact for the
degree <= 3 fields, the ground axes agree with the policy's own slope signals, and the split by side is the
mirror image."""

from __future__ import annotations

import math

import numpy as np
import pytest

from echinus.control.policy import NB
from echinus.tuning import warm_start as W


def _rot(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_reframe_is_exact_for_any_rotation() -> None:
    rng = np.random.default_rng(3)
    r = W.sphere_points(400)
    probe = rng.standard_normal((50, 3))
    probe /= np.linalg.norm(probe, axis=1)[:, None]
    for _ in range(3):
        c, M = rng.standard_normal(NB), _rot(rng)
        c2 = W.reframe(c, M, r)
        # the same field: its value at d = M r equals the new coefficients' value at r (rounding only)
        np.testing.assert_allclose(W.basis_matrix(probe) @ c2, W.basis_matrix(probe @ M.T) @ c, atol=1e-10)
    np.testing.assert_allclose(W.reframe(c, np.eye(3), r), c, atol=1e-12)


@pytest.mark.parametrize(("slope", "offset"), [(0.0, 0.0), (10.0, 0.0), (10.0, 72.0), (8.0, -65.0), (12.0, 180.0)])
def test_ground_axes_are_a_right_handed_frame_matching_the_policy_signals(slope: float, offset: float) -> None:
    G = W.ground_axes(slope, offset)
    np.testing.assert_allclose(G @ G.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(G) == pytest.approx(1.0)
    n = G[2]  # the plane's normal in the heading frame, as the policy's ground estimate sees it (heading = i)
    assert n[2] == pytest.approx(math.cos(math.radians(slope)))
    # policy.py: uphill = -(c n_x + s n_y), lateral = -(-s n_x + c n_y) at heading 0 of the heading frame
    assert -n[0] == pytest.approx(math.sin(math.radians(slope)) * math.cos(math.radians(offset)), abs=1e-14)
    assert -n[1] == pytest.approx(W.lateral_signal(slope, offset), abs=1e-14)
    # the ground's uphill axis rises: its vertical component is sin(slope)
    assert G[0][2] == pytest.approx(math.sin(math.radians(slope)))


def test_traverse_grade_settles_at_the_offset() -> None:
    for slope, off in ((8.0, 60.0), (10.0, 72.0), (12.0, 45.0)):
        g = W.traverse_grade(slope, off)
        assert math.tan(math.radians(g)) / math.tan(math.radians(slope)) == pytest.approx(math.cos(math.radians(off)))


def test_split_by_side_is_the_mirror_image() -> None:
    rng = np.random.default_rng(5)
    c = rng.standard_normal(NB)
    even, odd = W.split_y(c)
    np.testing.assert_array_equal(even + odd, c)
    r = W.sphere_points(300)
    mirror = r * np.array([1.0, -1.0, 1.0])
    # even - odd is the field at the mirrored directions
    np.testing.assert_allclose(W.basis_matrix(r) @ (even - odd), W.basis_matrix(mirror) @ c, atol=1e-12)


def test_climb_rows_b_exact_and_target_a_quarter_of_the_logits() -> None:
    rng = np.random.default_rng(7)
    th = np.r_[0.05 * rng.standard_normal(NB), rng.standard_normal(NB)]
    r = W.sphere_points(600)
    out = W.climb_rows(th, 10.0, 70.0, r)
    M = W.ground_axes(10.0, 70.0)
    np.testing.assert_allclose(out["b_even"] + out["b_odd"], W.reframe(th[NB:], M, r), atol=1e-12)
    np.testing.assert_allclose(out["a_even"] + out["a_odd"], W.reframe(th[:NB], M, r) / 4.0, atol=1e-12)
    # sigmoid(x) = 1/2 + x / 4 - x^3 / 48 + ...: for small logits the clamp's target is the sigmoid's to O(x^3)
    assert out["target_rms"] < 1e-3
    assert out["lateral"] == pytest.approx(-math.sin(math.radians(10.0)) * math.sin(math.radians(70.0)))
    zero = W.climb_rows(np.zeros(2 * NB), 10.0, 70.0, r)
    assert not np.any(zero["a_even"]) and not np.any(zero["a_odd"]) and not np.any(zero["b_even"])
    with pytest.raises(ValueError, match="32 numbers"):
        W.climb_rows(np.zeros(5), 10.0, 70.0, r)


def test_the_shipped_warm_start_is_the_packaged_policy_plus_the_mapped_climb_field() -> None:
    """examples/train-slope-warm.toml (written by studies/slope_policy.py start): the packaged policy's rows
    with the turn row made room for "lateral", and on the 10 deg traverse it was mapped for (the signals'
    values there) its rows add up to the climb study's field, on both sides (the mirror side the mirror)."""
    from pathlib import Path

    from echinus.eval.experiments.learned import packaged_policy
    from echinus.tuning.train import TrainConfig
    from echinus.util import validation as v
    from study_loader import load_study

    sp = load_study("slope_policy")
    path = Path(__file__).resolve().parents[1] / "examples" / "train-slope-warm.toml"
    cfg = TrainConfig(v.load_toml(path, "train file"), str(path))
    pol, info = sp.warm_start()
    np.testing.assert_array_equal(cfg.start.vector(), pol.vector())
    assert cfg.start.gait == pol.gait and pol.gait.traverse_switch_deg == 179.0
    pk = packaged_policy()
    for sig in ("one", "stall", "kick", "start"):
        g, h = pk.signals.index(sig), pol.signals.index(sig)
        assert pol.a[16 * h:16 * h + 16] == pk.a[16 * g:16 * g + 16]
        assert pol.b[16 * h:16 * h + 16] == pk.b[16 * g:16 * g + 16]
        assert pol.mix[h] == pk.mix[g]
    assert (pol.w_law, pol.gain, pol.start_time) == (pk.w_law, pk.gain, pk.start_time)
    c = W.climb_rows(sp.climb_fields([10.0])[10.0], 10.0, info["offset_deg"])
    row = {s: np.asarray(pol.a[16 * i:16 * i + 16]) for i, s in enumerate(pol.signals)}
    for side in (1.0, -1.0):
        total = row["one"] + info["uphill"] * row["uphill"] + side * abs(info["lateral"]) * row["lateral"]
        want = c["a_even"] + side * c["a_odd"]
        np.testing.assert_allclose(total, want, atol=1e-9)
