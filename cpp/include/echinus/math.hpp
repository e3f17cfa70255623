// Python twin: echinus.util.quat (the quaternion operations).
// Small fixed-size linear algebra: 3-vectors, quaternions (w, x, y, z), 3x3 matrices.
// Header-only, no allocation; everything is inline so the step loop compiles to straight code.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include <cmath>

namespace echinus {

struct Vec3 {
    double x = 0.0, y = 0.0, z = 0.0;
};

inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
inline Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline Vec3 operator*(Vec3 a, double s) { return {s * a.x, s * a.y, s * a.z}; }
inline Vec3& operator+=(Vec3& a, Vec3 b) { a.x += b.x; a.y += b.y; a.z += b.z; return a; }
inline Vec3& operator-=(Vec3& a, Vec3 b) { a.x -= b.x; a.y -= b.y; a.z -= b.z; return a; }
inline double dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 cross(Vec3 a, Vec3 b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double norm2(Vec3 a) { return dot(a, a); }
inline double norm(Vec3 a) { return std::sqrt(dot(a, a)); }
inline bool finite(Vec3 a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

// Row-major 3x3 matrix.
struct Mat3 {
    double m[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
};
inline Vec3 operator*(const Mat3& R, Vec3 a) {
    return {R.m[0][0] * a.x + R.m[0][1] * a.y + R.m[0][2] * a.z,
            R.m[1][0] * a.x + R.m[1][1] * a.y + R.m[1][2] * a.z,
            R.m[2][0] * a.x + R.m[2][1] * a.y + R.m[2][2] * a.z};
}
// R^T a (world -> body for a rotation matrix).
inline Vec3 mul_t(const Mat3& R, Vec3 a) {
    return {R.m[0][0] * a.x + R.m[1][0] * a.y + R.m[2][0] * a.z,
            R.m[0][1] * a.x + R.m[1][1] * a.y + R.m[2][1] * a.z,
            R.m[0][2] * a.x + R.m[1][2] * a.y + R.m[2][2] * a.z};
}

// Unit quaternion q = (w, x, y, z) = (lambda_0 .. lambda_3) of Eq. (1): body -> world rotation.
struct Quat {
    double w = 1.0, x = 0.0, y = 0.0, z = 0.0;
};
inline Quat operator*(Quat a, Quat b) {
    return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}
inline double norm(Quat q) { return std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z); }
inline Quat normalized(Quat q) {
    const double s = 1.0 / norm(q);
    return {q.w * s, q.x * s, q.y * s, q.z * s};
}
inline Mat3 to_matrix(Quat q) {
    const double w = q.w, x = q.x, y = q.y, z = q.z;
    Mat3 R;
    R.m[0][0] = 1 - 2 * (y * y + z * z); R.m[0][1] = 2 * (x * y - w * z); R.m[0][2] = 2 * (x * z + w * y);
    R.m[1][0] = 2 * (x * y + w * z); R.m[1][1] = 1 - 2 * (x * x + z * z); R.m[1][2] = 2 * (y * z - w * x);
    R.m[2][0] = 2 * (x * z - w * y); R.m[2][1] = 2 * (y * z + w * x); R.m[2][2] = 1 - 2 * (x * x + y * y);
    return R;
}
// Eq. (3): d lambda / dt = 1/2 * q (x) (0, omega_body).
inline Quat quat_derivative(Quat q, Vec3 w) {
    return {0.5 * (-q.x * w.x - q.y * w.y - q.z * w.z),
            0.5 * (q.w * w.x - q.z * w.y + q.y * w.z),
            0.5 * (q.z * w.x + q.w * w.y - q.x * w.z),
            0.5 * (-q.y * w.x + q.x * w.y + q.w * w.z)};
}

}  // namespace echinus
