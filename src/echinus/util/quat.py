"""Quaternions (w, x, y, z) and rotations, NumPy side, with the same arithmetic as cpp/include/echinus/
math.hpp term for term (so compiled and Python paths agree bit for bit).

C++ twin: cpp/include/echinus/math.hpp (Vec3, Quat, Mat3).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray


def quat_mul(a: Any, b: Any) -> NDArray[np.float64]:
    """Hamilton product a * b of (w, x, y, z) quaternions, (4,) or row-wise (K, 4) (the formula of
    math.hpp's operator*, term for term)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    w1, x1, y1, z1 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    w2, x2, y2, z2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ], axis=-1)


def quat_exp(rotvec: Any) -> NDArray[np.float64]:
    """Unit quaternion of a rotation vector [rad]."""
    r = np.asarray(rotvec, dtype=np.float64)
    a = math.sqrt(float(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]))  # not np.linalg.norm (BLAS): the same bits anywhere
    if a < 1e-12:
        return np.array([1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]]) / math.sqrt(1.0 + 0.25 * a * a)
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * r[0], s * r[1], s * r[2]])


def quat_exp_rows(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """``quat_exp`` of each row of (K, 3) rotation vectors, with the same arithmetic (bit-equal)."""
    a = np.sqrt(np.einsum("ij,ij->i", r, r))
    out = np.empty((len(r), 4))
    small = a < 1e-12
    big = ~small
    s = np.sin(0.5 * a[big]) / a[big]
    out[big, 0] = np.cos(0.5 * a[big])
    out[big, 1:] = s[:, None] * r[big]
    d = np.sqrt(1.0 + 0.25 * a[small] * a[small])
    out[small, 0] = 1.0 / d
    out[small, 1:] = (0.5 * r[small]) / d[:, None]
    return out


def quat_angle(a: Any, b: Any) -> float:
    """Rotation angle [rad] between two unit quaternions."""
    d = abs(float(np.dot(a, b)))
    return 2.0 * math.acos(min(1.0, d))


def rot_z(yaw: float) -> NDArray[np.float64]:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_to_matrix(q: Any) -> NDArray[np.float64]:
    """Rotation matrix (..., 3, 3) of unit quaternions (..., 4) = (w, x, y, z), body -> world."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[..., 0, 1] = 2.0 * (x * y - w * z)
    r[..., 0, 2] = 2.0 * (x * z + w * y)
    r[..., 1, 0] = 2.0 * (x * y + w * z)
    r[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[..., 1, 2] = 2.0 * (y * z - w * x)
    r[..., 2, 0] = 2.0 * (x * z - w * y)
    r[..., 2, 1] = 2.0 * (y * z + w * x)
    r[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r


def rotation_between(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smallest rotation matrix taking unit vector a to unit vector b (Rodrigues)."""
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    c = float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = np.cross(a, perp)
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def matrix_to_quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix -> unit quaternion (w, x, y, z), w >= 0 (Shepperd's method)."""
    m = np.asarray(R, dtype=np.float64)
    t = float(np.trace(m))
    if t > 0.0:
        s = 2.0 * math.sqrt(t + 1.0)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(0.0, 1.0 + m[i, i] - m[j, j] - m[k, k]))
        q = np.zeros(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    if q[0] < 0:
        q = -q
    return q / np.linalg.norm(q)
