// The conversions every binding file of echinus._core shares: NumPy arrays in (checked shapes and
// lengths, with the name of the argument in the error) and out (a copy owned by the array).
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "echinus/math.hpp"

namespace nb = nanobind;

namespace echinus {
namespace py {

using CArr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;  // read
using WArr = nb::ndarray<double, nb::c_contig, nb::device::cpu>;        // written in place (loop records)
using U8Arr = nb::ndarray<const std::uint8_t, nb::c_contig, nb::device::cpu>;
using NpArr = nb::ndarray<nb::numpy, double>;

// A NumPy array that owns `data` (moved in), of the given shape.
inline NpArr make_array(std::vector<double>&& data, std::initializer_list<size_t> shape) {
    auto* v = new std::vector<double>(std::move(data));
    nb::capsule owner(v, [](void* p) noexcept { delete static_cast<std::vector<double>*>(p); });
    return NpArr(v->data(), shape.size(), shape.begin(), owner);
}

// A copy of p[0..n) as a NumPy array: 1-D, or (n / cols, cols) when cols > 0.
inline NpArr copy_out(const double* p, size_t n, size_t cols = 0) {
    std::vector<double> v(p, p + n);
    if (cols) return make_array(std::move(v), {n / cols, cols});
    return make_array(std::move(v), {n});
}

inline NpArr vec_out(Vec3 v) { return make_array({v.x, v.y, v.z}, {3}); }

inline Vec3 vec3(const CArr& a, const char* name) {
    if (a.ndim() != 1 || a.shape(0) != 3) throw nb::value_error((std::string(name) + " must have shape (3,)").c_str());
    const double* p = a.data();
    return {p[0], p[1], p[2]};
}

inline void check_len(const CArr& a, size_t n, const char* name) {
    if (a.size() != n)
        throw nb::value_error((std::string(name) + ": expected " + std::to_string(n) + " values, got " +
                               std::to_string(a.size())).c_str());
}

}  // namespace py
}  // namespace echinus
