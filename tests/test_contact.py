"""ContactParams: restitution constructor, validation, TOML tables."""

from __future__ import annotations

import math

import pytest

import echinus as ec
from echinus.model.contact import damping_ratio_from_restitution


def test_from_restitution_formula() -> None:
    c = ec.ContactParams.from_restitution(0.5, k_n=1e4, mass=2.0)
    zeta = -math.log(0.5) / math.sqrt(math.pi**2 + math.log(0.5) ** 2)
    assert c.c_n == pytest.approx(2 * zeta * math.sqrt(2.0 * 1e4))
    assert c.k_s == pytest.approx(1e4 * 2 / 7)
    assert c.c_s == pytest.approx(c.c_n / 2)
    # The linear oscillator's restitution: e = exp(-pi zeta / sqrt(1 - zeta^2)).
    z = damping_ratio_from_restitution(0.5)
    assert math.exp(-math.pi * z / math.sqrt(1 - z * z)) == pytest.approx(0.5)


def test_defaults_are_the_documented_restitution() -> None:
    assert ec.ContactParams() == ec.ContactParams.from_restitution(0.3)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"k_n": 0.0}, "k_n = 0.0 is outside the allowed range"),
        ({"mu_s": -0.1}, "mu_s"),
        ({"c_n": float("inf")}, "c_n"),
    ],
)
def test_validation(kw: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ec.ContactParams(**kw)


def test_from_dict() -> None:
    c = ec.ContactParams.from_dict({"restitution": 0.5, "k_n": 3e4, "mu_s": 0.4}, source="x.toml")
    assert c.k_n == 3e4 and c.mu_s == 0.4
    with pytest.raises(ValueError, match="x.toml.*restitution.*c_n"):
        ec.ContactParams.from_dict({"restitution": 0.5, "c_n": 3.0}, source="x.toml")
    with pytest.raises(ValueError, match=r"x.toml: contact.*mu_s = 20"):
        ec.ContactParams.from_dict({"mu_s": 20}, source="x.toml")
