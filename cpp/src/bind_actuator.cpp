// nanobind part of echinus._core for actuator.hpp: the legs integrated from their commands and the
// commands rate-limited, for many runs at once (calibration, gait generation).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <string>
#include <utility>
#include <vector>

#include "convert.hpp"
#include "echinus/actuator.hpp"

using namespace echinus;
using namespace echinus::py;

void bind_actuator(nb::module_& m) {
    m.def("integrate_legs", [](const CArr& start, const CArr& gains, const CArr& commands, double tick, double lo,
                               double hi, std::vector<long> at) {
        if (start.ndim() != 2 || gains.ndim() != 2 || start.shape(0) != gains.shape(0) ||
            start.shape(1) != gains.shape(1))
            throw nb::value_error("integrate_legs: start and gains must both be (C, N)");
        const long C = static_cast<long>(gains.shape(0)), N = static_cast<long>(gains.shape(1));
        if (commands.ndim() != 2 || static_cast<long>(commands.shape(1)) != N)
            throw nb::value_error("integrate_legs: commands must be (K, N)");
        for (long k : at)
            if (k < 0 || k >= static_cast<long>(commands.shape(0)))
                throw nb::value_error(("integrate_legs: tick " + std::to_string(k) + " is outside the " +
                                       std::to_string(commands.shape(0)) + " commanded ticks").c_str());
        std::vector<double> L(start.data(), start.data() + C * N);
        std::vector<double> out(static_cast<size_t>(C) * at.size() * N);
        {
            nb::gil_scoped_release nogil;
            integrate_commanded(L.data(), gains.data(), C, N, commands.data(), tick, lo, hi, at.data(),
                                static_cast<long>(at.size()), out.data());
        }
        return make_array(std::move(out), {static_cast<size_t>(C), at.size(), static_cast<size_t>(N)});
    });
    m.def("rate_limit", [](const CArr& want, const CArr& start, double tick, double vmax, double lo, double hi) {
        if (want.ndim() != 2 || start.size() != want.shape(1))
            throw nb::value_error("rate_limit: want must be (K, N) and start (N,)");
        if (!(tick > 0.0)) throw nb::value_error("rate_limit: tick must be > 0");
        const long K = static_cast<long>(want.shape(0)), N = static_cast<long>(want.shape(1));
        std::vector<double> prev(start.data(), start.data() + N), cmds(K * N), out(K * N);
        long clipped;
        {
            nb::gil_scoped_release nogil;
            clipped = rate_limit(want.data(), prev.data(), K, N, tick, vmax, lo, hi, cmds.data(), out.data());
        }
        return nb::make_tuple(copy_out(cmds.data(), cmds.size(), static_cast<size_t>(N)),
                              copy_out(out.data(), out.size(), static_cast<size_t>(N)), clipped);
    });
}
