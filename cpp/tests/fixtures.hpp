// Robots and routes the C++ tests share.
#pragma once

#include <cmath>
#include <vector>

#include "echinus/robot.hpp"
#include "echinus/route.hpp"

namespace echinus_test {

// A tripod: three legs 37.38 deg from straight down (the paper's stance), one leg up.
inline echinus::Robot tripod() {
    echinus::Robot r;
    const double th = 37.38 * M_PI / 180.0;
    for (int i = 0; i < 3; ++i) {
        const double a = 2.0 * M_PI * i / 3.0;
        r.dirs.push_back({std::sin(th) * std::cos(a), std::sin(th) * std::sin(a), -std::cos(th)});
    }
    r.dirs.push_back({0, 0, 1});
    return r;
}

// A straight polyline (0, 0) -> (len, 0) in `n` segments, with Route's arrays.
inline echinus::loop::Polyline line(double len, int n) {
    std::vector<double> p, d, s, sl;
    for (int i = 0; i <= n; ++i) { p.push_back(len * i / n); p.push_back(0.0); s.push_back(len * i / n); }
    for (int i = 0; i < n; ++i) { d.push_back(1.0); d.push_back(0.0); sl.push_back(len / n); }
    echinus::loop::Polyline r;
    r.assign(p.data(), d.data(), s.data(), sl.data(), n + 1);
    return r;
}

}  // namespace echinus_test
