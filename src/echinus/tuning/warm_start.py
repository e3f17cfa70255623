"""A warm start for ``echinus train`` from the climb study's searched fields (docs/learning.md, "A warm start
from the climb study").

The climb study (studies/climb_limit.py) searched, per slope, a stationary field in the GROUND frame of a
fixed slope (x uphill along the plane, y left of it, z the plane's normal): leg n, pointing along d_n, runs
at ``v clip(G (L*(d_n) - L_n) / stroke + b . phi(d_n), -1, 1)`` with ``L* = L_min + stroke sigmoid(a . phi(d))``.
The policy (echinus.control.policy) sees leg n along r_n in the steered HEADING frame (i along the heading,
j left, k the world's vertical). On a plane of slope s whose uphill is ``offset`` deg clockwise of the
heading (the heading ``offset`` deg counter-clockwise of uphill), d = M r with M's rows the ground axes in the
heading frame (``ground_axes``). A polynomial of degree <= 3 on the sphere composed with a rotation is again
one (the 16 basis functions span the spherical harmonics l <= 3, which rotations keep), so the climb study's
b field maps exactly (``reframe``; least squares on many directions, residual at rounding level) and its
target field's logits x become A = x / 4 for the policy's clamp(0.5 + A) in place of sigmoid(x) (``climb_rows``:
the same slope at 0 and the same saturation; the searched fields' logits are large, std 6-8 over the sphere, so
the target is nearly bang-bang and a least-squares fit of the sigmoid by a cubic loses it: RMS 0.15-0.17 of
the stroke, against 0.02-0.03 for x / 4).

Both traverse sides with one set of rows: the field on the mirror side is the mirror image (y -> -y; the
robot's leg set and the physics are mirror symmetric), so the part of the mapped field even in j goes into a
row whose signal is 1 on a traverse and the odd part into the ``lateral`` row (the sine of the ground's rise
to the left of the heading, +-sin(s) sin(offset)), divided by that signal's value at the field's slope.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.policy import NB, basis

ODD_IN_Y = (2, 4, 6, 10, 12, 14)  # basis functions that change sign with y -> -y (policy.basis's order)


def sphere_points(n: int = 2000) -> NDArray[np.float64]:
    """n nearly uniform unit vectors (a Fibonacci lattice), (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    t = math.pi * (1.0 + math.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(t), r * np.sin(t), z], axis=1)


def basis_matrix(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """policy.basis on each row of r: (n, 16)."""
    return np.array([basis((float(x), float(y), float(z))) for x, y, z in r])


def ground_axes(slope_deg: float, offset_deg: float) -> NDArray[np.float64]:
    """The ground frame's axes (rows: uphill along the plane, left of it, the plane's normal) in the heading
    frame, for a plane of slope ``slope_deg`` whose horizontal uphill lies ``offset_deg`` clockwise of the
    heading (the heading that far counter-clockwise of uphill, i.e. uphill to its right for offset > 0)."""
    a, d = math.radians(slope_deg), math.radians(offset_deg)
    e = np.array([math.cos(d), -math.sin(d), 0.0])  # horizontal uphill in the heading frame
    k = np.array([0.0, 0.0, 1.0])
    x = math.cos(a) * e + math.sin(a) * k
    z = -math.sin(a) * e + math.cos(a) * k
    return np.stack([x, np.cross(z, x), z])


def fit(values: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 16 coefficients c with basis(r) . c closest to ``values`` (least squares over the directions r)."""
    c, *_ = np.linalg.lstsq(basis_matrix(r), values, rcond=None)
    return np.asarray(c, dtype=np.float64)


def reframe(coeffs: Any, M: NDArray[np.float64], r: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """A field given in frame d = M r, as coefficients in frame r (exact: degree <= 3 is kept by rotations)."""
    r = sphere_points() if r is None else r
    return fit(basis_matrix(r @ np.asarray(M).T) @ np.asarray(coeffs, dtype=np.float64), r)


def split_y(c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(even, odd) parts of a field's coefficients under the mirror y -> -y."""
    odd = np.zeros(NB)
    odd[list(ODD_IN_Y)] = np.asarray(c)[list(ODD_IN_Y)]
    return np.asarray(c) - odd, odd


def lateral_signal(slope_deg: float, offset_deg: float) -> float:
    """The policy's ``lateral`` signal on that plane: the sine of the ground's rise to the left of the heading."""
    return -math.sin(math.radians(slope_deg)) * math.sin(math.radians(offset_deg))


def traverse_grade(slope_deg: float, offset_deg: float) -> float:
    """The law's traverse_grade_deg that settles the heading ``offset_deg`` off the fall line of that slope
    (docs/gait.md, "Traverse": cos(offset) = tan(grade) / tan(slope))."""
    return math.degrees(math.atan(math.tan(math.radians(slope_deg)) * math.cos(math.radians(offset_deg))))


def climb_rows(theta: Any, slope_deg: float, offset_deg: float, r: NDArray[np.float64] | None = None
               ) -> dict[str, Any]:
    """The climb study's field ``theta`` (a: 16 target logits, b: 16 speed biases, in the ground frame of
    ``slope_deg``) in the heading frame at ``offset_deg`` (ground_axes), split for the policy's rows:
    ``a_even``, ``a_odd``, ``b_even``, ``b_odd`` (16 each; A = (a . phi) / 4 for the policy's clamp(0.5 + A),
    b exact), ``lateral`` (the signal's value there, which divides the odd rows) and ``target_rms`` (the RMS
    of clamp(0.5 + A) - sigmoid(a . phi), the target fraction, over the sphere)."""
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    if th.shape != (2 * NB,):
        raise ValueError(f"a climb field has {2 * NB} numbers (a, b); got {th.size}")
    r = sphere_points() if r is None else r
    M = ground_axes(slope_deg, offset_deg)
    A = reframe(th[:NB], M, r) / 4.0  # clamp(0.5 + x / 4) for sigmoid(x): equal slope at 0, both saturate
    B = reframe(th[NB:], M, r)
    x = basis_matrix(r @ M.T) @ th[:NB]
    sigm = 1.0 / (1.0 + np.exp(-np.clip(x, -30.0, 30.0)))
    rms = float(np.sqrt(np.mean((np.clip(0.5 + basis_matrix(r) @ A, 0.0, 1.0) - sigm) ** 2)))
    (ae, ao), (be, bo) = split_y(A), split_y(B)
    return {"a_even": ae, "a_odd": ao, "b_even": be, "b_odd": bo, "lateral": lateral_signal(slope_deg, offset_deg),
            "target_rms": rms}


__all__ = ["ODD_IN_Y", "basis_matrix", "climb_rows", "fit", "ground_axes", "lateral_signal", "reframe",
           "sphere_points", "split_y", "traverse_grade"]
