// nanobind part of echinus._core for terrain.hpp: the terrain's primitives and its nearest-surface query.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <utility>
#include <vector>

#include "convert.hpp"
#include "echinus/terrain.hpp"

using namespace echinus;
using namespace echinus::py;

void bind_terrain(nb::module_& m) {
    nb::class_<Terrain>(m, "Terrain")
        .def(nb::init<>())
        .def("add_plane", [](Terrain& t, const CArr& n, double off) { t.add_plane(vec3(n, "normal"), off); })
        .def("add_box",
             [](Terrain& t, const CArr& c, const CArr& h, const CArr& R) {
                 check_len(R, 9, "rotation");
                 Mat3 m3;
                 for (int i = 0; i < 3; ++i)
                     for (int j = 0; j < 3; ++j) m3.m[i][j] = R.data()[3 * i + j];
                 t.add_box(vec3(c, "center"), vec3(h, "half_extents"), m3);
             })
        .def("add_heightfield",
             [](Terrain& t, const CArr& h, double cell, const CArr& origin) {
                 if (h.ndim() != 2 || h.shape(0) < 2 || h.shape(1) < 2)
                     throw nb::value_error("heights must be 2-D with at least 2 x 2 samples");
                 check_len(origin, 2, "origin");
                 std::vector<double> v(h.data(), h.data() + h.size());
                 t.add_heightfield(std::move(v), static_cast<int>(h.shape(0)), static_cast<int>(h.shape(1)), cell,
                                   origin.data()[0], origin.data()[1]);
             })
        .def_prop_ro("size", &Terrain::size);

    m.def("terrain_query", [](const Terrain& t, const CArr& pts) {
        if (pts.ndim() != 2 || pts.shape(1) != 3) throw nb::value_error("points must be (M, 3)");
        const size_t n = pts.shape(0);
        std::vector<double> d(n), nn(3 * n);
        for (size_t i = 0; i < n; ++i) {
            const double* p = pts.data() + 3 * i;
            const SurfacePoint s = t.nearest({p[0], p[1], p[2]});
            d[i] = s.distance;
            nn[3 * i] = s.normal.x; nn[3 * i + 1] = s.normal.y; nn[3 * i + 2] = s.normal.z;
        }
        return nb::make_tuple(make_array(std::move(d), {n}), make_array(std::move(nn), {n, 3}));
    });
}
