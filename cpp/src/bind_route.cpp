// nanobind part of echinus._core for route.hpp: scoring's per-sample cross-track and progress along a route.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <vector>

#include "convert.hpp"
#include "echinus/route.hpp"

using namespace echinus;
using namespace echinus::py;

void bind_route(nb::module_& m) {
    // The scoring's per-sample measures (route.hpp); the route as Route's arrays, xy (K, 2).
    auto polyline = [](const CArr& pts, const CArr& dir, const CArr& s, const CArr& seg_len) {
        const size_t np = s.size();
        if (np < 2) throw nb::value_error("route: at least 2 points");
        check_len(pts, 2 * np, "route points"); check_len(dir, 2 * (np - 1), "route dir"); check_len(seg_len, np - 1, "route seg_len");
        loop::Polyline pl;
        pl.assign(pts.data(), dir.data(), s.data(), seg_len.data(), static_cast<int>(np));
        return pl;
    };
    m.def("route_cross_track", [polyline](const CArr& pts, const CArr& dir, const CArr& s, const CArr& seg_len,
                                          const CArr& xy) {
        if (xy.size() % 2) throw nb::value_error("route_cross_track: xy must be (K, 2)");
        const loop::Polyline pl = polyline(pts, dir, s, seg_len);
        const long K = static_cast<long>(xy.size() / 2);
        std::vector<double> out(static_cast<size_t>(K));
        {
            nb::gil_scoped_release nogil;
            loop::cross_track(pl, xy.data(), K, out.data());
        }
        return copy_out(out.data(), out.size());
    });
    m.def("route_progress", [polyline](const CArr& pts, const CArr& dir, const CArr& s, const CArr& seg_len,
                                       const CArr& xy, double window) {
        if (xy.size() % 2) throw nb::value_error("route_progress: xy must be (K, 2)");
        const loop::Polyline pl = polyline(pts, dir, s, seg_len);
        const long K = static_cast<long>(xy.size() / 2);
        std::vector<double> out(static_cast<size_t>(K));
        {
            nb::gil_scoped_release nogil;
            loop::progress(pl, xy.data(), K, window, out.data());
        }
        return copy_out(out.data(), out.size());
    });
}
